' SCARA circle template, written for these tests after the MC-Basic:CIRCLE examples
' ("Circle XYTable Angle = 90 CircleCenter = {20,10} Vcruise = 500"): variables inside
' points, XYZR points of four values, With/End With and motions without an element.
Dim Shared cx as Double = 500
Dim Shared cy as Double = 0
Dim Shared r as Double = 30

Program
  Dim start as Location of XYZR
  Dim n as Long
  start = #{cx + r, cy, 0, 0}
  Attach SCARA
  With SCARA
    Moves start VTran = 200
    For n = 1 To 3
      Circle Angle = 120 CircleCenter = #{cx, cy, 0, 0} Vcruise = 500
    Next n
    Circle CirclePoint = #{cx, cy + r, 0, 0} TargetPoint = #{cx - r, cy, 0, 0}
  End With
  Detach SCARA
End Program
