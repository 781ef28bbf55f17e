# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Exploring a workspace cell
#
# A tour of wspc-planner on the example cell `configs/ur5_cell.toml`: a UR5 at the world origin,
# the spec's three workspaces (oriented cuboids) with their four exit → entry paths, a table and
# a post. We draw the cell, look at the workspace graph, plan a route from workspace 1 to
# workspace 3, print the MC-Basic program and look at clearance and joint angles along the route.
# The last cell is yours: move a workspace and re-plan.
#
# This file (`notebooks/explore.py`, jupytext percent format) is the source; `explore.ipynb` is
# generated from it (`jupytext --sync notebooks/explore.py`) and executed by `make test`.
# Lengths are mm, angles degrees, everywhere.

# %%
# %matplotlib inline
import dataclasses
from pathlib import Path

import numpy as np
from IPython.display import display

from planner.plot import figures as plot
from planner.rules.validation import load_cell


def repo_root(start: Path = Path.cwd()) -> Path:
    """The folder holding configs/ (the notebook may be started from the repo or notebooks/)."""
    for folder in (start, *start.parents):
        if (folder / "configs" / "ur5_cell.toml").is_file():
            return folder
    raise FileNotFoundError("configs/ur5_cell.toml not found above " + str(start))


ROOT = repo_root()
cell = load_cell(ROOT / "configs" / "ur5_cell.toml")
wset = cell.workspaces
print(f"{len(wset)} workspaces, Euler convention {wset.convention!r}")
for w in wset:
    print(f"  {w.number} {w.name:15s} origin {w.origin}  W×L×H {w.dimensions}  R={w.tolerance}")
print("exit → entry paths:", ", ".join(f"{k.src}→{k.dst} ({k.length:.0f} mm)" for k in wset.links))
print("intersecting pairs:", wset.intersecting_pairs or "none")
print("obstacles:", ", ".join(f"{s.name} ({s.kind})" for s in cell.obstacles))

# %% [markdown]
# ## The cell in 3D
#
# Translucent boxes are the workspaces, numbered at their centres. Green dots are entry points,
# red dots exit points, each with its tolerance half-sphere (rule 11: only the half inside the
# workspace counts — 5 mm here, so small). Arrows are the only paths allowed outside the
# workspaces (exit → entry, rule 13). Grey: obstacles. Black: the UR5 as a stick figure through
# its joint frames at its start pose, the cross is the TCP.

# %%
from planner.robot.kinematics import load_robot, tcp_pose

robot = load_robot(cell.robot, cell.convention)
q_start = np.asarray(cell.robot.start_joints, dtype=float)
print("start joints [deg]:", q_start)
ypr = tcp_pose(robot, q_start)[3:]  # the TCP orientation at the start pose (tool down)
print("TCP at start [mm, deg]:", np.round(tcp_pose(robot, q_start), 1))
fig = plot.plot_cell(cell, robot=robot)
display(fig)

# %% [markdown]
# The same next to a close-up without obstacles or robot, seen from another side, with the
# paths labelled (`plot.plot_cell_views`; this is `docs/example_cell.png`):

# %%
display(plot.plot_cell_views(cell, robot=robot, title="configs/ur5_cell.toml"))

# %% [markdown]
# ## The workspace graph
#
# Nodes are workspaces (placed at their centres seen from above); solid arrows are the
# exit → entry paths, dashed lines join workspaces that intersect (free passage, third figure
# of the spec — none in this cell). The route search runs on a finer graph of points, but this
# one shows at a glance which workspace can be reached from which. It is a plain networkx
# `DiGraph` built by `graphs.build.workspace_graph`.

# %%
from planner.routing.router import workspace_route_graph

G = workspace_route_graph(wset)
print(sorted(G.edges(data="kind")))
display(plot.plot_workspace_graph(G, wset=wset))

# %% [markdown]
# ## A route from workspace 1 to workspace 3
#
# Start at the centre of workspace 1, goal at the centre of workspace 3, the TCP keeping the
# orientation it has at the start pose (tool pointing down). The planner searches the point
# graph (start, exit and entry points, crossing points, goal), picks the shortest workspace
# sequence and turns it into straight MOVES: inside a workspace (blue), exit → entry transfers
# (a wide orange band under the black path arrow they follow), crossings through an
# intersection (purple). Without `q` the arm is drawn at the cell's start joints, and the legend
# says so.

# %%
from planner.routing.router import plan_route

