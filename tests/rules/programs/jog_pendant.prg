' Jog-pendant task, written for these tests in the style of softMC jog tasks: Subs with ByVal
' arguments (MC-Basic Programs: Subroutines), For/Next with Step, a Select Case on a key code,
' single-axis moves (rule 14) and a modal A1.Abs = 0 (MC-Basic:AXIS.ABSOLUTE).
Dim Shared StepSize as Double = 2.5

Program
  Dim k as Long
  Attach ROBOT
  For k = 1 To 5 Step 2
    Call JogAxis(1, StepSize)
  Next k
  Select Case Key()
    Case 1
      Call JogAxis(2, -StepSize)
    Case 2 To 3
      Call JogAxis(3, StepSize * 2)
    Case Else
      Print "no key"
  End Select
  Detach ROBOT
End Program

Sub JogAxis(ByVal axis as Long, ByVal amount as Double)
  If axis = 1 Then
    A1.Abs = 0
    Move A1 amount
    A1.Abs = 1
  ElseIf axis = 2 Then
    Move A2 amount Abs = 0
  Else
    Move A3 amount Abs = 0
  End If
End Sub

Function Key() as Long
  Key = System.DIn[1] + 2 * System.DIn[2]
End Function
