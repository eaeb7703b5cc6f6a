"""The calibration's arguments checked once and assembled into its problem: the settings, the
noise, what is free, the start values and the registration guessed from the data."""

from __future__ import annotations

import warnings
from typing import (
    Any,
    Dict,
    Iterator,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Union,
)

import numpy as np
from numpy.typing import ArrayLike

from .. import _rotations as rot
from .._arm import Arm
from .._arrays import as_float_array, as_real
from .._bounds import reference_ring
from .._core import Model
from .._errors import StiffarmError, invalid
from ._measurements import MARKER_ERROR_RATIO, Measurements
from ._priors import PriorRows, check_priors
from ._problem import KINDS, PARAMETERS, Block, FitProblem, measured_kinds

#: The robust losses of ``scipy.optimize.least_squares``.
_LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
#: The sigmas a fit starts from when none are given: position mm, orientation rad, force N.
DEFAULT_SIGMA = {"position": 1.0, "orientation": float(np.deg2rad(1.0)), "force": 0.1}
_SIGMA_UNITS = {"position": "mm", "orientation": "rad", "force": "N"}
#: The sigmas a fit takes, in each kind's unit (mm, rad, N). Below 1e-9 (a picometre, a
#: nanoradian, a nanonewton) no instrument measures, and 1e9 (1000 km, turns beyond any
#: angle, a megatonne's weight) is no measurement. Within the range every number the fit
#: forms stays far inside float64: whitened residuals (up to the no-pose penalty of 1e6
#: units) below 1e15 and their squares below 1e30, the whitened Jacobian's singular values
#: and their squared inverses (the covariance) finite. Outside it they overflow or underflow
#: (``sigma=1e300`` gave NaN standard errors beside ``success=True``, ``1e-300`` a raw SVD
#: error). An estimated sigma is held at the range's floor (noise-free data; a warning says
#: so).
SIGMA_RANGE = (1e-9, 1e9)
#: An orientation sigma above this (rad, 5 deg) is warned about as degrees taken for rad: a
#: tracked body's orientation noise is 0.05-1 deg, and the 0.1-5 a sigma in degrees is
#: typed as lies above it in rad (0.5 rad is 29 deg: 57x a 0.5 deg noise, so the
#: orientations weigh 3,300x too little). The same 5 deg bounds an estimated sigma.
ORIENTATION_SIGMA_LIMIT = float(np.deg2rad(5.0))


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


# -- validation --------------------------------------------------------------------------
def _tip_forces(argument: str, prefix: str, value: Any, count: int) -> Optional[np.ndarray]:
    """Known tip forces for ``count`` samples, N: ``(3,)`` for all or ``(count, 3)``."""
    if value is None:
        return None
    given = as_float_array(argument, value)
    try:
        return np.broadcast_to(given, (count, 3)).copy()
    except ValueError:
        raise invalid(
            argument, f"{prefix}expected N of shape (3,) or ({count}, 3), got {given.shape}"
        ) from None


def _settings(data: Union[Measurements, Sequence[Measurements]]) -> Tuple[List[Measurements], bool]:
    single = isinstance(data, Measurements)
    settings = [data] if single else data
    if not (
        isinstance(settings, (list, tuple))
        and settings
        and all(isinstance(d, Measurements) for d in settings)
    ):
        raise invalid(
            "data",
            f"expected a Measurements or a non-empty list of them, got {type(data).__name__}",
        )
    for s, item in enumerate(settings):
        if not measured_kinds(item):
            where = "" if single else f"setting {s} "
            raise invalid(
                "data", f"{where}measures nothing but the tendon (no position, quaternion or force)"
            )
    return _without_flagged_frames(list(settings), single), single


