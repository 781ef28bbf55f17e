"""Issue 14 item 5 end to end: ``--velocity`` is the programmed TCP speed the robot checks use
(and the program writes), not only a program keyword."""
from pathlib import Path

from planner.requests import RouteRequest, answer, load

ROOT = Path(__file__).resolve().parents[2]
UR5 = str(ROOT / "configs" / "ur5_cell.toml")


def test_velocity_reaches_the_speed_check_and_the_program():
    entry = load(UR5)
    slow = answer(RouteRequest(UR5, from_ws=1, to_ws=3, velocity=40.0), lambda _p: entry)
    assert slow.status == "ok", slow.body
    assert all(m["speed_mm_s"] == 40.0 for m in slow.body["moves"])
    assert "VelocityTrans=40" in slow.body["program"]
    # far above what the joints allow on these moves: refused as a speed problem, not accepted
    fast = answer(RouteRequest(UR5, from_ws=1, to_ws=3, velocity=1e5), lambda _p: entry)
    assert fast.status == "no_route", fast.body
    assert "speed" in fast.body["reason"] or "velocity" in fast.body["reason"]
