"""Regenerate the pictures of the README: ``python docs/make_pictures.py`` from the repo root.

docs/example_cell.png   the example cell (configs/ur5_cell.toml): workspaces, points, paths,
                        named obstacles and the UR5 with its tool at the cell's start joints.
docs/example_route.png  the same cell with the verified route from the centre of workspace 1 to
                        the centre of workspace 3, the arm at the route's start.
docs/route_plot.png     what ``wspc route ... --plot`` draws for that route (zoomed, overview inset).
docs/workspace_graph.png  what ``wspc graph ... --format png`` draws (edge lengths, cell name).
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script: never open a window

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from planner import plot  # noqa: E402
from planner.model.conventions import DEFAULT_ORIENTATION  # noqa: E402
from planner.rules.validation import load_cell  # noqa: E402

CELL = ROOT / "configs" / "ur5_cell.toml"


def verified_1_to_3(cell):
    """The README tour's route (what ``wspc route CELL --from-ws 1 --to-ws 3`` plans): from the
    centre of workspace 1 to the centre of 3, tool down, with the robot checks."""
    from planner.robot.verified_route import plan_verified_route

    w = cell.workspaces
    return plan_verified_route(cell, np.r_[w.centre(1), DEFAULT_ORIENTATION],
                               np.r_[w.centre(3), DEFAULT_ORIENTATION])


def main() -> int:
    from planner.routing.router import workspace_route_graph

    cell = load_cell(CELL)
    wrote = []
    wrote.append(plot.save_figure(plot.plot_cell_views(cell, title="example cell: configs/ur5_cell.toml"),
                                  ROOT / "docs" / "example_cell.png"))
    vr = verified_1_to_3(cell)
    wrote.append(plot.save_figure(plot.plot_cell_views(cell, verified=vr),
                                  ROOT / "docs" / "example_route.png"))
    wrote.append(plot.save_figure(plot.plot_route(cell, verified=vr), ROOT / "docs" / "route_plot.png"))
    G = workspace_route_graph(cell.workspaces)
    wrote.append(plot.save_figure(plot.plot_workspace_graph(G, wset=cell.workspaces),
                                  ROOT / "docs" / "workspace_graph.png"))
    for p in wrote:
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
