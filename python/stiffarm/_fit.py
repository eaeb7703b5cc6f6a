"""Stiffness identification from measured poses over a tendon sweep (beyond the paper)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, List, Optional

import numpy as np
from numpy.typing import ArrayLike

from ._arm import Arm, Lengths, Workspace
from ._arrays import as_float_array, require
from ._bounds import reference_ring, spring_bounds
from ._errors import NoPoseError, TendonTooShortError, invalid
from ._results import Indexable

#: The robust losses of ``scipy.optimize.least_squares``.
_LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")


@dataclass
class FitResult(Indexable):
    """A stiffness fit (from :func:`fit_stiffness`); fields as in ``scipy.optimize.OptimizeResult``.

    Attributes:
        x: the fitted stiffness, ``(n_segments, n_springs)`` N/mm (also ``stiffness``).
        success, message, status, nfev, njev: the solver's report.
        fun: the weighted residual vector; cost: half its squared norm.
        residuals: ``(n_poses, 3)`` model minus measured positions, mm.
        rms_mm: the RMS of ``|residual|`` over the poses, mm.
        scale_pinned: True when positions alone were fitted, so the overall stiffness scale is
            not identifiable and was pinned: the fitted mean stiffness equals the initial one.
        tendon_force_residuals: ``(n_poses,)`` model minus measured force, N, when forces were
            given.
        rank: the numerical rank of the data's Jacobian at the fit (positions and forces, not
            the pin or the regularisation): how many combinations of stiffness the data fix.
            A tendon sweep fixes at most ``2 n_segments + n_segments - 1`` (each ring's bending
            vector ``A^-1 b`` and the axial-stiffness ratios), one more with forces.
    """

    x: np.ndarray
    success: bool
    message: str
    status: int
    fun: np.ndarray
    cost: float
    nfev: int
    njev: int
    residuals: np.ndarray
    rms_mm: float
    scale_pinned: bool
    tendon_force_residuals: Optional[np.ndarray]
    rank: int

    @property
    def stiffness(self) -> np.ndarray:
        return self.x

    def __repr__(self) -> str:
        return (
            f"FitResult(success={self.success}, rms_mm={self.rms_mm:.4g}, rank={self.rank}, "
            f"scale_pinned={self.scale_pinned}, nfev={self.nfev}, "
            f"x shape {self.x.shape})"
        )


@dataclass(frozen=True)
class _Data:
    """A fit's validated inputs."""

    arm: Arm
    tendons: np.ndarray
    measured: np.ndarray
    forces: Optional[np.ndarray]
    root_weights: np.ndarray
    low: np.ndarray
    high: np.ndarray
    start: np.ndarray
    lengths: str
    workspace: str
    force_weight: float
    regularization: float

    @property
    def shape(self) -> tuple:
        return (self.arm.n_segments, self.arm.n_springs)

    def data_rows(self, with_forces: bool) -> int:
        return self.tendons.size * 3 + (self.tendons.size if with_forces else 0)


def _validate(
    arm: Arm,
    tendon_lengths: ArrayLike,
    positions: ArrayLike,
    k_min: ArrayLike,
    k_max: ArrayLike,
    initial: Optional[ArrayLike],
    tendon_forces: Optional[ArrayLike],
    lengths: str,
    workspace: Optional[str],
    weights: Optional[ArrayLike],
    force_weight: float,
    regularization: float,
) -> _Data:
    tendons = as_float_array("tendon_lengths", tendon_lengths).reshape(-1)
    measured = as_float_array("positions", positions)
    if measured.shape != (tendons.size, 3):
        raise invalid(
            "positions",
            f"expected shape ({tendons.size}, 3) to match tendon_lengths, got {measured.shape}",
        )
    low, high = spring_bounds(arm, k_min, k_max)
    start = (
        reference_ring(arm, low, high, None, "uniform")
        if initial is None
        else as_float_array("initial", initial).reshape(-1)
    )
    if start.size != low.size:
        raise invalid("initial", f"expected {low.size} values, got {start.size}")
    if not np.all(np.isfinite(start) & (start > 0)):
        raise invalid("initial", "expected finite stiffnesses > 0 N/mm")
    w = np.ones(tendons.size) if weights is None else as_float_array("weights", weights)
    if w.shape != tendons.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise invalid("weights", f"expected {tendons.size} finite values >= 0")
    if tendons.size == 0:
        raise invalid("tendon_lengths", "expected at least one pose")
    if not np.any(w > 0):
        raise invalid("weights", "every weight is 0: there is no data to fit")
    if not np.all(np.isfinite(measured)):
        raise invalid("positions", "expected finite values (mm)")
    forces = None if tendon_forces is None else as_float_array("tendon_forces", tendon_forces)
    if forces is not None and forces.shape != tendons.shape:
        raise invalid("tendon_forces", f"expected shape {tendons.shape}, got {forces.shape}")
    if forces is not None and not (np.all(np.isfinite(forces)) and np.all(forces >= 0)):
        raise invalid("tendon_forces", "expected finite values >= 0 (N; a tendon only pulls)")
    for name, value in (("force_weight", force_weight), ("regularization", regularization)):
        if not (np.isfinite(value) and value >= 0):
            raise invalid(name, f"got {value}, allowed: finite and >= 0")
    if not np.any(high > low):
        raise invalid("k_max", "equals k_min for every spring: there is nothing to fit")
    if workspace is None:
        workspace = "project" if lengths == "paper" else "exact"
    arm._core.check_options(lengths, workspace)
    return _Data(
        arm,
        tendons,
        measured,
        forces,
        np.sqrt(w)[:, None],
        low,
        high,
        np.clip(start, low, high),
        lengths,
        workspace,
        float(force_weight),
        float(regularization),
    )


