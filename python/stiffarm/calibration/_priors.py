"""Priors of a calibration: what a lab knows of a parameter from outside the take (a
base-plate rigid body's registration, a measured marker offset, a spring law from a bench
test), as a value and a standard deviation. Each adds whitened residual rows
``(parameter - value) / sd`` to the least squares (a rotation's through the rotation vector of
the relative rotation), so that it enters the cost, the Jacobian, the covariance, the
profile intervals, the bootstrap and the search as a measurement does."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from .. import _rotations as rot
from .._arrays import as_float_array, as_real
from .._errors import StiffarmError, invalid

#: The parameters a prior may be given for, with what its ``Prior`` carries: ``sd`` (the
#: parameter's unit), ``sd_deg`` (a rotation), or both (the registration).
PRIORS = {
    "registration": ("sd", "sd_deg"),
    "marker_offset": ("sd",),
    "marker_rotation": ("sd_deg",),
    "tendon_offset": ("sd",),
    "spring_law": ("sd",),
}
_UNITS = {"registration": "mm", "marker_offset": "mm", "tendon_offset": "mm", "spring_law": ""}
_UNIT_OF = {"sd": lambda name: _UNITS[name] or "its unit", "sd_deg": lambda name: "deg"}
#: The standard deviations a prior takes (its unit; degrees for rotations): within them the
#: whitened rows stay far inside float64, as the measurement sigmas' range does.
SD_RANGE = (1e-9, 1e9)
SD_DEG_MIN, SD_DEG_MAX = 1e-7, 180.0
#: A rotation sd below this (deg) is warned about as radians taken for degrees: no tracked
#: body's axes are known on the arm to better than a hundredth of a degree, and the 0.002-0.02
#: a sd of 0.1-1 deg is in rad lies below it.
SD_DEG_WARN = 0.01


@dataclass(frozen=True)
class Prior:
    """What is known of one calibration parameter before the fit: its ``value`` and standard
    deviation, for :func:`calibrate`'s ``prior={name: Prior(...)}``.

    Attributes:
        value: the parameter as ``initial=`` takes it: ``registration`` a 4x4 transform from
            the base frame to the tracker's (mm), ``marker_offset`` ``(3,)`` mm,
            ``marker_rotation`` a unit quaternion ``[w, x, y, z]``, ``tendon_offset`` mm,
            ``spring_law`` the law's coefficients.
        sd: the standard deviation in the parameter's unit: mm for the registration's
            translation (one for every axis, or ``(3,)``), the marker offset (scalar or
            ``(3,)``) and the tendon offset; the coefficients' units for ``spring_law``
            (scalar or per coefficient). Not taken for ``marker_rotation``.
        sd_deg: the standard deviation of a rotation, in **degrees**, per axis of the
            rotation vector of the turn from ``value``: the registration's and the marker
            axes'. Below 0.01 deg a warning says it looks like radians.

    Standard deviations are finite and within ``[1e-9, 1e9]`` of their unit (``sd_deg`` within
    ``[1e-7, 180]``); checked where :func:`calibrate` takes the prior.
    """

    value: Any
    sd: Optional[ArrayLike] = None
    sd_deg: Optional[float] = None


@dataclass(frozen=True)
class PriorRows:
    """A checked prior: the parameter's entries it constrains (``entries`` of the block's
    flattened value, their ``target`` and ``sd``) and, for a rotation, the ``turn`` target
    quaternion and its sd (rad) on the block's first three entries."""

    name: str
    entries: np.ndarray
    target: np.ndarray
    sd: np.ndarray
    turn: Optional[np.ndarray] = None
    turn_sd: float = 0.0

    @property
    def size(self) -> int:
        return self.entries.size + (0 if self.turn is None else 3)

    def drawn(self, rng: np.random.Generator, entries: np.ndarray, turn: Optional[np.ndarray]):
        """The prior as a parametric bootstrap simulates it, like a measurement: its value
        drawn from ``N(fitted, sd)`` about the fitted ``entries`` and rotation ``turn``."""
        target = entries + rng.normal(0.0, 1.0, entries.size) * self.sd
        if self.turn is None or turn is None:
            return PriorRows(self.name, self.entries, target, self.sd)
        noise = rng.normal(0.0, self.turn_sd, 3)
        moved = rot.multiply(rot.from_rotation_vector(noise), turn)
        return PriorRows(self.name, self.entries, target, self.sd, moved, self.turn_sd)


def rotation_rows(
    target: np.ndarray, sd: float, omega: np.ndarray, reference: np.ndarray
) -> Tuple[np.ndarray, np.ndarray]:
    """The whitened rows ``log(target^* exp(omega) reference) / sd`` (rad over rad) of a
    rotation ``exp(omega) reference`` against its prior, and their derivative in ``omega``:
    ``J_l(r)^-1 R(target)^T J_l(omega) / sd`` (a left turn ``delta`` of ``exp(omega)`` is
    ``J_l(omega) delta``; carried into the target's frame and through the logarithm)."""
    turn = rot.multiply(
        rot.conjugate(target), rot.multiply(rot.from_rotation_vector(omega), reference)
    )
    r = rot.to_rotation_vector(turn)
    chain = np.linalg.solve(
        rot.left_jacobian(r), rot.to_matrix(target).T @ rot.left_jacobian(omega)
    )
    return r / sd, chain / sd


