' With robot / move / WaitForMotion, written for these tests in the style of short softMC
' motion programs: ROBOT.En = ON, a modal ROBOT.VTran, Do/Loop Until, the compound ':' of the
' spec (L = O:#{0,WSCPL,0,0,0,0}) and WSPC_FIND_EXIT/ENTRY into Generic Location variables.
Program
  Dim O as Location of XYZYPR = #{450, -50, -50, 0, 0, 0}
  Dim WSCPL as Double = 100
  Dim k as Long = 0
  Dim ex as Generic Location
  Dim en as Generic Location
  Attach ROBOT
  ROBOT.En = ON
  ROBOT.VTran = 250
  With ROBOT
    Moves O:#{50, 50, 50, 0, 0, 0}
    WaitForMotion ROBOT
    Do
      k = k + 1
      Moves O:#{50, 10 * k, 50, 0, 0, 0}
    Loop Until k >= 4
    Moves O:#{0, WSCPL, 50, 0, 0, 0}
  End With
  If WSPC_FIND_EXIT(ROBOT.ElementID, 1, 2, ex) = 0 And WSPC_FIND_ENTRY(ROBOT.ElementID, 2, 1, en) = 0 Then
    Moves ROBOT ex
    Moves ROBOT en
  End If
  Moves ROBOT #{500, 200, 0, 0, 0, 0}
  ROBOT.En = OFF
  Detach ROBOT
End Program