def _without_flagged_frames(settings: List[Measurements], single: bool) -> List[Measurements]:
    """Each setting without the frames :meth:`Measurements.flagged_frames` flags (a marker
    error far above its median: a mislabel, whose pose is wrong, not noisy), with a warning
    that says how many and which."""
    out = []
    for s, data in enumerate(settings):
        flagged = data.flagged_frames()
        if not flagged.any():
            out.append(data)
            continue
        where = "" if single else f"setting {s}: "
        shown = ", ".join(str(i) for i in np.flatnonzero(flagged)[:8])
        warnings.warn(
            f"data: {where}{int(flagged.sum())} of {len(data)} frames left out (samples {shown}"
            f"{', ...' if flagged.sum() > 8 else ''}): their marker_error is above "
            f"{data._marker_error_limit():.3g} mm, over {MARKER_ERROR_RATIO:g}x the median: "
            "mislabelled markers, whose pose is wrong; to keep them pass "
            "dataclasses.replace(data, marker_error=None)",
            UserWarning,
            stacklevel=4,
        )
        out.append(data._rows(~flagged))
    return out


def _check_samples(settings: List[Measurements]) -> None:
    """What the model cannot take: quaternion rows that are no orientation (a lost frame
    written as zeros). Encoder readings are checked with the tendon offset, in ``_model``."""
    for s, data in enumerate(settings):
        if data.quaternion is not None:
            norms = np.linalg.norm(data.quaternion, axis=1)
            bad = np.flatnonzero((norms < 0.1) | (norms > 10.0))
            if bad.size:
                raise invalid(
                    "data",
                    f"setting {s}, sample {bad[0]}: a quaternion of norm {norms[bad[0]]:.3g} is no "
                    "orientation (a lost frame?): drop the sample",
                )


def _measured_kinds(settings: List[Measurements]) -> List[str]:
    held = {kind for data in settings for kind in measured_kinds(data)}
    return [kind for kind in KINDS if kind in held]


def _sigma(
    sigma: Optional[Mapping[str, float]], measured: Sequence[str]
) -> Tuple[Dict[str, float], bool]:
    if sigma is None:
        return dict(DEFAULT_SIGMA), True
    if not isinstance(sigma, Mapping):
        raise invalid("sigma", f"expected a dict such as {{'position': 0.5}}, got {sigma!r}")
    unknown = set(sigma) - set(KINDS)
    if unknown:
        raise invalid("sigma", f"unknown kinds {sorted(unknown, key=str)}; allowed {list(KINDS)}")
    out = dict(DEFAULT_SIGMA)
    low, high = SIGMA_RANGE
    for kind, value in sigma.items():
        unit = _SIGMA_UNITS[kind]
        try:
            out[kind] = as_real("sigma", value, low=low, high=high, unit=unit)
        except StiffarmError as error:
            reason = str(error).split(": ", 1)[-1]
            raise invalid(
                "sigma",
                f"{kind}: {reason} (the noise per coordinate; beyond this range the fit's "
                "whitened residuals or its covariance leave float64's range)",
            ) from None
    if "orientation" in sigma and out["orientation"] > ORIENTATION_SIGMA_LIMIT:
        given = out["orientation"]
        warnings.warn(
            f"sigma: orientation {given:g} rad is {np.rad2deg(given):.3g} deg, more than any "
            f"motion-capture system's orientation noise (under "
            f"{np.rad2deg(ORIENTATION_SIGMA_LIMIT):g} deg): sigma is in rad; if you meant "
            f"{given:g} deg pass np.deg2rad({given:g}) = {np.deg2rad(given):.3g}",
            UserWarning,
            stacklevel=3,
        )
    missing = [kind for kind in measured if kind not in sigma]
    if missing:
        raise invalid(
            "sigma",
            f"no sigma for {', '.join(missing)} (measured): give one for every measured kind "
            f"({', '.join(f'{k!r}: {_SIGMA_UNITS[k]}' for k in measured)}), or sigma=None to "
            "estimate them from the residuals",
        )
    return out, False


def _free(free: Union[str, Sequence[str]]) -> Tuple[str, ...]:
    if not isinstance(free, (str, list, tuple)):
        raise invalid("free", f"expected parameter names such as ('stiffness',), got {free!r}")
    names = (free,) if isinstance(free, str) else tuple(free)
    unknown = [name for name in names if name not in PARAMETERS]
    if unknown:
        raise invalid("free", f"unknown parameters {unknown}; allowed {list(PARAMETERS)}")
    if not names:
        raise invalid("free", "expected at least one parameter to fit")
    return tuple(name for name in PARAMETERS if name in names)


