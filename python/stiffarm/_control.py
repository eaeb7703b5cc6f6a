"""The stiffness controller (paper Sec. IV) and the quasi-static closed-loop simulation."""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Literal, Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _progress
from ._arm import DEFAULT_MODEL, Arm, as_arm
from ._arrays import (
    Seed,
    as_float_array,
    as_number,
    as_option,
    as_position,
    as_real,
    as_seed,
    random_generator,
)
from ._bounds import per_spring
from ._core import Model
from ._errors import invalid
from ._results import ControlAction, ControlResult
from .inverse._shaping import TipStiffnessGoal, parse_goal

Method = Literal["qp", "pinv", "lyapunov"]

#: ``simulate``'s default step (s) and the most steps a run may take (the core's limit).
_DT = 0.01
_MOST_STEPS = 1e8


def _target(value: ArrayLike, name: str = "target") -> list:
    return as_position(name, value).tolist()


def _chord_of(name: str, target: list) -> float:
    """``|target|``, the tendon length a target sets by default (Sec. IV), mm: > 0."""
    length = math.hypot(*target)
    if length == 0.0:  # (NaN and inf are the core's to name, coordinate by coordinate)
        raise invalid(
            name,
            f"got {target} mm, the base itself: the tendon length it sets, |target|, must be "
            "> 0 (give a target away from the base, or tendon_length)",
        )
    return length


def _stiffness(arm: Arm, name: str, value: ArrayLike) -> list:
    array = as_float_array(name, value)
    shape = (arm.n_segments, arm.n_springs)
    if array.shape not in (shape, (arm.n_springs,) if arm.n_segments == 1 else shape):
        raise invalid(name, f"expected shape {shape} (n_segments, n_springs), got {array.shape}")
    return array.reshape(-1).tolist()