def _sd(name: str, value: Any, shape: Tuple[int, ...], unit: str) -> np.ndarray:
    low, high = SD_RANGE
    array = as_float_array("prior", value)
    try:
        full = np.broadcast_to(array, shape).astype(float)
    except ValueError:
        raise invalid(
            "prior", f"{name}: sd of shape {array.shape}, expected a scalar or {shape}"
        ) from None
    if not np.all(np.isfinite(full) & (full >= low) & (full <= high)):
        raise invalid(
            "prior",
            f"{name}: sd {value!r}, allowed: finite, within [{low:g}, {high:g}] {unit}".rstrip()
            + " (a standard deviation > 0)",
        )
    return full.reshape(-1).copy()


def _sd_deg(name: str, value: Any) -> float:
    try:
        degrees = as_real("prior", value, low=SD_DEG_MIN, high=SD_DEG_MAX, unit="deg")
    except StiffarmError as error:
        reason = str(error).split(": ", 1)[-1]
        raise invalid("prior", f"{name}: sd_deg {reason} (a standard deviation > 0)") from None
    if degrees < SD_DEG_WARN:
        warnings.warn(
            f"prior: {name} sd_deg={degrees:g} deg is {np.deg2rad(degrees):.3g} rad, tighter "
            f"than any tracked body's axes are known on an arm (over {SD_DEG_WARN:g} deg): "
            f"sd_deg is in degrees; if you meant {degrees:g} rad pass "
            f"sd_deg=np.rad2deg({degrees:g}) = {np.rad2deg(degrees):.3g}",
            UserWarning,
            stacklevel=4,
        )
    return float(np.deg2rad(degrees))


def _quaternion(name: str, value: Any) -> np.ndarray:
    q = as_float_array("prior", value).reshape(-1)
    if (
        q.shape != (4,)
        or not np.all(np.isfinite(q))
        or not np.isclose(np.linalg.norm(q), 1.0, atol=1e-6)
    ):
        raise invalid("prior", f"{name}: value {value!r}, expected a unit quaternion [w, x, y, z]")
    return q / np.linalg.norm(q)


def _transform(value: Any) -> Tuple[np.ndarray, np.ndarray]:
    matrix = as_float_array("prior", value)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise invalid(
            "prior", f"registration: expected a finite 4x4 transform, got shape {matrix.shape}"
        )
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise invalid("prior", "registration: its upper-left 3x3 is not a rotation")
    return rot.from_matrix(rotation), matrix[:3, 3].copy()


def _vector(name: str, value: Any, size: int) -> np.ndarray:
    array = as_float_array("prior", value).reshape(-1)
    if array.size != size or not np.all(np.isfinite(array)):
        raise invalid("prior", f"{name}: value {value!r}, expected {size} finite numbers")
    return array.copy()


def check_priors(
    prior: Optional[Mapping[str, Any]], free: Sequence[str], law_size: int
) -> Tuple[List[PriorRows], Dict[str, Any]]:
    """The checked priors of :func:`calibrate` (``law_size``: the spring law's coefficients)
    and the start values they give (as ``initial=`` takes them)."""
    if prior is None:
        return [], {}
    if not isinstance(prior, Mapping):
        raise invalid(
            "prior",
            "expected a dict such as {'registration': stiffarm.Prior(T, sd=1.0, sd_deg=0.5)}, "
            f"got {type(prior).__name__}",
        )
    out: List[PriorRows] = []
    starts: Dict[str, Any] = {}
    for name, item in prior.items():
        if name not in PRIORS:
            raise invalid("prior", f"{name!r} takes no prior; allowed: {', '.join(PRIORS)}")
        if name not in free:
            raise invalid(
                "prior",
                f"a prior on {name!r}, which is held (not in free): free it, or give its value "
                "as initial= to hold it there",
            )
        if not isinstance(item, Prior):
            raise invalid(
                "prior",
                f"{name}: expected a stiffarm.Prior(value, sd=..., sd_deg=...), got {item!r}",
            )
        takes = PRIORS[name]
        for part in ("sd", "sd_deg"):
            given = getattr(item, part) is not None
            if given != (part in takes):
                wanted = " and ".join(f"{part} ({_UNIT_OF[part](name)})" for part in takes)
                raise invalid(
                    "prior",
                    f"{name}: {part} {'is not taken' if given else 'is missing'}; its Prior "
                    f"takes {wanted}",
                )
        if name == "registration":
            q, t = _transform(item.value)
            out.append(
                PriorRows(
                    name,
                    np.arange(3, 6),
                    t,
                    _sd(name, item.sd, (3,), "mm"),
                    q,
                    _sd_deg(name, item.sd_deg),
                )
            )
            starts[name] = np.asarray(item.value, dtype=float)
        elif name == "marker_rotation":
            q = _quaternion(name, item.value)
            out.append(
                PriorRows(
                    name, np.arange(0), np.zeros(0), np.zeros(0), q, _sd_deg(name, item.sd_deg)
                )
            )
            starts[name] = q
        else:
            size = {"marker_offset": 3, "tendon_offset": 1, "spring_law": law_size}[name]
            value = _vector(name, item.value, size)
            out.append(
                PriorRows(name, np.arange(size), value, _sd(name, item.sd, (size,), _UNITS[name]))
            )
            starts[name] = value if name != "tendon_offset" else float(value[0])
    return out, starts
