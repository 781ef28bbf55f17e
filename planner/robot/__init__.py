"""Layer 5, the robot: the only layer that imports Pinocchio (``kinematics``, mm and degrees in
and out), python-fcl (``collision``) and OMPL (``detour``). Leg verification, detours, rule-14
recovery and verified routes."""

__all__ = ["warm"]


def warm() -> bool:
    """Load (or compile, once after an install) every compiled loop of the robot checks — the
    IK along a leg (``ik_kernel``) and the collision check's loops (``collision_kernel``) — for
    a long-running process that answers many queries; True if both are available. The
    collision loops are used only once the IK loop is loaded (``collision.py``), so loading
    both here means the first check pays nothing more."""
    from planner.robot import collision_kernel, ik_kernel

    return ik_kernel.warm() and collision_kernel.warm()