def _initial(initial: Any) -> Dict[str, Any]:
    if initial is None:
        return {}
    if isinstance(initial, Mapping):
        unknown = set(initial) - set(PARAMETERS)
        if unknown:
            raise invalid(
                "initial", f"unknown parameters {sorted(unknown)}; allowed {list(PARAMETERS)}"
            )
        return dict(initial)
    return {"stiffness": initial}


def _priors(
    prior: Optional[Mapping[str, Any]], free: Tuple[str, ...], arm: Arm, initial: Dict[str, Any]
) -> Tuple[List[PriorRows], Dict[str, Any]]:
    """The checked priors and the start values they give where ``initial`` gives none."""
    law_size = _law_coefficients(arm, initial, free).size if "spring_law" in free else 0
    rows, starts = check_priors(prior, free, law_size)
    return rows, {name: value for name, value in starts.items() if name not in initial}


def _registration(value: Any, argument: str = "initial") -> Tuple[np.ndarray, np.ndarray]:
    """A 4x4 rigid transform (mm) as ``(quaternion, translation)``; errors blame
    ``argument`` (``initial``, or ``registration`` in :func:`expected_uncertainty`)."""
    label = "" if argument == "registration" else "registration: "
    matrix = as_float_array(argument, value)
    if matrix.shape != (4, 4):
        raise invalid(argument, f"{label}expected a 4x4 transform, got shape {matrix.shape}")
    rotation = matrix[:3, :3]
    if not np.all(np.isfinite(matrix)):
        raise invalid(argument, f"{label}expected finite values")
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise invalid(argument, f"{label}its upper-left 3x3 is not a rotation")
    return rot.from_matrix(rotation), matrix[:3, 3].copy()


def _unit_quaternion(name: str, value: Any) -> np.ndarray:
    q = as_float_array("initial", value).reshape(-1)
    if q.shape != (4,) or not np.isclose(np.linalg.norm(q), 1.0, atol=1e-6):
        raise invalid("initial", f"{name}: expected a unit quaternion [w, x, y, z], got {value!r}")
    return q


def _law_coefficients(arm: Arm, initial: Dict[str, Any], free: Tuple[str, ...]) -> np.ndarray:
    if "spring_law" in initial:
        c = as_float_array("initial", initial["spring_law"]).reshape(-1)
        if c.size == 0:
            raise invalid("initial", "spring_law: expected at least one coefficient")
        return c
    laws = arm.spring_law
    if laws is not None and len(set(laws)) == 1 and laws[0].kind == "polynomial":
        return np.array(laws[0].coefficients)
    if "spring_law" in free:
        raise invalid(
            "free",
            "'spring_law' fits a polynomial law's coefficients: give an arm with one "
            "SpringLaw.polynomial(...) for every segment, or initial={'spring_law': [c0, ...]}",
        )
    return np.zeros(0)


def _start(name: str, value: Any, shape: Tuple[int, ...], argument: str = "initial") -> np.ndarray:
    """A start value of parameter ``name``: finite, broadcast to ``shape``; errors blame
    ``argument`` (``initial``, or the parameter's own argument in
    :func:`expected_uncertainty`)."""
    label = "" if argument == name else f"{name}: "
    array = as_float_array(argument, value)
    try:
        full = np.broadcast_to(array, shape).astype(float)
    except ValueError:
        raise invalid(argument, f"{label}expected shape {shape}, got {array.shape}") from None
    if not np.all(np.isfinite(full)):
        raise invalid(argument, f"{label}expected finite values, got {value!r}")
    return full.copy()