class StiffnessController:
    """Moves the end effector to a target by changing spring stiffnesses alone (Sec. IV).

    One segment (the paper's controller, Lemma 4.1): the tendon is set to ``|p_des|`` so the
    segment length is fixed, and the stiffness rate ``Kdot`` makes the control matrix's
    prediction match the error, ``M Kdot = gain (xi - xi_des)`` (Eq. 20, 27). The tip then moves
    as ``dxi/dt = -gain A^-1 (xi - xi_des)`` and ``V = |xi - xi_des|^2`` (Eq. 22) decreases.

    Several segments (beyond the paper): ``Kdot`` (and, with ``tendon_limits``, the tendon rate)
    makes the whole-arm Jacobian's predicted tip velocity match ``-gain (P - P_des)`` by damped
    least squares, approaching the stiffness bounds and each segment's plate-collision limit
    (Eq. 3) within a fixed horizon rather than hitting them, so the law is continuous in time
    and a run is the same at any ``dt`` to discretisation error. Its convergence is local, not
    guaranteed like Lemma 4.1.

    Args:
        arm: the :class:`Arm`.
        k_min: the lower stiffness bound, N/mm; a scalar or broadcastable to
            ``(n_segments, n_springs)``; ``> 0``.
        k_max: the upper stiffness bound, N/mm, likewise; ``>= k_min``.
        method: ``"qp"`` (default): Eq. 21 as bounded least squares,
            ``min |M Kdot - gain (xi - xi_des)|^2`` subject to the bounds, solved by clarabel
            (the paper used MATLAB's lsqlin). ``"pinv"``: Eq. 20, the pseudo-inverse solution,
            clipped componentwise to the bounds. ``"lyapunov"``: the QP with the residual
            weighted by ``A^-1``, which matches the predicted tip velocity in the ``A`` norm;
            since ``Kdot = 0`` is always feasible, ``dV/dt <= 0`` then holds under any active
            bounds (Eq. 31), which the plain ``"qp"`` does not guarantee; one segment only
            (several raise :class:`InvalidOptionError`).
        gain: one segment: N/(mm s), the factor in ``M Kdot = gain (xi - xi_des)``; several
            segments: 1/s, the rate of the target tip velocity ``-gain (P - P_des)``.
        rate_limit: largest ``|dk_v/dt|``, N/mm/s. ``"auto"`` (default): the widest range
            ``max(k_max - k_min)`` per second, i.e. any spring may cross its whole range in
            one second; set your springs' real rate where known. ``None``: no limit (Eq. 20-21
            as the paper states them; one step may then jump a spring from bound to bound). A
            step asking for more is slowed as a whole, keeping its direction. With a limit, a
            moving tendon may cross its ``tendon_limits`` range in one second, and bounds are
            approached within ``0.25 (k_max - k_min) / rate_limit`` seconds.
        uniformity: 1/s; pulls each ring's spread around its mean out at this rate within the
            freedom the tracking leaves (changes that keep the predicted tip velocity, the null
            space of ``M`` or the Jacobian), the paper's closing wish that "the variation in
            stiffness around the segment is minimized". 0 (default) gives the minimum-norm rate.
        tendon_limits: several segments only: ``(low, high)`` tendon lengths in mm between
            which the controller may also move the tendon; ``None`` keeps it fixed.
        damping: damped least squares, ``lambda = damping * sigma_max`` of the (rate-scaled)
            Jacobian added as ``lambda^2 |Kdot|^2`` (dimensionless, >= 0). ``None``: 0 for one
            segment (Eq. 27 exactly), 0.02 for several (a tip direction at most 5x weaker than
            the strongest is tracked at >= 99% of the gain, weaker ones smoothly less).
        model: the :class:`Model` the position task uses and :func:`simulate` runs, as in
            :meth:`Arm.forward` (default ``Model.exact()``; ``Model.paper()`` is the paper's
            controller exactly, Eq. 14-19). A ``stiffness_goal`` needs exact lengths.
        stiffness_goal: several segments: a tip-stiffness goal pursued in the freedom the
            position task leaves: a symmetric positive definite ``(3, 3)`` matrix
            in N/mm, or ``(directions (k, 3), stiffness (k,) N/mm)``, as in
            :func:`solve_stiffness`. Each step adds the stiffness rate that closes
            ``r_j = ln(u_j^T K_tip u_j / s_j)`` at the rate ``stiffness_gain`` (a damped
            Gauss-Newton step within the null space of the position task's Jacobian), and
            the rate fit takes the rates closest to it that keep the predicted tip velocity,
            within the bounds: the position task comes first. ``K_tip`` is the exact model's
            (:meth:`Arm.tip_stiffness`, analytic derivatives from
            :meth:`Arm.tip_stiffness_jacobian`). A local method: from some rings it stops at
            a local optimum short of what :func:`stiffness_range` finds from several starts.
        stiffness_weights: ``(k,)`` weights ``>= 0`` of the goal's directions (six, x, y, z,
            xy, xz, yz, for a matrix); default all 1.
        stiffness_gain: 1/s, the rate at which the stiffness residuals close where the
            freedom allows (at most ``0.1 / dt`` per step, the uniformity's guard).
        hold: ``"length"`` or ``"force"``: the tendon's response in ``K_tip``, as in
            :meth:`Arm.tip_stiffness`.
        shaping_tol: mm, how far the stiffness task may push the tip off the position
            task's path: the null-space drift leaves the tip still only to first order, so
            each step of it is slowed until the tip's own motion in that step is at most
            ``shaping_tol * gain * dt`` (the position task, closing errors at ``gain``,
            then holds the tip within about this). Near a soft pose the tip is very
            sensitive to the springs, and an unguarded drift moved it 6.6 mm in one step.

    Every step keeps ``k_min <= K + dt Kdot <= k_max`` and ``|Kdot| <= rate_limit``. Each
    step's small QP is solved exactly by a dense active-set method (clarabel as the fallback).
    The settings are read-only (the core holds them): make a new controller to change one.
    """

    __slots__ = (
        "_arm",
        "_core",
        "_method",
        "_gain",
        "_uniformity",
        "_k_min",
        "_k_max",
        "_tendon_limits",
        "_model",
        "_stiffness_goal",
        "_stiffness_gain",
        "_stiffness_weights",
        "_hold",
        "_shaping_tol",
    )

    def __init__(
        self,
        arm: Arm,
        k_min: ArrayLike,
        k_max: ArrayLike,
        *,
        method: Method = "qp",
        gain: float = 1.0,
        rate_limit: Union[float, None, Literal["auto"]] = "auto",
        uniformity: float = 0.0,
        tendon_limits: Optional[Tuple[float, float]] = None,
        damping: Optional[float] = None,
        model: Model = DEFAULT_MODEL,
        stiffness_goal: Optional[TipStiffnessGoal] = None,
        stiffness_weights: Optional[ArrayLike] = None,
        stiffness_gain: float = 1.0,
        hold: str = "length",
        shaping_tol: float = 0.01,
    ) -> None:
        as_arm(arm)
        if tendon_limits is not None:
            if arm.n_segments == 1:
                raise invalid(
                    "tendon_limits",
                    "a one-segment controller sets the tendon to |target| (Sec. IV); pass None",
                )
            if np.ndim(tendon_limits) != 1 or len(tendon_limits) != 2:
                raise invalid("tendon_limits", "expected (low, high) in mm")
            tendon_limits = (
                as_number("tendon_limits", tendon_limits[0]),
                as_number("tendon_limits", tendon_limits[1]),
            )
        low, high = per_spring("k_min", k_min, arm), per_spring("k_max", k_max, arm)
        goal: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
        # Checked whether or not a goal uses them: a typo is never silently ignored.
        as_option("hold", hold)
        shaping = (
            as_real("stiffness_gain", stiffness_gain, low=0.0, low_open=True, unit="1/s"),
            as_real("shaping_tol", shaping_tol, low=0.0, low_open=True, unit="mm"),
        )
        as_option("method", method)
        if stiffness_goal is not None:
            goal = parse_goal(
                stiffness_goal, stiffness_weights, "stiffness_goal", "stiffness_weights"
            )
        elif stiffness_weights is not None:
            raise invalid("stiffness_weights", "weights of a goal: pass stiffness_goal too")
        # The core checks every value, by name, once.
        self._core = _core.ControllerCore(
            arm._core,
            method=method,
            gain=gain,
            rate_limit=rate_limit,
            uniformity=uniformity,
            damping=damping,
            k_min=low.tolist(),
            k_max=high.tolist(),
            tendon_limits=None if tendon_limits is None else list(tendon_limits),
            model=model,
            goal_directions=None if goal is None else goal[0].tolist(),
            goal_values=None if goal is None else goal[1].tolist(),
            goal_weights=None if goal is None else goal[2].tolist(),
            stiffness_gain=shaping[0],
            shaping_tol=shaping[1],
            hold=hold,
        )
        self._model = model
        self._stiffness_goal = None if goal is None else (goal[0], goal[1])
        self._stiffness_weights = None if goal is None else goal[2]
        self._stiffness_gain = shaping[0] if goal is not None else 0.0
        self._hold = hold
        self._shaping_tol = shaping[1]
        self._arm = arm
        self._method = method
        self._gain = float(gain)
        self._uniformity = float(uniformity)
        self._k_min = low.reshape(arm.n_segments, arm.n_springs)
        self._k_max = high.reshape(arm.n_segments, arm.n_springs)
        for bounds in (self._k_min, self._k_max):
            bounds.flags.writeable = False
        self._tendon_limits = tendon_limits

    @property
    def arm(self) -> Arm:
        """The arm the controller drives."""
        return self._arm

    @property
    def method(self) -> str:
        """``"qp"``, ``"pinv"`` or ``"lyapunov"``."""
        return self._method

    @property
    def gain(self) -> float:
        """N/(mm s) for one segment, 1/s for several."""
        return self._gain

    @property
    def rate_limit(self) -> Optional[float]:
        """The largest ``|dk_v/dt|`` in force, N/mm/s (``"auto"`` resolved), or None."""
        return self._core.rate_limit

    @property
    def tendon_rate_limit(self) -> Optional[float]:
        """The largest tendon rate in force, mm/s, or None (unlimited, or a fixed tendon)."""
        return self._core.tendon_rate_limit

    @property
    def damping(self) -> float:
        """The damping in force (``None`` resolved): ``lambda / sigma_max``."""
        return self._core.damping

    @property
    def uniformity(self) -> float:
        """1/s, the pull of each ring towards its mean within the tracking's freedom."""
        return self._uniformity

    @property
    def k_min(self) -> np.ndarray:
        """``(n_segments, n_springs)`` lower stiffness bounds, N/mm (read-only)."""
        return self._k_min

    @property
    def k_max(self) -> np.ndarray:
        """``(n_segments, n_springs)`` upper stiffness bounds, N/mm (read-only)."""
        return self._k_max

    @property
    def tendon_limits(self) -> Optional[Tuple[float, float]]:
        """``(low, high)`` mm within which the tendon moves (several segments), or None."""
        return self._tendon_limits

    @property
    def model(self) -> Model:
        """The :class:`Model` of the position task (and of :func:`simulate`'s plant)."""
        return self._model

    @property
    def stiffness_goal(self) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """``(directions (k, 3), stiffness (k,) N/mm)`` of the tip-stiffness goal, or None."""
        return self._stiffness_goal

    @property
    def stiffness_gain(self) -> float:
        """1/s, the rate of the stiffness task (0 without one)."""
        return self._stiffness_gain

    def __repr__(self) -> str:
        shaping = (
            ""
            if self._stiffness_goal is None
            else f", stiffness_goal along {len(self._stiffness_goal[1])} direction(s), "
            f"stiffness_gain={self._stiffness_gain}"
        )
        return (
            f"StiffnessController({self._arm!r}, method={self.method!r}, gain={self.gain}, "
            f"rate_limit={self.rate_limit}, uniformity={self.uniformity}, "
            f"damping={self.damping}, model={self.model!r}{shaping})"
        )

    def __reduce__(self):
        settings = dict(
            method=self.method,
            gain=self.gain,
            rate_limit=self.rate_limit,
            uniformity=self.uniformity,
            tendon_limits=self.tendon_limits,
            damping=self.damping,
            model=self.model,
            stiffness_goal=self._stiffness_goal,
            stiffness_weights=self._stiffness_weights,
            stiffness_gain=self._stiffness_gain if self._stiffness_goal is not None else 1.0,
            hold=self._hold,
            shaping_tol=self._shaping_tol,
        )
        return (_controller, (self._arm, self.k_min, self.k_max, settings))

    def rate(
        self,
        stiffness: ArrayLike,
        target: ArrayLike,
        *,
        dt: float = 0.01,
        tendon_length: Optional[float] = None,
        measured_position: Optional[ArrayLike] = None,
    ) -> np.ndarray:
        """One control action: ``Kdot`` (N/mm/s), shape ``(n_segments, n_springs)``.

        Args:
            stiffness: current stiffness ``(n_segments, n_springs)`` N/mm, within the bounds
                (a one-segment arm also takes ``(n_springs,)``).
            target: desired end-effector position ``(3,)``, mm.
            dt: the time (s) the rate will be applied for; it sets how near the bounds are.
            tendon_length: several segments: the current tendon length, mm (default
                ``|target|``); one segment always runs at ``|target|``.
            measured_position: a measured end-effector position ``(3,)`` mm (a
                motion-capture reading) to close the loop on in place of the model's; the
                model at ``stiffness`` still gives the direction (Eq. 19's ``M``, or the
                whole-arm Jacobian).

        Raises:
            ValueError: bad input, or a pose where stiffness has no authority (a segment at
                its rest length).
        """
        return self._step(stiffness, target, dt, tendon_length, measured_position)["stiffness_rate"]

    def action(
        self,
        stiffness: ArrayLike,
        target: ArrayLike,
        *,
        dt: float = 0.01,
        tendon_length: Optional[float] = None,
        measured_position: Optional[ArrayLike] = None,
    ) -> ControlAction:
        """One control action in full, for running the law on hardware: the stiffness rate,
        the tendon rate (mm/s; 0 unless ``tendon_limits`` let the tendon move), the error fed
        back (mm) and whether a bound or rate limit shaped the step. Arguments as
        :meth:`rate`."""
        return ControlAction._from_fields(
            self._step(stiffness, target, dt, tendon_length, measured_position)
        )

    def _step(self, stiffness, target, dt, tendon_length, measured_position=None):
        target = _target(target)
        tendon = (
            _chord_of("target", target)
            if tendon_length is None
            else as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
        )
        measured = None
        if measured_position is not None:
            measured = _target(measured_position, "measured_position")
        step = self._core.rate(
            _stiffness(self._arm, "stiffness", stiffness), target, tendon, dt=dt, measured=measured
        )
        step["stiffness_rate"] = step["stiffness_rate"].reshape(
            self._arm.n_segments, self._arm.n_springs
        )
        return step


