"""Regenerate the pictures of the README: ``python docs/make_pictures.py`` from the repo root.

docs/example_cell.png   the example cell (configs/ur5_cell.toml): workspaces, points, paths,
                        obstacles and the UR5 at its start pose.
docs/example_route.png  the same cell with the planned route from workspace 1 to workspace 3
                        (only once planner.routing.router exists; skipped with a note otherwise).
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script: never open a window

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from planner import plot  # noqa: E402
from planner.model.cell import load_cell  # noqa: E402

CELL = ROOT / "configs" / "ur5_cell.toml"


def route_1_to_3(cell):
    """The route of the README tour, from the centre of workspace 1 to the centre of 3, the TCP
    held in the orientation it has at the robot's start pose, and the joints (deg) at its start
    (None without the verifier). None if routing is not there."""
    try:
        from planner.routing.router import plan_route
    except ImportError:
        return None
    import numpy as np

    from planner.robot.kinematics import load_robot, tcp_pose

    robot = load_robot(cell.robot, cell.convention)
    ypr = tcp_pose(robot, cell.robot.start_joints)[3:]
    wset = cell.workspaces
    start = np.r_[wset.centre(1), ypr]
    goal = np.r_[wset.centre(3), ypr]
    route = plan_route(cell, start, goal)
    q0 = None
    try:  # draw the arm where the route starts (IK), if the verifier is there
        from planner.robot.context import make_context, start_joints

        q0 = start_joints(make_context(cell), route.moves[0].start)
    except ImportError:
        pass
    return route, q0


def main() -> int:
    cell = load_cell(CELL)
    out = plot.save_figure(plot.plot_cell_views(cell, title="example cell: configs/ur5_cell.toml"),
                           ROOT / "docs" / "example_cell.png")
    print(f"wrote {out.relative_to(ROOT)}")
    planned = route_1_to_3(cell)
    if planned is None:
        print("planner.routing.router is not available yet: docs/example_route.png not made")
        return 0
    route, q0 = planned
    title = ("route " + " \u2192 ".join(map(str, route.workspaces))
             + f" ({route.length_mm:.0f} mm), arm at the route's start")
    out = plot.save_figure(plot.plot_cell_views(cell, route, q=q0, title=title),
                           ROOT / "docs" / "example_route.png")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