def _blocks(
    arm: Arm,
    n_settings: int,
    free: Tuple[str, ...],
    initial: Dict[str, Any],
    low: np.ndarray,
    high: np.ndarray,
    start: np.ndarray,
) -> Dict[str, Block]:
    segments, springs = arm.n_segments, arm.n_springs
    shape = (n_settings, segments, springs)

    def block(name, value, lower, upper, scale, labels, held=None):
        value = np.asarray(value, dtype=float).copy()
        is_free = np.full(value.shape, name in free)
        if held is not None:
            is_free &= ~held
        return Block(
            name,
            value,
            is_free,
            np.broadcast_to(lower, value.shape).astype(float),
            np.broadcast_to(upper, value.shape).astype(float),
            np.broadcast_to(scale, value.shape).astype(float),
            labels,
        )

    def stiffness_label(s: int, i: int, v: int) -> str:
        return f"stiffness[{i}, {v}]" if n_settings == 1 else f"stiffness[{s}, {i}, {v}]"

    lows = np.broadcast_to(low.reshape(segments, springs), shape)
    highs = np.broadcast_to(high.reshape(segments, springs), shape)
    # Per segment: (start, lower and upper bound, typical size).
    geometry = {
        "rest_length": (arm.rest_length, 1e-6, np.inf, np.maximum(arm.rest_length, 1.0)),
        "spring_radius": (arm.spring_radius, 1e-6, np.inf, np.maximum(arm.spring_radius, 1.0)),
        "plate_thickness": (arm.plate_thickness, 0.0, np.inf, np.maximum(arm.plate_thickness, 1.0)),
        "ring_offset": (0.0, -np.pi, np.pi, 0.1),
    }
    laws = _law_coefficients(arm, initial, free)
    registration_t = (
        _registration(initial["registration"])[1] if "registration" in initial else np.zeros(3)
    )
    return {
        "stiffness": block(
            "stiffness",
            start,
            lows,
            highs,
            0.5 * (lows + highs),
            [stiffness_label(*index) for index in np.ndindex(shape)],
            held=(lows == highs),
        ),
        "registration": block(
            "registration",
            np.concatenate([np.zeros(3), registration_t]),
            -np.inf,
            np.inf,
            np.array([1.0, 1.0, 1.0, 100.0, 100.0, 100.0]),
            [f"registration.rotation_{a}" for a in "xyz"]
            + [f"registration.translation_{a}" for a in "xyz"],
        ),
        "marker_offset": block(
            "marker_offset",
            _start("marker_offset", initial.get("marker_offset", np.zeros(3)), (3,)),
            -np.inf,
            np.inf,
            10.0,
            [f"marker_offset.{a}" for a in "xyz"],
        ),
        "marker_rotation": block(
            "marker_rotation",
            np.zeros(3),
            -np.inf,
            np.inf,
            1.0,
            [f"marker_rotation.{a}" for a in "xyz"],
        ),
        "tendon_offset": block(
            "tendon_offset",
            _start("tendon_offset", initial.get("tendon_offset", 0.0), ()),
            -np.inf,
            np.inf,
            10.0,
            ["tendon_offset"],
        ),
        **{
            name: block(
                name,
                _start(name, initial.get(name, default), (segments,)),
                lower,
                upper,
                scale,
                [f"{name}[{i}]" for i in range(segments)],
            )
            for name, (default, lower, upper, scale) in geometry.items()
        },
        "spring_law": block(
            "spring_law",
            laws,
            -np.inf,
            np.inf,
            (1.0 / float(np.mean(arm.rest_length))) ** (np.arange(laws.size) + 1.0),
            [f"spring_law[{j}]" for j in range(laws.size)],
        ),
    }


