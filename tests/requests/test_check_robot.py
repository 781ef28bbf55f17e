"""Issue 15: ``--start`` on a robot cell loads the robot model when (and only when) a motion
needs it, so an axis move from a start pose gets a verdict instead of "needs a robot model"."""
from pathlib import Path

from planner.requests import CheckRequest, answer, load

ROOT = Path(__file__).resolve().parents[2]
UR5 = str(ROOT / "configs" / "ur5_cell.toml")
PROGRAM = "Program\nAttach ROBOT\n{}\nDetach ROBOT\nEnd Program\n"


def _check(statement: str):
    entry = load(UR5)
    req = CheckRequest(UR5, "t.prg", start="#{500,0,0,0,180,0}", program_text=PROGRAM.format(statement))
    return answer(req, lambda _path: entry), entry


def test_axis_move_from_a_start_pose_is_decided_on_a_robot_cell():
    # A1 turns the TCP about the base axis: 5 degrees at 500 mm sweeps ~44 mm sideways, out of
    # workspace 1 (100 mm wide, the start on its face) -- refused, not "undecided".
    ans, entry = _check("Move A1 5")
    assert ans.status == "refused", ans.body
    assert "Move A1" in ans.body["first_refused"]["command"]
    assert entry.built == 1  # the robot model was loaded for the axis move


def test_cartesian_program_does_not_load_the_robot():
    ans, entry = _check("Moves ROBOT #{520, 0, 0, 0, 180, 0}")
    assert ans.status == "ok", ans.body
    assert entry.built == 0
