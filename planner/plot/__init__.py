"""A face: pictures of cells, graphs and routes (matplotlib). Computes nothing the robot layer
computes; it asks it."""
from planner.plot.figures import *  # noqa: F401,F403
from planner.plot.figures import __all__  # noqa: F401
