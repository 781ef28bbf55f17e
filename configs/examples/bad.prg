' README example: the second move leaves workspace 1 (wspc check exits 1).
Program
Attach ROBOT
Moves ROBOT #{500, 0, 0, 0, 180, 0}
Moves ROBOT #{600, 0, 0, 0, 180, 0}
Detach ROBOT
End Program
