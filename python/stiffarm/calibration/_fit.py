"""Calibrating an arm from lab data: :func:`calibrate`, its :class:`Calibration`
and :func:`expected_uncertainty` for planning an experiment."""

from __future__ import annotations

import html
import warnings
from dataclasses import dataclass, field, replace
from typing import (
    Any,
    Dict,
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
from .._arrays import Seed, as_count, as_float_array, as_seed
from .._bounds import spring_bounds
from .._core import Model
from .._errors import StiffarmError, invalid
from .._results import Prediction, Result
from ._basins import Basin, ambiguity_threshold, describe
from ._bootstrap import Bootstrap
from ._bootstrap import bootstrap as run_bootstrap
from ._inputs import (
    _LOSSES,
    _SIGMA_UNITS,
    SIGMA_RANGE,
    _check_orientation_order,
    _check_samples,
    _count,
    _fit_problem,
    _free,
    _initial,
    _measured_kinds,
    _priors,
    _settings,
    _sigma,
    _stiffness_start,
    _tip_forces,
)
from ._intervals import WIDER, Interval, as_level
from ._measurements import Measurements
from ._order import check_orientation_order
from ._priors import Prior
from ._problem import KINDS, FitProblem
from ._profile import profile_interval, threshold
from ._search import (
    Found,
    _evaluate,
    _factor,
    _one_blas_thread,
    _search,
    _solve,
    data_cost,
    search_steps,
)
from ._uncertainty import Combination, Uncertainty, analyse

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
        success: whether the solver reports convergence and no other basin fits as well.
        status: ``"converged"`` (a tolerance met), ``"max_evaluations"`` (``max_nfev``
            reached first) or ``"ambiguous"`` (converged, but another basin fits as well:
            see ``basins``).
        message: the solver's report, in words (and where an estimated sigma was held at its
            floor, that the data look noise-free).
        nfev: how many times the model was evaluated.
        cost: the final cost (whitened, with the pull and the priors' rows).
        at_bound: the labels of the stiffnesses that ended on a bound (their standard errors
            assume an interior optimum).
        basins: every distinct local optimum the search finished in (:class:`Basin`: its
            cost, its excess ``2 (cost - best)``, its rings and parameters, how many starts
            ended near it), the fit's own first. Where another one's excess is within
            chi-square's 95% point with one degree of freedom (3.84), the data cannot
            choose between them: ``success`` is False, ``status`` ``"ambiguous"`` and
            ``message`` says which.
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
    basins: Tuple[Basin, ...] = ()
    #: The solver's options of the fit (its loss), which the intervals' refits share.
    _options: Dict[str, Any] = field(default_factory=dict)
    #: The intervals computed so far, by quantity and method (what ``summary`` reports).
    _intervals: Dict[Tuple[str, str], Interval] = field(default_factory=dict)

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
        ``setting``: the tracked body's pose in the tracker's frame (``position`` the
        tracked point, mm, and ``quaternion`` the body's axes; ``pose`` both as 4x4
        transforms), the tendon force, and the standard errors from the calibration's
        covariance: ``position_stderr`` per coordinate (mm) and ``orientation_stderr`` per
        axis of the body's small turn in the tracker's frame (rad); ``inf`` where the value
        depends on what the data did not fix."""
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
        # The body's turn in its own axes (rad), carried into the tracker's frame.
        turn = problem.view_gradient("orientation", self._theta, setting, tendon, force)[1]
        turn = np.einsum("nij,njm->nim", rot.to_matrix(seen["quaternion"]), turn)
        return Prediction(
            seen["position"],
            seen["quaternion"],
            seen["tendon_force"],
            self._stderr(d),
            self._stderr(turn),
        )

    def _stderr(self, gradient: np.ndarray) -> np.ndarray:
        """The standard error of quantities of gradient ``(n, 3, m)``: ``inf`` where they
        move along what the data did not fix."""
        variance = np.einsum("nri,ij,nrj->nr", gradient, self.cov, gradient)
        hidden = self.uncertainty.null_share(gradient)
        return np.where(hidden > 1e-4, np.inf, np.sqrt(np.maximum(variance, 0.0)))

    def interval(self, name: str, level: float = 0.95) -> Interval:
        """The profile-likelihood confidence :class:`Interval` of a named quantity: the values
        ``c`` of ``g(theta)`` where the cost minimised with ``g(theta) = c`` held (every other
        parameter refitted, within its bounds) stays within ``2 delta cost <= chi2_1(level)``
        of the fit's (whitened residuals; with ``sigma`` estimated, ``F(1, rows - rank;
        level)``, which allows for the estimate). Unlike the linearised ``value -+ z stderr``
        it follows the cost where it is a curved valley; it carries the linearised interval
        and how much wider it is, and ``summary()`` then lists it.

        Args:
            name: an identifiable combination's name (``bending_vector[0].x``,
                ``axial_ratio[1]``, ``axial_stiffness[0]``, ``A[0].xy``, ``b[0].x``; ``[s, i]``
                with several settings) or a free parameter's label (``stiffness[0, 2]``,
                ``registration.translation_x``, ``marker_offset.x``, ``spring_law[1]``, ...):
                see ``identifiable``.
            level: the confidence level, in ``(0, 0.9999]``.

        Each profile point is the fit's own trust region with a loose penalty towards ``c``,
        read at the value it reached (there it is the constrained minimum) and refitted from
        where it stopped until its cost settles; each side steps out about a standard error
        at a time. An end that the parameter bounds stop first has ``status``
        ``"at_bound"``; one not closed within 200 standard errors ``"open"``; a point next to
        an end still falling when its refits ran out ``"unconverged"``; where a refit fell
        below the fit's cost (the fit had stopped short) the profile starts again about the
        refitted optimum, ``"recentred"`` (its value, linearised interval and threshold from
        there; refit from it)."""
        names = [item.name for item in self.identifiable]
        if not isinstance(name, str) or name not in names:
            raise invalid(
                "name",
                f"got {name!r}; allowed: a quantity the data fix ({', '.join(names[:8])}"
                f"{', ...' if len(names) > 8 else ''}; see `identifiable`)",
            )
        level = as_level(level)
        problem = self._problem
        limit = threshold(level, self.sigma_estimated, problem.size(), self.rank)
        result = profile_interval(problem, self._theta, self.cov, name, level, self._options, limit)
        self._intervals[name, "profile"] = result
        return result

    def bootstrap(
        self,
        n: int = 200,
        *,
        seed: Seed = None,
        level: float = 0.95,
        workers: Optional[int] = None,
    ) -> Bootstrap:
        """A parametric bootstrap: ``n`` data sets simulated from the fitted model (the same
        tendon readings, tip loads and measured kinds, Gaussian noise of the fitted
        ``sigma``: per coordinate, an orientation's as a rotation vector per axis), each
        refitted from the fit (the same bounds, loss and free parameters, the sigmas held),
        and the percentile intervals of every identifiable combination over the refits. A
        ``prior`` is simulated as a measurement too: each refit's prior value is drawn from
        ``N(fitted value, sd)`` (a rotation's as a turn of ``sd`` per axis), so that what the
        prior fixes spreads as its own noise does.

        Args:
            n: how many data sets, 2 to 100,000 (200 reads a 95% interval's percentiles to
                about 10%; fewer than 200 leave under five refits in a tail).
            seed: ``None`` (fresh), an integer >= 0 or a ``numpy.random.Generator``: the
                simulated noise, the same for any ``workers``.
            level: the confidence level, in ``(0, 0.9999]``.
            workers: threads the refits run in (default: the machine's cores, at most 8).

        Returns:
            a :class:`Bootstrap`; its intervals are also listed by ``summary()``."""
        import os

        n = as_count("n", n, 2, 100_000)
        level = as_level(level)
        default = min(os.cpu_count() or 1, 8)
        workers = default if workers is None else as_count("workers", workers, 1, 256)
        rng = np.random.default_rng(as_seed("seed", seed))
        reference = {item.name: (item.value, item.stderr, item.unit) for item in self.identifiable}
        result = run_bootstrap(
            self._problem, self._theta, reference, n, rng, level, workers, self._options
        )
        for name, interval in result.intervals.items():
            self._intervals[name, "bootstrap"] = interval
        return result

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
        lines += self._interval_summary()
        return "\n".join(lines)

    def _interval_summary(self) -> List[str]:
        """The intervals computed so far against the linearised ones."""
        if not self._intervals:
            return [
                "the standard errors above are linearised (Gauss-Newton); interval(name) and "
                "bootstrap(n) check them where the cost is not quadratic"
            ]
        lines = ["intervals (against the linearised value -+ z stderr):"]
        for interval in self._intervals.values():
            note = "" if interval.status == "closed" else f", {interval.status}"
            lines.append(
                f"  {interval.name}: {interval.method} {100 * interval.level:g}% "
                f"[{interval.lower:.4g}, {interval.upper:.4g}], linearised "
                f"[{interval.linearised[0]:.4g}, {interval.linearised[1]:.4g}] "
                f"({interval.widening:.2g}x{note})"
            )
        doubtful = sorted({i.name for i in self._intervals.values() if not i.trusted})
        if doubtful:
            lines.append(
                "the linearised standard errors are not to be trusted for "
                + ", ".join(doubtful)
                + f": an interval is over {WIDER:g}x as wide on a side (the cost is a curved "
                "valley there); quote the profile or bootstrap interval"
            )
        else:
            lines.append(f"the linearised standard errors hold (within {WIDER:g}x) for these")
        return lines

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
    prior: Optional[Mapping[str, Prior]] = None,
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
        prior: what is known of free parameters from outside the data, ``{name:
            stiffarm.Prior(value, sd=..., sd_deg=...)}`` for ``"registration"`` (``sd`` mm,
            ``sd_deg``), ``"marker_offset"`` (``sd`` mm), ``"marker_rotation"`` (``sd_deg``),
            ``"tendon_offset"`` (``sd`` mm) and ``"spring_law"`` (``sd`` in the coefficients'
            units); rotation sds in degrees. Each adds whitened rows ``(parameter - value) /
            sd`` (a rotation's the rotation vector of its turn from ``value``) to the fit, its
            covariance, intervals and search; the parameter starts at ``value`` unless
            ``initial`` gives one. With the marker axes free, turning the tracker frame about
            the base's z axis is a symmetry that only a registration prior
            (:func:`stiffarm.io.registration_from_body`), the marker axes' or an off-axis
            marker offset's removes. A prior on a parameter not in ``free`` is refused.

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
    as_arm(arm)
    priors, prior_starts = _priors(prior, free_names, arm, start_values)
    start_values = {**prior_starts, **start_values}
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
    problem.priors = priors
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
    steps = search_steps(problem, int(n_starts)) + (_REFITS if estimate else 0)
    bar = _progress.Bar(show, steps, "calibrate", "fit")
    noise_free: Dict[str, float] = {}
    with bar, _one_blas_thread():
        best, best_state, found = _search(
            problem, int(n_starts), rng, guess, options, low, high, bar
        )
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
        bar.settle()  # the search's count is its most (its rounds stop early)
    theta = problem.theta()
    with _one_blas_thread():
        residual, factor, failure = _factor(problem, theta)
        if failure is not None or residual is None:
            raise _no_pose_found(problem, theta)
        uncertainty = analyse(problem, theta, factor)
    if estimate:
        _warn_implausible_sigma(problem)
        _warn_noise_free(noise_free)
    with _one_blas_thread():
        basins = _basins(problem, theta, found, options, single)
    result = _result(
        problem, theta, residual, uncertainty, best, estimate, single, free_names, loss != "linear"
    )
    result = replace(result, basins=basins, _options=dict(options))
    ambiguous, words = describe(basins)
    if ambiguous:
        result = replace(result, success=False, status="ambiguous", message=words)
        warnings.warn(words, UserWarning, stacklevel=2)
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


def _parameters(problem: FitProblem, values: Dict[str, np.ndarray]) -> Dict[str, Any]:
    """Every parameter by name, as :attr:`Calibration.parameters` holds them."""
    q_reg, t = problem.registration(values)
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rot.to_matrix(q_reg), t
    return {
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


def _basins(
    problem: FitProblem, theta: np.ndarray, found: List[Found], options: dict, single: bool
) -> Tuple[Basin, ...]:
    """The basins the search found, best first, their costs of the data at the final sigmas
    (the best's at the fit itself): where the sigmas were estimated, the other basins' costs
    are at their optima under the first sigmas, a few steps from their own."""
    state = (problem.registration0.copy(), problem.marker0.copy())
    best_cost = data_cost(problem, theta, options)
    out = [(best_cost, theta, state, found[0].starts if found else 0)]
    for other in found[1:]:
        problem.registration0, problem.marker0 = other.state
        out.append(
            (data_cost(problem, other.trial.x, options), other.trial.x, other.state, other.starts)
        )
    threshold = ambiguity_threshold()
    results = []
    for rank, (cost, x, (registration0, marker0), starts) in enumerate(out):
        problem.registration0, problem.marker0 = registration0, marker0
        values = problem.unpack(x)
        excess = 2.0 * (cost - best_cost)
        results.append(
            Basin(
                cost=float(cost),
                excess=float(excess),
                stiffness=values["stiffness"][0] if single else values["stiffness"],
                parameters=_parameters(problem, values),
                starts=int(starts),
                ambiguous=bool(rank > 0 and excess <= threshold),
            )
        )
    problem.registration0, problem.marker0 = state
    order = [0] + sorted(range(1, len(results)), key=lambda i: results[i].cost)
    return tuple(results[i] for i in order)


#: A sample is an outlier where its residual's RMS per component exceeds this many times the
#: bulk's spread (1.4826 x the median absolute component: sigma for Gaussian noise, whatever
#: the outliers) and this many sigma; Gaussian noise gets there once in 1e15 samples of three
#: components.
_OUTLIER = 5.0


def _outlier_advice(residual: np.ndarray, parts: List[slice], width: int, squares: float) -> str:
    """Where outliers carry most of a kind's squared residuals under the linear loss, advice
    naming a robust loss and what it does; else ``""``."""
    whitened = np.concatenate([residual[rows] for rows in parts]).reshape(-1, width)
    spread = 1.4826 * float(np.median(np.abs(whitened)))
    per_sample = np.einsum("ij,ij->i", whitened, whitened)
    # Beyond 5 sigma too: round-off of noise-free data has no outliers, however it spreads.
    outlying = per_sample > width * (_OUTLIER * max(spread, 1.0)) ** 2
    share = float(per_sample[outlying].sum()) / squares if squares > 0 else 0.0
    if share <= 0.5:
        return ""
    return (
        f"{int(outlying.sum())} of {len(per_sample)} samples lie beyond {_OUTLIER:g}x the "
        f"others' spread and carry {share:.0%} of the squared residuals: outliers (mislabelled "
        "frames, say), which the default loss='linear' squares, so that a few pull the whole "
        "fit; loss='soft_l1' (or 'huber', 'cauchy') weighs a residual beyond 3 sigma by its "
        "size rather than its square"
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
    parameters = _parameters(problem, values)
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
        advice = "" if robust else _outlier_advice(residual, parts, width, squares)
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
                    f"check units and frames){'; ' + advice if advice else ''}",
                    UserWarning,
                    stacklevel=3,
                )
                advice = ""
        if advice:
            warnings.warn(f"{kind} residuals: {advice}", UserWarning, stacklevel=3)
    check_orientation_order(problem, theta, "soft_l1" if robust else "linear")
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
