"""Layer 5, the robot: the only layer that imports Pinocchio (``kinematics``, mm and degrees in
and out), python-fcl (``collision``) and OMPL (``detour``). Leg verification, detours, rule-14
recovery and verified routes."""
