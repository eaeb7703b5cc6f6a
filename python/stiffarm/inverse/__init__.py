"""Inverse problems (beyond the paper): the stiffness that puts the tip at a target, the tip
stiffness the bounds allow there, and the reachable positions."""

from ._reach import reachable
from ._shaping import stiffness_range
from ._solve import solve_stiffness

__all__ = ["reachable", "solve_stiffness", "stiffness_range"]
