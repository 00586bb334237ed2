"""Plane geometry (S, R(z), sgn, ssa), the batched C¹ paths, and clearance to obstacles.

The lowest mathematical layer: it imports nothing else of the package but
:mod:`safeguard_nn.errors`.
"""

from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M, clearance, entered, min_clearance
from safeguard_nn.geometry.paths import Path, circle, concat, line, waypoints
from safeguard_nn.geometry.plane import (
    R,
    S,
    angle,
    dot,
    rotate,
    rotate_T,
    safe_norm,
    safe_sqrt,
    sgn,
    ssa,
    unit,
)

__all__ = [
    "ENTRY_TOLERANCE_M",
    "Path",
    "R",
    "S",
    "angle",
    "circle",
    "clearance",
    "concat",
    "dot",
    "entered",
    "line",
    "min_clearance",
    "rotate",
    "rotate_T",
    "safe_norm",
    "safe_sqrt",
    "sgn",
    "ssa",
    "unit",
    "waypoints",
]
