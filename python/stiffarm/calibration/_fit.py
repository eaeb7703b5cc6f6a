"""Calibrating an arm from lab data: :func:`calibrate`, its :class:`Calibration`
and :func:`expected_uncertainty` for planning an experiment."""

from __future__ import annotations

import html
import warnings
from dataclasses import dataclass, replace
from typing import (
    Any,
    Callable,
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

from .. import _display, _progress
from .. import _rotations as rot
from .._arm import DEFAULT_MODEL, Arm, as_arm
from .._arrays import Seed, as_count, as_float_array, as_real, as_seed, require
from .._bounds import reference_ring, spring_bounds
from .._core import Model
from .._errors import SolverError, StiffarmError, invalid
from .._results import Prediction, Result
from ._measurements import Measurements, _unchecked
from ._problem import KINDS, PARAMETERS, PENALTY, Block, FitProblem, measured_kinds
from ._trf import TOLERANCE, robust, trf
from ._uncertainty import PULL, Combination, Uncertainty, analyse, fold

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
#: Several starts: each runs to this relative cost tolerance (or this many evaluations), and
#: the best ``_FINISHED`` go on to convergence.
_SCREEN = 1e-4
_SCREEN_EVALUATIONS = 60
_FINISHED = 2
#: With the sigmas estimated, the fit is repeated this many times with the sigmas rescaled.
_REFITS = 2
#: Residuals whose RMS is this many sigmas are warned about.
_TOO_LARGE = 2.0


@dataclass(frozen=True, repr=False, eq=False)
class Calibration(Result):
    """A calibrated arm (from :func:`calibrate`).

    Attributes:
        arm: the calibrated :class:`Arm` (its geometry and spring law as fitted).
        stiffness: ``(n_segments, n_springs)`` N/mm, or ``(n_settings, n_segments,
            n_springs)`` when ``data`` was a list of settings.
        parameters: every parameter by name (free or held): ``registration`` the 4x4
            transform from the base frame to the tracker's (mm), ``marker_offset`` mm,
            ``marker_rotation`` the tracked body's axes in the top plate's frame as a
            quaternion, ``tendon_offset`` mm, the geometry per segment, ``spring_law``'s
            coefficients. Also as attributes: ``calibration.registration``.
        uncertainty: the :class:`Uncertainty` (also ``cov``, ``stderr``, ``rank``,
            ``identifiable``, ``unidentifiable`` here).
        sigma: the sigma of each measured kind (mm, rad, N); ``sigma_estimated`` when they
            were estimated from the residuals (``sigma=None``).
        residuals: by kind with its unit, model minus measured over every sample of every
            setting in order: ``position_mm`` ``(n, 3)``, ``orientation_deg`` ``(n,)`` the
            rotation angle between them, ``force_N`` ``(n,)``.
        rms: the RMS of each kind's residual (``position_mm`` of ``|residual|``).
        success: whether the solver reports convergence.
        status: ``"converged"`` (a tolerance met) or ``"max_evaluations"`` (``max_nfev``
            reached first).
        message: the solver's report, in words (and where an estimated sigma was held at its
            floor, that the data look noise-free).
        nfev: how many times the model was evaluated.
        cost: the final cost (whitened, with the pull).
        at_bound: the labels of the stiffnesses that ended on a bound (their standard errors
            assume an interior optimum).
    """

    arm: Arm
    stiffness: np.ndarray
    parameters: Dict[str, Any]
    uncertainty: Uncertainty
    sigma: Dict[str, float]
    sigma_estimated: bool
    residuals: Dict[str, np.ndarray]
    rms: Dict[str, float]
    success: bool
    status: str
    message: str
    nfev: int
    cost: float
    at_bound: List[str]
    free: Tuple[str, ...]
    _problem: FitProblem
    _theta: np.ndarray

    @property
    def cov(self) -> np.ndarray:
        return self.uncertainty.cov

    @property
    def stderr(self) -> Dict[str, np.ndarray]:
        return self.uncertainty.stderr

    @property
    def rank(self) -> int:
        return self.uncertainty.rank

    @property
    def identifiable(self) -> List[Combination]:
        return self.uncertainty.identifiable

    @property
    def unidentifiable(self) -> List[str]:
        return self.uncertainty.unidentifiable

    @property
    def parameter_names(self) -> List[str]:
        return self.uncertainty.parameter_names

    # The parameters besides the stiffness, as ``parameters[...]`` holds them (fitted or held).
    @property
    def registration(self) -> np.ndarray:
        """``(4, 4)`` the rigid transform from the base frame to the tracker's, mm."""
        return self.parameters["registration"]

    @property
    def marker_offset(self) -> np.ndarray:
        """``(3,)`` the tracked point in the top plate's frame, mm."""
        return self.parameters["marker_offset"]

    @property
    def marker_rotation(self) -> np.ndarray:
        """``(4,)`` the tracked body's axes in the top plate's frame, a quaternion."""
        return self.parameters["marker_rotation"]

    @property
    def tendon_offset(self) -> np.ndarray:
        """The offset added to every encoder reading, mm."""
        return self.parameters["tendon_offset"]

    @property
    def rest_length(self) -> np.ndarray:
        """``(n_segments,)`` mm."""
        return self.parameters["rest_length"]

    @property
    def spring_radius(self) -> np.ndarray:
        """``(n_segments,)`` mm."""
        return self.parameters["spring_radius"]

    @property
    def plate_thickness(self) -> np.ndarray:
        """``(n_segments,)`` mm."""
        return self.parameters["plate_thickness"]

    @property
    def ring_offset(self) -> np.ndarray:
        """``(n_segments,)`` rad."""
        return self.parameters["ring_offset"]

    @property
    def spring_law(self) -> np.ndarray:
        """The polynomial law's coefficients (see :class:`SpringLaw`)."""
        return self.parameters["spring_law"]

    def predict(
        self,
        tendon_length: ArrayLike,
        tip_force: Optional[ArrayLike] = None,
        setting: int = 0,
    ) -> Prediction:
        """What the tracker would see at encoder readings ``tendon_length`` (``(n,)`` mm)
        with known tip forces ``(n, 3)`` N (tracker's frame), at stiffness setting
        ``setting``, with the standard error of each position coordinate."""
        problem = self._problem
        tendon = as_float_array("tendon_length", tendon_length).reshape(-1)
        if tendon.size == 0:
            raise invalid("tendon_length", "expected at least one encoder reading (mm)")
        if (
            isinstance(setting, bool)
            or not isinstance(setting, (int, np.integer))
            or not 0 <= setting < len(problem.settings)
        ):
            raise invalid("setting", f"got {setting}, allowed 0..{len(problem.settings) - 1}")
        force = _tip_forces("tip_force", "", tip_force, tendon.size)
        seen, d = problem.position_gradient(self._theta, setting, tendon, force)
        variance = np.einsum("nri,ij,nrj->nr", d, self.cov, d)
        hidden = self.uncertainty.null_share(d)
        stderr = np.where(hidden > 1e-4, np.inf, np.sqrt(np.maximum(variance, 0.0)))
        return Prediction(seen["position"], seen["quaternion"], seen["tendon_force"], stderr)

    def summary(self) -> str:
        """A readable report: data, fit, residuals against sigma, what is and is not known."""
        problem = self._problem
        samples = sum(len(data) for data in problem.settings)
        lines = [
            f"Calibration of a {self.arm.n_segments}-segment arm from {samples} samples in "
            f"{_count(len(problem.settings), 'stiffness setting')}; {problem.model!r}",
            f"free: {', '.join(self.free)}; solver: {self.message} ({self.nfev} evaluations)",
        ]
        for kind, value in self.rms.items():
            name = kind.rsplit("_", 1)[0]
            sigma = self.sigma[name]
            shown = np.rad2deg(sigma) if name == "orientation" else sigma
            unit = kind.rsplit("_", 1)[1]
            lines.append(
                f"rms {name}: {value:.4g} {unit} (sigma {shown:.3g} {unit}"
                f"{', estimated' if self.sigma_estimated else ''})"
            )
        if self.at_bound:
            lines.append(f"at a bound: {', '.join(self.at_bound)}")
        lines.append(self.uncertainty.summary())
        return "\n".join(lines)

    def __repr__(self) -> str:
        rms = ", ".join(f"{kind} {value:.3g}" for kind, value in self.rms.items())
        return (
            f"Calibration({_count(self.arm.n_segments, 'segment')}, "
            f"{_count(len(self._problem.settings), 'setting')}, rank {self.rank} of "
            f"{self.uncertainty.n_parameters}, rms {rms}, free: {', '.join(self.free)})"
        )

    def _repr_html_(self) -> str:
        summary = html.escape(self.summary())
        return _display.html_of(self) + f"<pre>{summary}</pre>"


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


def _check_arm(arm: Any) -> None:
    as_arm(arm)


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
    return list(settings), single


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


def _guess_registration(problem: FitProblem) -> None:
    """A first registration from the data at the start's parameters: the chordal mean of
    ``q_meas q_model^*`` where orientations are measured, else the best rotation of the
    model's points onto the measured ones; the translation from the means. The samples are
    taken a piece at a time: the turns' ``sum q q^T``, the points' means and their centred
    cross-covariance (pieces combined by the parallel-axis rule) are what the guess needs."""
    values = problem.unpack(problem.theta())
    values["registration"][:] = 0.0
    saved = problem.registration0
    problem.registration0 = np.array([1.0, 0.0, 0.0, 0.0])
    moment, turned = np.zeros((4, 4)), False
    count, point_mean, measured_mean, cross = 0, np.zeros(3), np.zeros(3), np.zeros((3, 3))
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
                p, y = seen["position"], data.position
                n, p_mean, y_mean = len(p), p.mean(axis=0), y.mean(axis=0)
                piece_cross = (p - p_mean).T @ (y - y_mean)
                total = count + n
                dp, dy = p_mean - point_mean, y_mean - measured_mean
                cross = cross + piece_cross + (count * n / total) * np.outer(dp, dy)
                point_mean = point_mean + dp * (n / total)
                measured_mean = measured_mean + dy * (n / total)
                count = total
    except StiffarmError:
        problem.registration0 = saved
        return
    if turned:
        top = np.linalg.eigh(moment)[1][:, -1]
        q = top if top[0] >= 0 else -top
    elif count >= 3:
        # Kabsch: the rotation that best maps the centred model points onto the measured.
        u, _, vt = np.linalg.svd(cross)
        flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
        q = rot.from_matrix(vt.T @ flip @ u.T)
    else:
        q = saved
    problem.registration0 = q
    if count:
        problem.blocks["registration"].value[3:] = measured_mean - rot.to_matrix(q) @ point_mean


def _random_rings(
    rng: np.random.Generator, arm: Arm, first: np.ndarray, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """A random start: each ring ``k_v = c (1 + u . e_v)`` with its bending vector ``u``
    (Eq. 14: ``A^-1 b = u`` for a ring of 4+ equally spaced springs) uniform in the disc
    ``|u| < 0.9`` and ``c`` the first start's mean (the scale the data may not fix)."""
    out = first.copy()
    angles = arm.spring_angles
    e = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (segments, springs, 2)
    shape = (arm.n_segments, arm.n_springs)
    for s in range(first.shape[0]):
        radius = 0.9 * np.sqrt(rng.uniform(size=arm.n_segments))
        turn = rng.uniform(0, 2 * np.pi, arm.n_segments)
        u = np.stack([radius * np.cos(turn), radius * np.sin(turn)], axis=-1)
        level = first[s].mean(axis=1, keepdims=True)
        ring = level * (1 + np.einsum("svi,si->sv", e, u))
        out[s] = np.clip(ring, low.reshape(shape), high.reshape(shape))
    return out


def _one_blas_thread() -> Any:
    """Dense linear algebra of a calibration's size (QR folds of a piece's rows, SVDs of
    tens of columns) gains nothing from BLAS threads, and they contend with the core's
    workers: on two busy cores SVDs ran 10-100x slower, the folded factor of 50,000 samples
    3-4x. Limited through threadpoolctl when it is installed (the ``fit`` extra brings
    it)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


# -- evaluation --------------------------------------------------------------------------
#: Samples per setting evaluated at a time where a Jacobian is assembled or factored: the
#: model's per-sample derivatives (several times the Jacobian's size) exist for one piece
#: at a time, never for all samples.
_PIECE = 2048


def _no_pose(problem: FitProblem) -> np.ndarray:
    """The whitened residuals of trial parameters without a pose at some sample: ``PENALTY``
    in each kind's own unit (1e6 mm, rad or N, beyond any real residual) over its sigma.
    It exceeds every real whitened residual whatever the sigmas; a penalty of 1e6 after
    whitening fell below real residuals for sigmas under 1e-4 (the trust region then took
    a step without a pose for an improvement)."""
    return np.concatenate(
        [
            np.full(rows.stop - rows.start, PENALTY / problem.sigma[kind])
            for _, kind, rows in problem.rows()
        ]
    )


def _evaluate(problem: FitProblem, theta: np.ndarray) -> Tuple[np.ndarray, Optional[StiffarmError]]:
    """The whitened residuals at ``theta`` and ``None``; where the model has no pose at some
    sample, :func:`_no_pose`'s and the error that says why (the test is whether the model
    raised, not how large the residuals are: a small sigma makes real residuals large)."""
    before, problem.last_error = problem.last_error, None
    residual = problem.residuals(theta)
    failure = problem.last_error
    if failure is None:
        problem.last_error = before
        return residual, None
    return _no_pose(problem), failure


def _pieces(
    problem: FitProblem, size: Optional[int] = None
) -> List[Tuple[List[Measurements], Optional[np.ndarray]]]:
    """The model's samples in pieces of at most ``size`` (``_PIECE``) per setting: each piece's
    settings (views) and the rows of the whole residual vector its rows go to (-1: a setting
    with no samples left stands in with its first one, whose rows are dropped). One piece,
    with ``None`` for its rows (all of them, in order), where every setting fits in one."""
    return list(_each_cut(problem, size))


def _each_cut(
    problem: FitProblem, size: Optional[int] = None
) -> Iterator[Tuple[List[Measurements], Optional[np.ndarray]]]:
    """:func:`_pieces` one at a time (their row indices, one int per residual, exist for one
    piece at a time). The model's settings are read once, at the start: :func:`_each_piece`
    swaps in each piece's."""
    size = _PIECE if size is None else size
    whole = list(problem.settings)
    longest = max(len(data) for data in whole)
    if longest <= size:
        yield whole, None
        return
    starts = {(s, kind): rows.start for s, kind, rows in problem.rows()}
    for begin in range(0, longest, size):
        settings, where = [], []
        for s, data in enumerate(whole):
            end = min(begin + size, len(data))
            present = end > begin
            first, last = (begin, end) if present else (0, 1)
            settings.append(data._take(first, last))
            for kind in problem.kinds[s]:
                width = 1 if kind == "force" else 3
                rows = starts[s, kind] + np.arange(first * width, last * width)
                where.append(rows if present else np.full(rows.size, -1))
        yield settings, np.concatenate(where)


def _each_piece(
    problem: FitProblem,
    theta: np.ndarray,
    take: Callable[[Optional[np.ndarray], np.ndarray, Optional[np.ndarray]], None],
    prepare: Optional[Callable[[List[Measurements]], List[Measurements]]] = None,
    jacobian: bool = True,
    size: Optional[int] = None,
) -> Optional[StiffarmError]:
    """``take(rows, residual, jacobian)`` for each of :func:`_pieces` (of ``size``) linearised
    at ``theta`` (its settings first passed through ``prepare``; without ``jacobian`` the
    residuals alone, and None for the Jacobian); the error where the model has no pose at a
    sample of a piece (the pieces after it are not evaluated), else None."""
    saved = problem.settings
    try:
        for settings, where in _each_cut(problem, size):
            problem.settings = settings if prepare is None else prepare(settings)
            before, problem.last_error = problem.last_error, None
            if jacobian:
                residual, derivatives = problem.linearise(theta)
            else:
                residual, derivatives = problem.residuals(theta), None
            if problem.last_error is not None:
                return problem.last_error
            problem.last_error = before
            take(where, residual, derivatives)
    finally:
        problem.settings = saved
    return None


def _factor(
    problem: FitProblem,
    theta: np.ndarray,
    prepare: Optional[Callable[[List[Measurements]], List[Measurements]]] = None,
    residuals: bool = True,
) -> Tuple[Optional[np.ndarray], np.ndarray, Optional[StiffarmError]]:
    """The whitened residuals at ``theta`` (None without ``residuals``) and the triangular
    factor of the whitened Jacobian (``m x m``: what :func:`analyse` needs), folded piece by
    piece, so that neither the model's derivatives nor the Jacobian exist for all samples at
    once; the error where the model has no pose at a sample, else None."""
    residual = np.empty(problem.size()) if residuals else None
    factor = np.zeros((0, theta.size))

    def take(where: Optional[np.ndarray], r: np.ndarray, j: Optional[np.ndarray]) -> None:
        nonlocal factor
        assert j is not None
        keep = slice(None) if where is None else where >= 0
        if residual is not None:
            residual[slice(None) if where is None else where[keep]] = r[keep]
        factor = fold(factor, j[keep])

    failure = _each_piece(problem, theta, take, prepare)
    return residual, factor, failure


# -- the solver --------------------------------------------------------------------------
#: Samples per setting the solver evaluates at a time: its own cut, not ``_PIECE``'s, so that
#: a fit's steps do not depend on how the final factor is assembled (the model's round-off
#: differs by an ulp between batches of different sizes). Half a piece: the solver's
#: workspace stays within the final factor's, and larger batches gained under 10%.
_BLOCK = 1024


class _Fold:
    """One evaluation of the whitened residuals at a point, piece by piece (take it as
    :func:`_each_piece`'s ``take``): twice their cost and, with ``jacobian``, the
    triangular factor of ``[J | r]`` (loss-scaled), ``(m + 1) x (m + 1)`` for ``m``
    parameters whatever the samples; ``finite`` False where a residual is not."""

    def __init__(self, columns: int, loss: str, f_scale: float, jacobian: bool) -> None:
        self.loss, self.f_scale, self.jacobian = loss, f_scale, jacobian
        self.sum = 0.0
        self.factor = np.zeros((0, columns + 1))
        self.finite = True

    def take(self, where: Optional[np.ndarray], r: np.ndarray, j: Optional[np.ndarray]) -> None:
        if where is not None:
            keep = where >= 0
            r, j = r[keep], None if j is None else j[keep]
        if not (self.finite and np.all(np.isfinite(r))):
            self.finite = False
            return
        total, f, rows = robust(self.loss, r, j, self.f_scale)
        self.sum += total
        if self.jacobian:
            assert rows is not None
            if not np.all(np.isfinite(rows)):
                raise SolverError(
                    "the whitened Jacobian is not finite: no step can be computed from it"
                )
            self.factor = fold(self.factor, np.column_stack([rows, f]))


def _no_pose_sum(problem: FitProblem, loss: str, f_scale: float) -> float:
    """Twice the cost of :func:`_no_pose`'s residuals."""
    total = 0.0
    for _, kind, rows in problem.rows():
        value = np.array([PENALTY / problem.sigma[kind]])
        total += (rows.stop - rows.start) * robust(loss, value, None, f_scale)[0]
    return total


def _solve(problem: FitProblem, start: np.ndarray, reference: np.ndarray, options: dict) -> Any:
    """The weighted least-squares fit from ``start``, with the pull towards ``reference``:
    ``least_squares``' trust-region reflective method (``trf``, the exact trust-region
    solver) with the same options, bounds, ``x_scale``, losses, tolerances and result, but
    on the folded normal equations: each point's residuals and Jacobian are evaluated piece
    by piece and kept only as the triangular factor ``R`` of ``[J | r]`` (``m + 1`` square:
    ``J^T J = R^T R``, ``J^T r = R^T z``) and the cost, so that no matrix of rows x
    parameters exists (SciPy kept four, 127 MiB at 50,000 samples)."""
    optimize: Any = require("scipy.optimize", "fit", "calibrate")
    scale = problem.vector("scale")
    pull = PULL / scale
    lower, upper = problem.vector("lower"), problem.vector("upper")
    loss = options.get("loss", "linear")
    f_scale = float(options.get("f_scale", 1.0))
    n = start.size

    def pulled(x: np.ndarray, jacobian: bool) -> Tuple[float, np.ndarray, Optional[np.ndarray]]:
        return robust(loss, pull * (x - reference), np.diag(pull) if jacobian else None, f_scale)

    def evaluate(x: np.ndarray) -> Optional[float]:
        """The cost at a trial point (None where a residual is not finite)."""
        folded = _Fold(n, loss, f_scale, False)
        failure = _each_piece(problem, x, folded.take, jacobian=False, size=_BLOCK)
        if failure is None and not folded.finite:
            return None
        data = _no_pose_sum(problem, loss, f_scale) if failure is not None else folded.sum
        return 0.5 * (data + pulled(x, False)[0])

    def linearise(x: np.ndarray) -> Tuple[float, np.ndarray, np.ndarray]:
        """The cost, ``R`` and ``z`` at a point; where the model has no pose at a sample,
        the no-pose cost and a zero Jacobian (the pull's rows alone), as the fit saw it."""
        folded = _Fold(n, loss, f_scale, True)
        failure = _each_piece(problem, x, folded.take, size=_BLOCK)
        if failure is None and not folded.finite:
            raise SolverError(
                "the whitened residuals are not finite at the fit's start: no fit can begin"
            )
        data = _no_pose_sum(problem, loss, f_scale) if failure is not None else folded.sum
        factor = folded.factor[:0] if failure is not None else folded.factor
        total, f, rows = pulled(x, True)
        assert rows is not None
        factor = fold(factor, np.column_stack([rows, f]))
        return 0.5 * (data + total), factor[:n, :n], factor[:n, n]

    with _one_blas_thread():
        result = trf(
            linearise,
            evaluate,
            np.clip(start, lower, upper),
            lower,
            upper,
            scale,
            problem.size() + n,
            float(options.get("ftol", TOLERANCE)),
            float(options.get("xtol", TOLERANCE)),
            float(options.get("gtol", TOLERANCE)),
            options.get("max_nfev") or 100 * n,
        )
    return optimize.OptimizeResult(**result)


def _search(
    problem: FitProblem,
    n_starts: int,
    rng: np.random.Generator,
    guess: bool,
    options: dict,
    low: np.ndarray,
    high: np.ndarray,
    bar: _progress.Bar,
) -> Tuple[Any, Tuple[np.ndarray, np.ndarray]]:
    """The best of several local fits. A several-segment sweep has local minima (a ring
    bent the wrong way, found from about a third of random starts on a three-segment arm),
    so every start is first fitted loosely, in the paper's closed form where the model has
    no loads and linear springs (about 30x cheaper than the exact modes at the plate
    limit, and about as close to the data), the best ``_FINISHED`` converge there and the
    best of those is finished in the model asked for."""
    first = {name: block.value.copy() for name, block in problem.blocks.items()}
    final = problem.model
    screen = _screening(problem)
    candidates = []
    for attempt in range(n_starts):
        for name, value in first.items():
            problem.blocks[name].value = value.copy()
        if attempt:
            problem.blocks["stiffness"].value = _random_rings(
                rng, problem.arm, first["stiffness"], low, high
            )
        problem.model = screen
        if guess:
            _guess_registration(problem)
        start = problem.theta()
        x, cost = start, 0.0
        if n_starts > 1:
            loose = dict(options, ftol=_SCREEN, max_nfev=_SCREEN_EVALUATIONS)
            trial = _solve(problem, start, start, loose)
            x, cost = trial.x, float(trial.cost)
        candidates.append(
            (cost, attempt, x, start, problem.registration0.copy(), problem.marker0.copy())
        )
        bar.update()
    candidates.sort(key=lambda item: (item[0], item[1]))
    finished = []
    for _, attempt, x, start, registration0, marker0 in candidates[:_FINISHED]:
        problem.registration0, problem.marker0 = registration0, marker0
        trial = _solve(problem, x, start, options)
        finished.append((float(trial.cost), attempt, trial, start, (registration0, marker0)))
        bar.update()
    _, _, best, best_start, best_state = min(finished, key=lambda item: (item[0], item[1]))
    problem.model = final
    if screen != final:
        # From the closed form's optimum the exact model is a few steps away (crawling
        # along a sloppy valley there would cost 30x as much per step).
        problem.registration0, problem.marker0 = best_state
        best = _solve(problem, best.x, best_start, options)
        bar.update()
    return best, best_state


def _screening(problem: FitProblem) -> Model:
    """The model the starts are screened in: the paper's closed form where the model has no
    loads and linear springs (about 30x cheaper than the exact modes at the plate limit, and
    about as close to the data), the model itself otherwise."""
    loaded = problem.gravity is not None or any(d.tip_force is not None for d in problem.settings)
    if loaded or problem.arm.spring_law is not None:
        return problem.model
    return Model.paper()


def calibrate(
    arm: Arm,
    data: Union[Measurements, Sequence[Measurements]],
    k_min: ArrayLike,
    k_max: ArrayLike,
    *,
    free: Union[str, Sequence[str]] = ("stiffness",),
    sigma: Optional[Mapping[str, float]] = None,
    model: Model = DEFAULT_MODEL,
    initial: Any = None,
    loss: str = "linear",
    seed: Seed = None,
    n_starts: int = 16,
    gravity: Optional[ArrayLike] = None,
    max_nfev: Optional[int] = None,
    progress: Optional[bool] = None,
) -> Calibration:
    """Calibrate an arm from measurements: weighted nonlinear least squares over positions,
    orientations and tendon forces (each over its ``sigma``), under known tip loads where
    they were applied, with the analytical Jacobian (SciPy's ``least_squares`` ``trf``
    method, run on the folded normal equations).

    Args:
        arm: the nominal arm (its geometry is the start and, for what is not free, the truth).
        data: a :class:`Measurements` in the tracker's frame, or a list of them taken at
            different stiffness settings: one stiffness per setting, everything else shared.
        k_min: the lower stiffness bound, N/mm (a scalar or per spring).
        k_max: the upper stiffness bound, N/mm (a scalar or per spring).
        free: what to fit, any of ``"stiffness"``, ``"registration"`` (the rigid transform
            from the base frame to the tracker's; without it the tracker's frame is the
            base frame), ``"marker_offset"`` (the tracked point in the top plate's frame, mm;
            without it the plate's centre), ``"marker_rotation"`` (the tracked body's axes in
            the top plate's frame; without it the plate's own), ``"tendon_offset"`` (mm added
            to every encoder reading), ``"rest_length"``, ``"spring_radius"``,
            ``"plate_thickness"``, ``"ring_offset"`` (per segment) and ``"spring_law"`` (the
            coefficients of a polynomial :class:`SpringLaw`, one law for every segment).
        sigma: the measurement noise of each kind: ``{"position": mm, "orientation": rad,
            "force": N}``, one for every measured kind, per coordinate (an orientation's per
            axis), each within :data:`SIGMA_RANGE` ``[1e-9, 1e9]`` of its unit: below a
            picometre, nanoradian or nanonewton no instrument measures, beyond 1e9 is no
            measurement, and within it the whitened residuals, their squares and the
            covariance stay inside float64 (outside they overflow or underflow to NaN
            standard errors). ``None`` estimates them from the residuals (a first fit at
            1 mm, 1 deg, 0.1 N, then refits) and warns where they come out beyond a
            tracker's (5 mm, 5 deg): a sign of a wrong model, frame or quaternion order.
            An estimate below ``1e-9`` (noise-free data, synthetic ones: round-off or
            exactly 0) is held at ``1e-9``, with a warning and a note in ``message``.
        model: the physical :class:`Model` fitted (default ``Model.exact()``), as in
            :meth:`Arm.forward`; loads and spring laws need exact lengths.
        initial: start values by parameter name (``"stiffness"`` ``(n_segments, n_springs)``
            or per setting; ``"registration"`` a 4x4 transform; ``"marker_offset"``;
            ``"marker_rotation"`` a quaternion; ``"tendon_offset"``; geometry per segment;
            ``"spring_law"`` coefficients), or an array for the stiffness alone. Defaults:
            mid-bound uniform rings, the arm's geometry, and a registration guessed from the
            data. What the data cannot fix starts here and may drift along the directions
            the data do not see (a pull of ``1e-6`` sigma per typical size only keeps it
            bounded): read those from ``unidentifiable``, not from the values. A value given
            for a parameter that is not free is held there (a registration, a law).
        loss: a robust loss of ``least_squares`` for outliers (``"soft_l1"``, ...), on the
            whitened residuals (scale 3 sigma); the covariance assumes Gaussian noise.
        seed: of the random starts: ``None`` (default) draws fresh ones, an integer >= 0 or a
            ``numpy.random.Generator`` makes them reproducible.
        n_starts: how many starts: the fit is local (a several-segment sweep has local
            minima, a ring bent the wrong way among them); it starts from ``initial`` and from
            ``n_starts - 1`` random rings (bending vectors uniform in ``|A^-1 b| < 0.9``,
            seeded), fits each loosely (in the paper's closed form where there are no loads
            and the springs are linear) and finishes the two best in the model asked for.
            On a three-segment sweep about a third of random starts reach the best fit.
        gravity: ``(3,)`` m/s^2 in the base frame (not the tracker's: how the arm is mounted
            is known), acting on the arm's ``plate_mass``; with known masses it fixes the
            stiffness scale too.
        progress: a progress bar over the starts (tqdm): ``None`` shows one in Jupyter or a
            terminal when tqdm is installed and the fit runs over half a second, ``False``
            never, ``True`` always.

    Returns:
        a :class:`Calibration`: the fitted values, their covariance on the identifiable
        subspace, what the data fix and what they cannot, residuals by kind.

    Warns:
        UserWarning: residuals of a kind far above its ``sigma`` (over 2x RMS), stiffnesses
            that end on a bound; with ``sigma=None``, estimates beyond a tracker's noise or
            below ``1e-9`` (noise-free data).

    Memory is the data's and a constant: no matrix of rows x free parameters exists. Each
    point of the fit is evaluated 1,024 samples at a time and kept as the triangular factor
    of ``[J | r]`` (``m + 1`` square) and its cost; the final factor is folded 2,048 samples
    at a time. What grows with the samples is one whitened residual vector and the residuals
    the result keeps, 80 bytes a sample of positions and orientations (the data are 64): 9
    MiB above the data at the peak for 50,000 samples of a one-segment arm (124 MiB when
    SciPy's ``least_squares`` ran the fit on four copies of the whitened Jacobian).
    """
    show = _progress.check(progress)
    settings, single = _settings(data)
    _check_samples(settings)
    free_names = _free(free)
    sigma_values, estimate = _sigma(sigma, _measured_kinds(settings))
    start_values = _initial(initial)
    if loss not in _LOSSES:
        raise invalid("loss", f"got {loss!r}, allowed: {', '.join(map(repr, _LOSSES))}")
    if (
        isinstance(n_starts, (bool, np.bool_))
        or not isinstance(n_starts, (int, np.integer))
        or not 1 <= n_starts <= 10_000
    ):
        raise invalid("n_starts", f"expected an integer from 1 to 10000, got {n_starts!r}")
    seed = as_seed("seed", seed)
    max_nfev = None if max_nfev is None else as_count("max_nfev", max_nfev, 1)
    _check_arm(arm)
    low, high = spring_bounds(arm, k_min, k_max)
    stiffness = _stiffness_start(arm, start_values.get("stiffness"), len(settings), low, high)
    problem = _fit_problem(
        arm,
        settings,
        free_names,
        sigma_values,
        model,
        gravity,
        start_values,
        low,
        high,
        stiffness,
    )
    if problem.theta().size == 0:
        raise invalid(
            "k_max",
            "equals k_min for every spring and nothing else is free: there is nothing to fit",
        )
    options = dict(loss=loss, f_scale=3.0, max_nfev=max_nfev)
    rng = np.random.default_rng(seed)
    guess = "registration" in free_names and "registration" not in start_values
    if guess:
        _check_orientation_order(problem)
    # The starts screened, the best finished (and once more in the model asked for where the
    # screening model is another), and with estimated sigmas the refits.
    steps = int(n_starts) + min(_FINISHED, int(n_starts)) + (_REFITS if estimate else 0)
    steps += int(_screening(problem) != problem.model)
    bar = _progress.Bar(show, steps, "calibrate", "fit")
    noise_free: Dict[str, float] = {}
    with bar, _one_blas_thread():
        best, best_state = _search(problem, int(n_starts), rng, guess, options, low, high, bar)
        problem.registration0, problem.marker0 = best_state
        problem.set(best.x)
        for _ in range(_REFITS if estimate else 0):
            theta = problem.theta()
            residual, factor, failure = _factor(problem, theta)
            if failure is not None or residual is None:
                raise _no_pose_found(problem, theta)
            noise_free = _estimate_sigma(problem, residual, analyse(problem, theta, factor).rank)
            residual = None  # (not held beside the next one)
            best = _solve(problem, theta, theta, options)
            problem.set(best.x)
            bar.update()
    theta = problem.theta()
    with _one_blas_thread():
        residual, factor, failure = _factor(problem, theta)
        if failure is not None or residual is None:
            raise _no_pose_found(problem, theta)
        uncertainty = analyse(problem, theta, factor)
    if estimate:
        _warn_implausible_sigma(problem)
        _warn_noise_free(noise_free)
    result = _result(
        problem, theta, residual, uncertainty, best, estimate, single, free_names, loss != "linear"
    )
    if noise_free:
        held = ", ".join(f"{kind} {SIGMA_RANGE[0]:g} {_SIGMA_UNITS[kind]}" for kind in noise_free)
        note = f"; the data look noise-free: sigma held at its floor ({held})"
        result = replace(result, message=result.message.rstrip(".") + note)
    return result


def _no_pose_found(problem: FitProblem, theta: np.ndarray) -> StiffarmError:
    """The error for a fit that ended where the model has no pose at some sample (the
    model's own error says which, from the whole data)."""
    failure = _evaluate(problem, theta)[1] or problem.last_error
    return invalid(
        "data",
        "no start found parameters with a pose at every sample (the model needs a longer "
        "tendon for them): narrow the bounds or pass an `initial` with a pose; at the fit's "
        f"end: {failure}",
    )


def _estimate_sigma(problem: FitProblem, residual: np.ndarray, rank: int) -> Dict[str, float]:
    """Rescale each kind's sigma to its residuals' RMS (per coordinate, for the degrees of
    freedom the fit used), within :data:`SIGMA_RANGE`. Returns the kinds whose estimate fell
    below the range's floor (noise-free data: round-off of 1e-16 mm, or exactly 0, which
    made every whitened residual a division by zero), with the estimate."""
    low, high = SIGMA_RANGE
    dof = max(residual.size - rank, 1) / residual.size
    below: Dict[str, float] = {}
    for kind in [kind for kind in KINDS if kind in {k for _, k, _ in problem.rows()}]:
        rows = [r for _, k, r in problem.rows() if k == kind]
        squares = sum(float(residual[r] @ residual[r]) for r in rows)
        count = sum(r.stop - r.start for r in rows)
        estimate = problem.sigma[kind] * float(np.sqrt(squares / count / dof))
        if estimate < low:
            below[kind] = estimate
        problem.sigma[kind] = float(np.clip(estimate, low, high))
    return below


def _warn_noise_free(noise_free: Dict[str, float]) -> None:
    for kind, estimate in noise_free.items():
        unit = _SIGMA_UNITS[kind]
        warnings.warn(
            f"{kind}: the residuals are {estimate:.2g} {unit} RMS, below any instrument's "
            f"noise: the data look noise-free (synthetic?); sigma is held at "
            f"{SIGMA_RANGE[0]:g} {unit}, the floor of the range a fit takes, and the standard "
            "errors are those of that noise",
            UserWarning,
            stacklevel=3,
        )


#: Estimated noise beyond which a motion-capture fit has gone wrong (mm, rad).
_IMPLAUSIBLE = {"position": 5.0, "orientation": float(np.deg2rad(5.0))}


def _warn_implausible_sigma(problem: FitProblem) -> None:
    """``sigma=None`` cannot compare residuals with a given noise; it can say when the noise
    it estimated is far beyond any tracker's, a sign of a wrong model, frame or order."""
    for kind, limit in _IMPLAUSIBLE.items():
        if kind in {k for _, k, _ in problem.rows()} and problem.sigma[kind] > limit:
            shown = (
                f"{np.rad2deg(problem.sigma[kind]):.3g} deg"
                if kind == "orientation"
                else f"{problem.sigma[kind]:.3g} mm"
            )
            warnings.warn(
                f"{kind}: the estimated noise is {shown}, more than a motion-capture system's; "
                "the model misses something (free more parameters, check units, frames and "
                "the quaternion order)",
                UserWarning,
                stacklevel=3,
            )


def _result(
    problem: FitProblem,
    theta: np.ndarray,
    residual: np.ndarray,
    uncertainty: Uncertainty,
    fit: Any,
    estimated: bool,
    single: bool,
    free: Tuple[str, ...],
    robust: bool,
) -> Calibration:
    values = problem.unpack(theta)
    q_reg, t = problem.registration(values)
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rot.to_matrix(q_reg), t
    parameters: Dict[str, Any] = {
        "registration": transform,
        "marker_offset": values["marker_offset"],
        "marker_rotation": problem.marker_axes(values),
        "tendon_offset": float(values["tendon_offset"]),
        "rest_length": values["rest_length"],
        "spring_radius": values["spring_radius"],
        "plate_thickness": values["plate_thickness"],
        "ring_offset": values["ring_offset"],
        "spring_law": values["spring_law"],
    }
    # Each kind's residuals by sample, in its unit, written straight into the arrays the
    # result keeps (no copies of the whitened residual vector, whose memory is the samples').
    by_kind: Dict[str, List[slice]] = {}
    for _, kind, rows in problem.rows():
        by_kind.setdefault(kind, []).append(rows)
    residuals: Dict[str, np.ndarray] = {}
    rms: Dict[str, float] = {}
    for kind, parts in by_kind.items():
        sigma = problem.sigma[kind]
        width = 1 if kind == "force" else 3
        samples = sum(rows.stop - rows.start for rows in parts) // width
        out = np.empty(samples * (3 if kind == "position" else 1))
        at = 0
        for rows in parts:
            part = residual[rows]
            if kind == "orientation":
                chord = part.reshape(-1, 3)  # 2 sin(angle / 2) in its norm
                norms = np.sqrt(np.einsum("ij,ij->i", chord, chord)) * sigma
                angle = np.arcsin(np.clip(norms / 2, 0, 1), out=norms)
                np.rad2deg(2 * angle, out=out[at : at + angle.size])
                at += angle.size
            else:
                np.multiply(part, sigma, out=out[at : at + part.size])
                at += part.size
        name = {"position": "position_mm", "orientation": "orientation_deg"}.get(kind, "force_N")
        residuals[name] = out.reshape(-1, 3) if kind == "position" else out
        rms[name] = float(np.sqrt(float(out @ out) / samples))  # of |residual| per sample
        squares = sum(float(residual[rows] @ residual[rows]) for rows in parts)
        if not estimated:
            # A robust loss expects outliers: judge its residuals by their median spread.
            if robust is False:
                size = float(np.sqrt(squares / (samples * width)))
                measure = "RMS per component"
            else:
                spread = np.concatenate([np.abs(residual[rows]) for rows in parts])
                size = 1.4826 * float(np.median(spread, overwrite_input=True))
                measure = "median absolute, scaled"
            if size > _TOO_LARGE:
                warnings.warn(
                    f"{kind} residuals are {size:.1f} sigma ({measure}): sigma "
                    "is too small or the model misses something (free more parameters, "
                    "check units and frames)",
                    UserWarning,
                    stacklevel=3,
                )
    block = problem.blocks["stiffness"]
    at_bound = [
        label
        for label, value, lower, upper, keep in zip(
            block.labels,
            values["stiffness"].reshape(-1),
            block.lower.reshape(-1),
            block.upper.reshape(-1),
            block.free.reshape(-1),
        )
        if keep and (value <= lower * (1 + 1e-9) or value >= upper * (1 - 1e-9))
    ]
    if at_bound:
        warnings.warn(
            f"{len(at_bound)} stiffnesses ended on a bound ({', '.join(at_bound[:4])}"
            f"{', ...' if len(at_bound) > 4 else ''}): their standard errors assume an "
            "interior optimum; widen k_min/k_max if the bound is not physical",
            UserWarning,
            stacklevel=3,
        )
    return Calibration(
        arm=problem.arm_for(values),
        stiffness=values["stiffness"][0] if single else values["stiffness"],
        parameters=parameters,
        uncertainty=uncertainty,
        sigma={kind: problem.sigma[kind] for kind in by_kind},
        sigma_estimated=estimated,
        residuals=residuals,
        rms=rms,
        success=bool(fit.success),
        status="converged" if fit.success else "max_evaluations",
        message=str(fit.message),
        nfev=int(fit.nfev),
        cost=float(fit.cost),
        at_bound=at_bound,
        free=free,
        _problem=problem,
        _theta=theta,
    )


# -- planning ----------------------------------------------------------------------------
def _planned(plan: Any, where: str) -> Tuple[np.ndarray, Optional[np.ndarray], Tuple[str, ...]]:
    """One planned setting's tendon lengths (mm, finite and > 0: the plan has no encoder
    offset), tip forces (N) and measured kinds; errors blame ``plan`` (``where`` says which
    setting of a list)."""
    if isinstance(plan, Measurements):
        tendon, tip_force, measure = plan.tendon_length, plan.tip_force, tuple(measured_kinds(plan))
        if not measure:
            raise invalid(
                "plan", f"{where}measures nothing but the tendon (no position, quaternion or force)"
            )
    elif isinstance(plan, Mapping):
        unknown = set(plan) - {"tendon_length", "tip_force", "measure"}
        if unknown:
            raise invalid(
                "plan",
                f"{where}unknown keys {sorted(unknown, key=str)}; allowed tendon_length, "
                "tip_force, measure",
            )
        if "tendon_length" not in plan:
            raise invalid("plan", f"{where}needs 'tendon_length' (mm, one per planned sample)")
        try:
            tendon = as_float_array("plan", plan["tendon_length"]).reshape(-1)
        except StiffarmError as error:
            reason = str(error).split(": ", 1)[-1]
            raise invalid("plan", f"{where}tendon_length: {reason}") from None
        if tendon.size == 0:
            raise invalid("plan", f"{where}tendon_length: expected at least one sample (mm)")
        tip_force = _tip_forces("plan", f"{where}tip_force: ", plan.get("tip_force"), tendon.size)
        if tip_force is not None and not np.all(np.isfinite(tip_force)):
            raise invalid("plan", f"{where}tip_force: expected finite values (N)")
        measure = plan.get("measure", ("position", "orientation"))
        measure = (measure,) if isinstance(measure, str) else measure
        if (
            not isinstance(measure, (list, tuple))
            or not measure
            or any(kind not in KINDS for kind in measure)
        ):
            raise invalid("plan", f"{where}measure: got {measure!r}, allowed some of {list(KINDS)}")
        measure = tuple(measure)
    else:
        raise invalid(
            "plan", f"{where}expected a Measurements or a dict, got {type(plan).__name__}"
        )
    bad = np.flatnonzero(~(np.isfinite(tendon) & (tendon > 0)))
    if bad.size:
        raise invalid(
            "plan",
            f"{where}tendon_length: sample {bad[0]} is {tendon[bad[0]]:g} mm, allowed finite "
            "and > 0 mm",
        )
    return tendon, tip_force, measure


def expected_uncertainty(
    arm: Arm,
    stiffness: ArrayLike,
    plan: Any,
    sigma: Mapping[str, float],
    *,
    free: Union[str, Sequence[str]] = ("stiffness",),
    model: Model = DEFAULT_MODEL,
    registration: Optional[ArrayLike] = None,
    marker_offset: Optional[ArrayLike] = None,
    gravity: Optional[ArrayLike] = None,
) -> Uncertainty:
    """Before an experiment: the standard errors, rank and identifiable combinations that a
    planned experiment would give, from the Fisher information at a guess of the arm
    (``stiffness``, ``registration``, ``marker_offset``) with noise ``sigma``.

    Args:
        arm: the arm as guessed.
        stiffness: the guess, N/mm: ``(n_segments, n_springs)``, or per setting
            ``(n_settings, n_segments, n_springs)``; finite and > 0.
        plan: a :class:`Measurements` (its tendon lengths, tip forces and which kinds it
            measures; the measured values are not used) or a dict ``{"tendon_length": (n,),
            "tip_force": (n, 3) or None, "measure": ("position", "orientation", "force")}``;
            or a list of them, one per stiffness setting (``stiffness`` then per setting).
            Tendon lengths are mm, finite and > 0 (the plan has no encoder offset).
        sigma: as in :func:`calibrate`, required (each within ``[1e-9, 1e9]`` of its unit).
        free: as in :func:`calibrate`.
        model: as in :func:`calibrate`.
        registration: the guessed 4x4 transform from the base frame to the tracker's (mm),
            or None (the identity).
        marker_offset: the guessed tracked point in the top plate's frame, ``(3,)`` mm, or
            None (the plate's centre).
        gravity: as in :func:`calibrate`.

    Returns:
        the :class:`Uncertainty` :func:`calibrate` would report on such data (to first order:
        the data's noise, not a fit's local minima, limits what it says). Its memory is that
        of the plan and a constant: the Jacobian is folded into its triangular factor a few
        thousand samples at a time.
    """
    plans = list(plan) if isinstance(plan, (list, tuple)) else [plan]
    if not plans:
        raise invalid("plan", "expected at least one planned setting")
    if sigma is None:
        raise invalid("sigma", "expected the planned noise, e.g. {'position': 0.5}")
    planned = [
        _planned(item, f"setting {s}: " if len(plans) > 1 else "") for s, item in enumerate(plans)
    ]
    measured = [k for k in KINDS if any(k in kinds for _, _, kinds in planned)]
    sigma_values, _ = _sigma(sigma, measured)
    free_names = _free(free)
    _check_arm(arm)
    k = as_float_array("stiffness", stiffness)
    shape = (len(plans), arm.n_segments, arm.n_springs)
    try:
        k = np.broadcast_to(k, shape).copy()
    except ValueError:
        raise invalid(
            "stiffness", f"expected shape {shape[1:]} or {shape}, got {k.shape}"
        ) from None
    if not np.all(np.isfinite(k) & (k > 0)):
        raise invalid("stiffness", "expected finite values > 0 N/mm")
    initial: Dict[str, Any] = {"stiffness": k}
    if registration is not None:
        _registration(registration, "registration")
        initial["registration"] = registration
    if marker_offset is not None:
        initial["marker_offset"] = _start("marker_offset", marker_offset, (3,), "marker_offset")
    # Placeholders (views, no memory per sample), replaced piece by piece by the model's own
    # values at the guess.
    settings = [
        _unchecked(
            tendon_length=tendon,
            position=np.broadcast_to(np.zeros(3), (tendon.size, 3))
            if "position" in kinds
            else None,
            quaternion=np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (tendon.size, 4))
            if "orientation" in kinds
            else None,
            tendon_force=np.broadcast_to(0.0, (tendon.size,)) if "force" in kinds else None,
            tip_force=tip_force,
        )
        for tendon, tip_force, kinds in planned
    ]
    flat = k[0].reshape(-1)
    problem = _fit_problem(
        arm,
        settings,
        free_names,
        sigma_values,
        model,
        gravity,
        initial,
        np.zeros_like(flat),
        np.full_like(flat, np.inf),
        k,
    )
    problem.blocks["stiffness"].scale = k.copy()
    theta = problem.theta()
    values = problem.unpack(theta)

    def at_the_guess(pieces: List[Measurements]) -> List[Measurements]:
        # Noise-free data at the guess: the residuals vanish and the Jacobian is the
        # Fisher information's square root (the orientation residual's chain needs the
        # measured orientation to equal the model's).
        out = []
        for s, data in enumerate(pieces):
            try:
                seen = problem.predict(values, k[s], data.tendon_length, data.tip_force, False)
            except StiffarmError as error:
                raise invalid(
                    "plan", f"the guess has no pose at a planned sample: {error}"
                ) from error
            out.append(
                _unchecked(
                    tendon_length=data.tendon_length,
                    position=None if data.position is None else seen["position"],
                    quaternion=None if data.quaternion is None else seen["quaternion"],
                    tendon_force=None if data.tendon_force is None else seen["tendon_force"],
                    tip_force=data.tip_force,
                )
            )
        return out

    _, factor, failure = _factor(problem, theta, at_the_guess, residuals=False)
    if failure is not None:
        raise invalid("plan", f"the guess has no derivatives at a planned sample: {failure}")
    return analyse(problem, theta, factor)