start = np.r_[wset.centre(1), ypr]
goal = np.r_[wset.centre(3), ypr]
route = plan_route(cell, start, goal)
print("workspaces:", " → ".join(map(str, route.workspaces)), f"   length {route.length_mm:.1f} mm")
for k, mv in enumerate(route.moves):
    print(f"  {k}: {mv.kind:9s} in {mv.workspaces}  {np.round(mv.start[:3], 1)} → {np.round(mv.end[:3], 1)}")
display(plot.plot_cell_views(cell, route=route, robot=robot))

# %% [markdown]
# ## The program
#
# The route as an MC-Basic program of MOVES lines, which the program checker accepts by
# construction:

# %%
from planner.routing.program import emit_program

program = emit_program(route, cell_name="configs/ur5_cell.toml")
print(program)

# %% [markdown]
# ## Clearance and joints along the route
#
# `plan_verified_route` follows every move with inverse kinematics (joint limits, no joint
# jumps, away from singularities), each warm-started from the last joints of the previous one,
# and checks the joint path continuously against the obstacles with FCL; a blocked move inside
# a workspace would get an OMPL detour, a blocked transfer a re-route. `plot.route_profiles`
# samples the clearance (robot + tool to the nearest obstacle) and the joints along the result.
# Dotted lines mark the end of each move, the shading its kind.

# %%
from planner.robot.verified_route import plan_verified_route
from planner.robot.context import make_context

ctx = make_context(cell)  # robot model + FCL scene, built once per cell
verified = plan_verified_route(cell, start, goal, ctx=ctx)  # what `wspc route` runs on a cell with a robot
for k, leg in enumerate(verified.legs):
    print(f"  move {k}: clearance {leg.min_clearance_mm:6.1f} mm, largest joint step "
          f"{leg.max_joint_step_deg:.2f} deg, manipulability {leg.min_manipulability:.3f}")
prof = plot.route_profiles(ctx, verified.route, q_start=verified.q_start)
print("every move feasible:", prof.ok, prof.reason)
print(f"smallest clearance {prof.clearance_mm.min():.1f} mm over {len(prof.s_mm)} samples, "
      f"largest joint excursion {np.ptp(prof.joints_deg, axis=0).max():.1f} deg")
display(plot.plot_leg_profiles(prof, min_clearance_mm=ctx.options.collision.margin_mm))
# What `wspc route ... --plot` draws: zoomed on the route, an overview inset, the arm where
# the verified route starts (its legend says so):
display(plot.plot_route(cell, verified=verified, robot=robot))

# %% [markdown]
# ## In the browser
#
# `planner.plot.html.page_html(cell, verified=verified)` is one self-contained HTML page (plotly
# inlined, no network) with the same scene in 3D, the robot's meshes posed along the route with a
# scrubber, and each move's kind and clearance on hover; `wspc route ... --html view.html` writes
# it. In a notebook, `page_figure(cell, verified=verified).show()` shows the scene (the robot
# stays at the route's start there: the page's own script poses it).

# %%
from planner.plot.html import page_html

text = page_html(cell, verified=verified)
print(f"page: {len(text) / 1e6:.1f} MB, self-contained: {'<script src=' not in text}")

# %% [markdown]
# ## Try your own
#
# Workspaces are frozen dataclasses: make a changed copy with `dataclasses.replace`, put it in
# the set with `wset.with_workspace(...)`, check the set (`planner.rules.validation.validate` lists
# every broken rule), and re-plan. Here workspace 3 is lifted by 40 mm and turned 10° further;
# its entry and exit points move with it (they are given in its own frame). Change the numbers
# and run the cell again.

# %%
from planner.rules.validation import validate

w3 = wset[3]
x, y, z, yaw, pitch, roll = w3.origin
moved = dataclasses.replace(w3, origin=(x, y, z + 40.0, yaw - 10.0, pitch, roll))
my_wset = wset.with_workspace(moved)
problems = validate(my_wset)
print("rule violations:", [str(e) for e in problems] or "none")
my_cell = dataclasses.replace(cell, workspaces=my_wset)
my_goal = np.r_[my_wset.centre(3), ypr]
my_route = plan_verified_route(my_cell, start, my_goal).route  # robot checks included
print("workspaces:", " → ".join(map(str, my_route.workspaces)), f"   length {my_route.length_mm:.1f} mm")
display(plot.plot_cell(my_cell, route=my_route, robot=robot, title="workspace 3 moved"))