def simulate(
    controller: StiffnessController,
    initial_stiffness: ArrayLike,
    target: ArrayLike,
    *,
    dt: float = 0.01,
    t_max: float = 600.0,
    tol: float = 0.05,
    tendon_length: Optional[float] = None,
    callback: Optional[Callable[[Dict[str, Any]], object]] = None,
    max_records: int = 100_000,
    plant: Optional[Arm] = None,
    measurement_noise: float = 0.0,
    seed: Seed = None,
    progress: Optional[bool] = None,
    stiffness_tol: float = 0.01,
) -> ControlResult:
    """Quasi-static closed loop (paper Sec. IV-A, V-B), run entirely in Rust, GIL released.

    Each step computes ``Kdot`` with ``controller``, applies it for ``dt`` seconds and
    recomputes the equilibrium, until the end effector is within ``tol`` mm of ``target`` or
    ``t_max`` seconds pass. One segment runs at the tendon ``|target|`` (with a thick top
    plate, the length of the chord that puts its face at the target); for several segments
    ``tendon_length`` (mm, default ``|target|``) is the starting tendon. A one-segment target
    that no stiffness within the bounds can hold (beyond the plate-collision limit, or outside
    the bounds' reach), or a several-segment target farther from the base than the tendon (the
    top of ``tendon_limits`` when it moves) plus the plates spans, is reported as
    ``status="unreachable"`` without simulating.

    Args:
        controller: a :class:`StiffnessController`.
        initial_stiffness: ``(n_segments, n_springs)`` N/mm within the bounds.
        target: ``(3,)`` mm.
        dt: the time step, s, ``> 0``.
        t_max: the longest simulated time, s, ``> 0``.
        tol: the error that counts as converged, mm, ``> 0``.
        callback: for long runs, ``callback(state)`` is called at most every 50 ms of
            computation (not simulated time) with ``state`` a dict of ``"t"`` (s),
            ``"stiffness"`` (``(n_segments, n_springs)`` N/mm), ``"position"`` (``(3,)`` mm),
            ``"error"`` (mm) and ``"tendon_length"`` (mm) of the current step. A true return
            (as in SciPy's ``minimize``) stops the run with ``status="stopped"``, the
            trajectory kept up to that step; an exception it raises propagates.
        max_records: the most rows the result keeps (``>= 2``). A run of more steps keeps
            every ``2**j``-th step (each time the rows would exceed it, every other row is
            dropped and the stride doubles), the start and the last step always, so memory
            stays bounded however long the run; ``t`` gives each row's time.
        plant: the arm the loop runs on, if not the controller's own (same numbers of segments
            and springs; other geometry, to measure robustness to model error). Its tip is
            what is measured and fed back; ``position`` and ``error`` are the plant's true
            ones, and ``success`` means the plant's tip is within ``tol``.
        measurement_noise: standard deviation (mm, 0 to 1e6) of Gaussian noise on each
            coordinate of the measured tip; with noise (or a plant) the controller is fed the
            measurement, while ``position``, ``error`` and ``success`` stay the true tip's,
            never the noisy reading's.
        seed: of the noise: ``None`` (default) draws fresh entropy, an integer >= 0 or a
            ``numpy.random.Generator`` makes it reproducible.
        progress: a progress bar over the simulated time (tqdm), updated with ``callback``'s
            cadence: ``None`` shows one in Jupyter or a terminal when tqdm is installed and
            the run lasts over half a second, ``False`` never, ``True`` always.
        stiffness_tol: with the controller's ``stiffness_goal``: the run converges once
            the tip is within ``tol`` and the largest ``|ln(u_j^T K_tip u_j / s_j)|`` is
            below this (0.01: about 1%); it stalls (``status="stalled"``, the message saying
            so) where the bounds allow no closer stiffness.
    """
    if not isinstance(controller, StiffnessController):
        raise invalid(
            "controller", f"expected a StiffnessController, got {type(controller).__name__}"
        )
    arm = controller.arm
    target_list = _target(target)
    tendon = (
        _chord_of("target", target_list)
        if tendon_length is None
        else as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
    )
    if plant is not None and not isinstance(plant, Arm):
        raise invalid("plant", f"expected an Arm or None, got {type(plant).__name__}")
    if plant is not None and plant.spring_law is not None and controller.model.lengths != "exact":
        raise invalid(
            "plant",
            f"its springs are not linear, and the controller's model ({controller.model!r}) "
            "is the paper's closed form for linear springs: build the controller with "
            "model=Model.exact() (the default)",
        )
    seed = as_seed("seed", seed)
    if not isinstance(seed, int):
        # The core's noise stream takes 64 bits: a Generator's stream (or fresh entropy).
        seed = int(random_generator("seed", seed).integers(0, 2**64, dtype=np.uint64))
    if callback is not None and not callable(callback):
        raise invalid("callback", f"got {type(callback).__name__}, expected a callable or None")
    show_progress = _progress.check(progress)
    # The core checks every value, by name, once.
    settings = _core.SimulationSettingsCore(
        dt=dt,
        t_max=t_max,
        tol=tol,
        max_records=max_records,
        stiffness_tol=stiffness_tol,
        measurement_noise=measurement_noise,
        seed=seed,
    )
    if settings.dt > 0 and settings.t_max / settings.dt > _MOST_STEPS and dt == _DT:
        # The core names dt, its usual culprit; here the caller changed t_max only.
        raise invalid(
            "t_max",
            f"got {settings.t_max:g} s, allowed: at most {_MOST_STEPS:g} steps of dt = {_DT} s "
            f"(t_max <= {_MOST_STEPS * _DT:g} s; a larger dt for a longer run)",
        )
    with _progress.Bar(show_progress, settings.t_max, "simulate", "s") as bar:
        observe: Optional[Callable[[float, np.ndarray, np.ndarray, float, float], object]] = None
        if callback is not None or bar.shown:
            user_callback = callback

            def show(t: float, k: np.ndarray, p: np.ndarray, e: float, tendon: float) -> object:
                bar.reach(t)
                bar.describe(f"error {e:.3g} mm")
                if user_callback is None:
                    return None
                shaped = k.reshape(arm.n_segments, arm.n_springs)
                state = {"t": t, "stiffness": shaped, "position": p, "error": e}
                return user_callback({**state, "tendon_length": tendon})

            observe = show
        run = controller._core.simulate(
            _stiffness(arm, "initial_stiffness", initial_stiffness),
            target_list,
            tendon,
            settings=settings,
            callback=observe,
            plant=None if plant is None else plant._core,
        )
    converged = run["status"] == "converged"
    return ControlResult(
        success=converged,
        time=float(run["t"][-1]) if converged else float("nan"),
        status=run["status"],
        message=run["message"],
        t=run["t"],
        stiffness=run["stiffness"].reshape(-1, arm.n_segments, arm.n_springs),
        position=run["position"],
        error=run["error"],
        tendon_length=run["tendon_length"],
        bound_active=run["bound_active"],
        target=np.array(target_list),
        stiffness_error=run["stiffness_error"] if controller.stiffness_goal is not None else None,
    )


def _controller(arm: Arm, k_min: np.ndarray, k_max: np.ndarray, settings: dict):
    """A pickled controller, made again from its settings."""
    return StiffnessController(arm, k_min, k_max, **settings)