def _problem(data: _Data, use_forces: bool, pin: bool, mean0: float):
    """The residual vector and its Jacobian of a fit, as functions of the flat stiffness."""
    n = data.tendons.size
    forces = data.forces if use_forces else None
    size = data.data_rows(forces is not None) + int(pin) + data.low.size

    def evaluate(k: np.ndarray) -> Any:
        return data.arm.jacobian(
            k.reshape(data.shape), data.tendons, lengths=data.lengths, workspace=data.workspace
        )

    def residual(k: np.ndarray) -> np.ndarray:
        try:
            jac = evaluate(k)
        except (NoPoseError, TendonTooShortError):
            # A trial stiffness for which the model has no pose at some tendon length (Eq. 18
            # needs a negative segment length, say): a cost the trust region will reject.
            return np.full(size, 1e6)
        parts = [(data.root_weights * (jac.position - data.measured)).reshape(-1)]
        if forces is not None:
            parts.append(data.force_weight * (jac.tendon_force - forces))
        if pin:
            parts.append(np.array([np.sqrt(n) * (k.mean() - mean0)]))
        parts.append(data.regularization * (k - data.start))
        return np.concatenate(parts)

    def jacobian(k: np.ndarray) -> np.ndarray:
        try:
            jac = evaluate(k)
        except (NoPoseError, TendonTooShortError):
            # Where the residual is the no-pose penalty the penalty is flat: no slope.
            return np.zeros((size, k.size))
        rows = [
            (data.root_weights[:, :, None] * jac.position_by_stiffness.reshape(n, 3, -1)).reshape(
                -1, k.size
            )
        ]
        if forces is not None:
            rows.append(data.force_weight * jac.tendon_force_by_stiffness.reshape(n, -1))
        if pin:
            rows.append(np.full((1, k.size), np.sqrt(n) / k.size))
        rows.append(data.regularization * np.eye(k.size))
        return np.concatenate(rows)

    return residual, jacobian


def _best_fit(
    data: _Data,
    starts: List[np.ndarray],
    use_forces: bool,
    least_squares: Callable[..., Any],
    options: dict,
) -> Any:
    """The lowest-cost bounded least-squares fit from several starts. Springs with
    ``k_min == k_max`` are held there (SciPy needs ``lb < ub``); the result's ``x`` and
    ``jac`` cover every spring."""
    pin = not use_forces
    mean0 = float(data.start.mean())
    residual, jacobian = _problem(data, use_forces, pin, mean0)
    free = data.high > data.low

    def full(y: np.ndarray) -> np.ndarray:
        k = data.low.copy()
        k[free] = y
        return k

    best = None
    for first in starts:
        if pin:  # every start on the pinned scale
            first = np.clip(first * (mean0 / first.mean()), data.low, data.high)
        trial = least_squares(
            lambda y: residual(full(y)),
            first[free],
            jac=lambda y: jacobian(full(y))[:, free],
            bounds=(data.low[free], data.high[free]),
            method="trf",
            **options,
        )
        if best is None or trial.cost < best.cost:
            best = trial
    assert best is not None
    best.x = full(best.x)
    best.jac = jacobian(best.x)
    if not np.all(np.isfinite(best.fun)) or np.max(np.abs(best.fun)) >= 1e6:
        raise invalid(
            "tendon_lengths",
            "no start found stiffnesses with a pose at every tendon length of the sweep (the "
            "model needs a longer tendon for them): narrow the bounds or pass `initial`",
        )
    return best