def _stiffness_start(
    arm: Arm, value: Any, n_settings: int, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    shape = (n_settings, arm.n_segments, arm.n_springs)
    if value is None:
        ring = reference_ring(arm, low, high, None, "uniform").reshape(shape[1:])
        return np.broadcast_to(ring, shape).copy()
    array = as_float_array("initial", value)
    try:
        full = np.broadcast_to(array.reshape(array.shape if array.ndim > 1 else shape[1:]), shape)
    except ValueError:  # a wrong count or shape
        raise invalid(
            "initial", f"stiffness: expected shape {shape[1:]} or {shape}, got {array.shape}"
        ) from None
    if not np.all(np.isfinite(full) & (full > 0)):
        raise invalid("initial", "stiffness: expected finite values > 0 N/mm")
    clipped = np.clip(full, low.reshape(shape[1:]), high.reshape(shape[1:]))
    if np.any(clipped != full):
        warnings.warn(
            f"initial: {int(np.sum(clipped != full))} stiffnesses lie outside k_min..k_max and "
            "start on the bound",
            UserWarning,
            stacklevel=3,
        )
    return clipped.copy()


def _fit_problem(
    arm: Arm,
    settings: List[Measurements],
    free: Tuple[str, ...],
    sigma: Dict[str, float],
    model: Model,
    gravity: Optional[ArrayLike],
    initial: Dict[str, Any],
    low: np.ndarray,
    high: np.ndarray,
    stiffness: np.ndarray,
) -> FitProblem:
    loaded = gravity is not None or any(d.tip_force is not None for d in settings)
    # The core's table: loads and spring laws need exact lengths.
    arm._check_model(model, loaded=loaded)
    g = None if gravity is None else as_float_array("gravity", gravity)
    if g is not None and (g.shape != (3,) or not np.all(np.isfinite(g))):
        raise invalid("gravity", f"expected three finite values (m/s^2), got {gravity!r}")
    registration0 = (
        _registration(initial["registration"])[0]
        if "registration" in initial
        else np.array([1.0, 0, 0, 0])
    )
    marker0 = (
        _unit_quaternion("marker_rotation", initial["marker_rotation"])
        if "marker_rotation" in initial
        else np.array([1.0, 0, 0, 0])
    )
    blocks = _blocks(arm, len(settings), free, initial, low, high, stiffness)
    if "stiffness" not in free and "stiffness" not in initial:
        raise invalid("initial", "stiffness is held (not in free): give initial={'stiffness': ...}")
    if g is not None and np.linalg.norm(g) > 100.0:
        warnings.warn(
            f"gravity: |g| = {np.linalg.norm(g):.4g} m/s^2; mm/s^2 by mistake? (Earth's is 9.81)",
            UserWarning,
            stacklevel=3,
        )
    offset = float(blocks["tendon_offset"].value)
    for s, data in enumerate(settings):
        short = np.flatnonzero(data.tendon_length + offset <= 0)
        if short.size:
            raise invalid(
                "data",
                f"setting {s}, sample {short[0]}: the tendon reading {data.tendon_length[short[0]]}"
                f" mm plus the offset {offset} mm is not a length > 0",
            )
    problem = FitProblem(arm, settings, blocks, free, sigma, model, g, (registration0, marker0))
    problem.law_given = "spring_law" in initial
    try:
        problem.arm_for({name: block.value for name, block in blocks.items()})
    except StiffarmError as error:
        raise invalid("initial", f"its geometry is not an arm's: {error}") from None
    return problem


# -- fitting -----------------------------------------------------------------------------
#: Samples per setting evaluated at a time where a Jacobian is assembled or factored: the
#: model's per-sample derivatives (several times the Jacobian's size) exist for one piece
#: at a time, never for all samples.
_PIECE = 2048


def _by_setting(problem: FitProblem) -> Iterator[Tuple[int, Measurements]]:
    """Each setting's samples in pieces of at most ``_PIECE`` (views), with the setting."""
    for s, data in enumerate(problem.settings):
        for begin in range(0, len(data), _PIECE):
            yield s, data._take(begin, min(begin + _PIECE, len(data)))


def _unit(q: np.ndarray) -> np.ndarray:
    """Measured quaternions as unit ones (as ``FitProblem.measured`` gives them)."""
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _agreement(moment: np.ndarray) -> float:
    """:func:`rot.agreement` of quaternions from their ``sum q q^T``."""
    values = np.linalg.eigvalsh(moment)
    return float(values[-1] / values.sum())


def _check_orientation_order(problem: FitProblem) -> None:
    """Warn where the measured orientations disagree with any single registration, and say
    so when reordering them from ``[x, y, z, w]`` would make them agree. The samples are
    taken a piece at a time (their ``sum q q^T`` is what the test needs)."""
    values = problem.unpack(problem.theta())
    given, swapped, seen_any = np.zeros((4, 4)), np.zeros((4, 4)), False
    for s, data in _by_setting(problem):
        if data.quaternion is None:
            continue
        try:
            seen = problem.predict(
                values, values["stiffness"][s], data.tendon_length, data.tip_force, False
            )
        except StiffarmError:
            return
        body = rot.conjugate(seen["quaternion"])
        q = _unit(data.quaternion)
        turns = rot.multiply(q, body)
        given += turns.T @ turns
        turns = rot.multiply(q[:, [3, 0, 1, 2]], body)
        swapped += turns.T @ turns
        seen_any = True
    if not seen_any:
        return
    # 1 - agreement: the orientations' scatter about one registration (rad^2 / 4 per sample).
    scatter = 1.0 - _agreement(given)
    reordered = 1.0 - _agreement(swapped)
    if reordered < 0.25 * scatter:
        warnings.warn(
            "quaternion: reordered from [x, y, z, w] the measured orientations agree far better "
            f"with one registration (scatter {reordered:.2g} against {scatter:.2g} as given): "
            "they look like [x, y, z, w] (Motive's and ROS's order); pass q[:, [3, 0, 1, 2]]",
            UserWarning,
            stacklevel=3,
        )
    elif scatter > 0.1:
        warnings.warn(
            "quaternion: the measured orientations are not one registration away from the "
            f"model's at the start (scatter {scatter:.2g}; a tracker's is about 1e-4)",
            UserWarning,
            stacklevel=3,
        )


class _PointPairs:
    """The means of model points and measured ones and their centred cross-covariance, added
    a piece at a time (pieces combined by the parallel-axis rule): what the best rotation of
    the one onto the other (Kabsch) needs, without holding the points."""

    def __init__(self) -> None:
        self.count, self.cross = 0, np.zeros((3, 3))
        self.point_mean, self.measured_mean = np.zeros(3), np.zeros(3)
        self.point_moment = np.zeros((3, 3))

    def add(self, p: np.ndarray, y: np.ndarray) -> None:
        n, p_mean, y_mean = len(p), p.mean(axis=0), y.mean(axis=0)
        total = self.count + n
        dp, dy = p_mean - self.point_mean, y_mean - self.measured_mean
        share = self.count * n / total
        self.cross = self.cross + (p - p_mean).T @ (y - y_mean) + share * np.outer(dp, dy)
        self.point_moment = self.point_moment + (p - p_mean).T @ (p - p_mean)
        self.point_moment = self.point_moment + share * np.outer(dp, dp)
        self.point_mean = self.point_mean + dp * (n / total)
        self.measured_mean = self.measured_mean + dy * (n / total)
        self.count = total

    def rotation(self) -> np.ndarray:
        """The rotation matrix that best maps the centred model points onto the measured."""
        u, _, vt = np.linalg.svd(self.cross)
        flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
        return vt.T @ flip @ u.T

    def spans_a_plane(self) -> bool:
        """Whether the model points fix a rotation (not all on one line)."""
        spread = np.linalg.eigvalsh(self.point_moment)
        return self.count >= 3 and spread[1] > 1e-6 * max(spread[2], 1e-300)


def _guess_registration(problem: FitProblem) -> None:
    """A first registration from the data at the start's parameters: the chordal mean of
    ``q_meas q_model^*`` where orientations are measured, else the best rotation of the
    model's points onto the measured ones; the translation from the means. The samples are
    taken a piece at a time: the turns' ``sum q q^T`` and the points' :class:`_PointPairs`
    are what the guess needs."""
    values = problem.unpack(problem.theta())
    values["registration"][:] = 0.0
    saved = problem.registration0
    problem.registration0 = np.array([1.0, 0.0, 0.0, 0.0])
    moment, turned, pairs = np.zeros((4, 4)), False, _PointPairs()
    try:
        for s, data in _by_setting(problem):
            seen = problem.predict(
                values, values["stiffness"][s], data.tendon_length, data.tip_force, False
            )
            if data.quaternion is not None:
                turns = rot.multiply(_unit(data.quaternion), rot.conjugate(seen["quaternion"]))
                moment += turns.T @ turns
                turned = True
            if data.position is not None:
                pairs.add(seen["position"], data.position)
    except StiffarmError:
        problem.registration0 = saved
        return
    if turned:
        top = np.linalg.eigh(moment)[1][:, -1]
        q = top if top[0] >= 0 else -top
    elif pairs.count >= 3:
        q = rot.from_matrix(pairs.rotation())
    else:
        q = saved
    problem.registration0 = q
    if pairs.count:
        problem.blocks["registration"].value[3:] = (
            pairs.measured_mean - rot.to_matrix(q) @ pairs.point_mean
        )
