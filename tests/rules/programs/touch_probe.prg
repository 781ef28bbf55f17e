' Touch-probe task, written for these tests in the style of softMC task files:
' Common Shared flags set by another task (MC-Basic:COMMON SHARED), an OnEvent block on a
' probe input (MC-Basic:ONEVENT), Try/Catch around the approach (MC-Basic:TRY), While loops
' that wait for a motion to end (.IsMoving), WSPC_* calls with <element>.ElementID (the spec).
Common Shared ProbeHit as Long
Common Shared ProbeCount as Long
Dim Shared Approach as Location of XYZYPR = #{500, 0, 40, 0, 180, 0}

OnEvent ProbeEvent = System.DIn[3] = 1 Priority = 5
  ProbeHit = 1
  ProbeCount = ProbeCount + 1
End OnEvent

Program
  Dim i as Long
  Dim rc as Long
  Dim here as Generic Location
  Attach ROBOT
  rc = WSPC_ACTIVATE_ALL(ROBOT.ElementID)
  EventOn ProbeEvent
  Moves ROBOT Approach VTran = 100
  While ROBOT.IsMoving
    Sleep 2
  End While
  For i = 1 To 4
    Try
      Moves ROBOT #{0, 0, -10, 0, 0, 0} Abs = 0 VTran = 20
      WaitForMotion ROBOT
    Catch 3001
      Print "probe approach failed"; i
    End Try
    If ProbeHit = 1 Then
      Print "hit at step"; i
      ProbeHit = 0
    End If
  Next i
  Moves ROBOT Approach
  EventOff ProbeEvent
  Detach ROBOT
End Program
