"""Stiffness bounds and reference rings shared by the controller and the inverse problems."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ._arm import Arm
from ._arrays import as_float_array
from ._errors import invalid

_PREFER = ("uniform", "soft", "stiff")


def per_spring(name: str, value: ArrayLike, arm: Arm) -> np.ndarray:
    """A scalar or an array broadcastable to ``(n_segments, n_springs)``, flattened: a new
    array, never a view of the caller's (objects keep what this returns)."""
    array = as_float_array(name, value)
    shape = (arm.n_segments, arm.n_springs)
    try:
        full = np.broadcast_to(array, shape)
    except ValueError:
        raise invalid(
            name,
            f"expected a scalar or an array broadcastable to {shape} "
            f"(n_segments, n_springs), got shape {array.shape}",
        ) from None
    return np.array(full.reshape(-1))


def spring_bounds(arm: Arm, k_min: ArrayLike, k_max: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """``(k_min, k_max)`` per spring, flattened, checked by the core (in range, ``k_min <=
    k_max``)."""
    low, high = per_spring("k_min", k_min, arm), per_spring("k_max", k_max, arm)
    arm._core.check_bounds(low.tolist(), high.tolist())
    return low, high


def reference_ring(
    arm: Arm, low: np.ndarray, high: np.ndarray, reference: Optional[ArrayLike], prefer: str
) -> np.ndarray:
    """The stiffness to stay close to: ``reference`` itself, or a uniform ring per segment at
    the middle (``"uniform"``), the lower (``"soft"``) or the upper (``"stiff"``) bounds."""
    if prefer not in _PREFER:
        raise invalid("prefer", f"got {prefer!r}, allowed: {', '.join(map(repr, _PREFER))}")
    if reference is not None:
        ref = as_float_array("reference", reference)
        if ref.size != low.size:
            raise invalid(
                "reference",
                f"expected {low.size} values (n_segments, n_springs), got shape {ref.shape}",
            )
        return ref.reshape(-1)
    level = {"uniform": 0.5 * (low + high), "soft": low, "stiff": high}[prefer]
    ring = level.reshape(arm.n_segments, arm.n_springs).mean(axis=1, keepdims=True)
    return np.broadcast_to(ring, (arm.n_segments, arm.n_springs)).reshape(-1).copy()
