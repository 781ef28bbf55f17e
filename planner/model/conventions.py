"""The invariants every layer shares, written once (trimesh's habit: one small module of
constants and type aliases, imported everywhere).

- ``DECIMALS``: programs write locations with 3 decimals (mm, deg). The router plans corners that
  stay legal after this rounding, the checker replays the rounded values, recovery programs are
  written with it: one number, or a route could be legal before rounding and refused after.
- ``MAX_WORKSPACES``: rule 1, at most 16 workspaces in one set (and rule 2's numbers 1..16 fit
  ``WSPC_GET_INDEX``'s bit mask). Relaxed only by an explicit option, for design studies.
- Units: mm and degrees at every boundary; metres and radians only inside
  ``planner.robot.kinematics``.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["DECIMALS", "ROUND_ERR_MM", "MAX_WORKSPACES", "DEFAULT_ORIENTATION", "Vec3", "Pose6", "Points", "round_program"]

DECIMALS = 3
#: the largest displacement of a point by rounding each coordinate to ``DECIMALS``, mm
ROUND_ERR_MM = 0.5 * 10.0 ** -DECIMALS * math.sqrt(3.0)
MAX_WORKSPACES = 16
#: (yaw, pitch, roll) deg of a start given as a workspace (``--from-ws``): tool pointing down
DEFAULT_ORIENTATION = (0.0, 180.0, 0.0)

Vec3 = NDArray[np.float64]  #: (3,) float, mm
Pose6 = NDArray[np.float64]  #: (6,) float: x, y, z mm, yaw, pitch, roll deg
Points = NDArray[np.float64]  #: (n, 3) float, mm


def round_program(values) -> np.ndarray:
    """Values as a program writes them: rounded to ``DECIMALS`` (and -0.0 made 0.0)."""
    return np.round(np.asarray(values, dtype=float), DECIMALS) + 0.0