def fit_stiffness(
    arm: Arm,
    tendon_lengths: ArrayLike,
    positions: ArrayLike,
    k_min: ArrayLike,
    k_max: ArrayLike,
    initial: Optional[ArrayLike] = None,
    tendon_forces: Optional[ArrayLike] = None,
    lengths: Lengths = "paper",
    weights: Optional[ArrayLike] = None,
    force_weight: float = 1.0,
    regularization: float = 1e-3,
    loss: str = "linear",
    f_scale: float = 1.0,
    n_starts: int = 8,
    seed: int = 0,
    workspace: Optional[Workspace] = None,
    **least_squares_options: Any,
) -> FitResult:
    """Fit every spring stiffness to measured end-effector positions over a tendon sweep, by
    bounded nonlinear least squares (``scipy.optimize.least_squares``, ``trf``) with the
    library's analytical Jacobian.

    What a tendon sweep can identify: in the paper's model each segment's bending over the
    sweep depends on its ring only through the 2-vector ``A^-1 b`` (Eq. 14), and the segment
    lengths on the rings only through the ratios of their axial stiffnesses (Eq. 18). So the
    positions fix ``3 n_segments - 1`` combinations of the ``n_segments * n_springs``
    stiffnesses (2 of 6 for one segment, 8 of 18 for three), tendon forces one more (the
    absolute scale); ``rank`` reports it. Among all stiffnesses that explain the data equally
    well the fit returns the one closest to ``initial``: a small ``regularization`` residual
    (mm per N/mm) pulls the unidentified combinations there. Without ``tendon_forces`` the
    overall scale is unidentified as well and an extra residual pins the mean stiffness to that
    of ``initial`` (``scale_pinned``).

    Args:
        tendon_lengths: ``(n_poses,)`` mm. positions: ``(n_poses, 3)`` measured tips, mm.
        k_min, k_max: bounds, N/mm (scalars or per spring).
        initial: the starting stiffness (default: mid-bounds uniform rings).
        tendon_forces: ``(n_poses,)`` measured tendon forces, N, or None.
        lengths: the length model, ``"paper"`` or ``"exact"``.
        workspace: the plate-collision model (as in :meth:`Arm.forward`); default
            ``"project"`` for the paper's lengths and ``"exact"`` for the exact ones, so that a
            sweep that reaches the plate limit is fitted in either model. Measured tendon forces
            are consistent with every mode: the model's ``tendon_force`` is always the tension
            of its pose, ``-dE/dl_t``.
        weights: ``(n_poses,)`` per-pose weights of the position residuals.
        force_weight: mm of position residual per N of force residual.
        regularization: weight (mm per N/mm) of the pull towards ``initial``.
        n_starts, seed: the fit is local and several-segment sweeps have local minima; it runs
            from ``initial`` and from ``n_starts - 1`` random stiffnesses within the bounds
            (seeded) and keeps the lowest cost.
        loss, f_scale: a robust loss for outliers, as in ``least_squares`` (e.g. ``"soft_l1"``).
    """
    least_squares = require("scipy.optimize", "fit", "fit_stiffness").least_squares  # type: ignore[attr-defined]
    if loss not in _LOSSES:
        raise invalid("loss", f"got {loss!r}, allowed: {', '.join(map(repr, _LOSSES))}")
    if isinstance(n_starts, (bool, np.bool_)) or not isinstance(n_starts, (int, np.integer)):
        raise invalid("n_starts", f"expected an integer >= 1, got {n_starts!r}")
    if n_starts < 1:
        raise invalid("n_starts", f"got {n_starts}, allowed: an integer >= 1")
    data = _validate(
        arm,
        tendon_lengths,
        positions,
        k_min,
        k_max,
        initial,
        tendon_forces,
        lengths,
        workspace,
        weights,
        force_weight,
        regularization,
    )
    options = dict(loss=loss, f_scale=f_scale, **least_squares_options)
    rng = np.random.default_rng(seed)
    starts = [data.start] + [rng.uniform(data.low, data.high) for _ in range(int(n_starts) - 1)]
    # Positions fix the shape; without forces the overall scale is pinned to the start's.
    fit = _best_fit(data, starts, False, least_squares, options)
    if data.forces is not None:
        # The forces fix the scale (the force is proportional to it): rescale the
        # positions-only fit to the forces and refine with both from there.
        shape_only = fit.x
        model = np.asarray(
            arm.forward(
                shape_only.reshape(data.shape),
                data.tendons,
                lengths=data.lengths,
                workspace=data.workspace,
            ).tendon_force
        )
        factor = float(model @ data.forces / (model @ model)) if model @ model > 0 else 1.0
        fit = _best_fit(
            data, [np.clip(shape_only * factor, data.low, data.high)], True, least_squares, options
        )
    return _result(data, fit)


def _result(data: _Data, fit: Any) -> FitResult:
    stiffness = fit.x.reshape(data.shape)
    final = data.arm.forward(
        stiffness, data.tendons, lengths=data.lengths, workspace=data.workspace
    )
    singular = np.linalg.svd(fit.jac[: data.data_rows(data.forces is not None)], compute_uv=False)
    rank = int(np.sum(singular > 1e-8 * singular[0])) if singular.size and singular[0] > 0 else 0
    residuals = np.asarray(final.position) - data.measured
    return FitResult(
        x=stiffness,
        success=bool(fit.success),
        message=str(fit.message),
        status=int(fit.status),
        fun=fit.fun,
        cost=float(fit.cost),
        nfev=int(fit.nfev),
        njev=int(fit.njev or 0),
        residuals=residuals,
        rms_mm=float(np.sqrt(np.mean(np.sum(residuals**2, axis=1)))),
        scale_pinned=data.forces is None,
        tendon_force_residuals=(
            None if data.forces is None else np.asarray(final.tendon_force) - data.forces
        ),
        rank=rank,
    )
