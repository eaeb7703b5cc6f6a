"""Inverse problems (beyond the paper): the stiffness for a target, the reachable workspace, and
stiffness identification from measured poses."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ._arm import _LENGTHS, _WORKSPACES, Arm, _check_mode
from ._arrays import as_float_array, require

_PREFER = ("uniform", "soft", "stiff")


class UnreachableError(ValueError):
    """No stiffness within the bounds puts the end effector at the target.

    Attributes:
        distance: mm from the target to the nearest reachable point when it can be computed
            (one segment: exact, from the reachable boundary at that tendon length; several
            segments: the closest point the local solve found, an upper bound), else ``None``.
    """

    def __init__(self, message: str, distance: Optional[float] = None) -> None:
        super().__init__(message)
        self.distance = distance


def _bounds(arm: Arm, k_min: ArrayLike, k_max: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    from ._control import _per_spring

    low = np.array(_per_spring("k_min", k_min, arm))
    high = np.array(_per_spring("k_max", k_max, arm))
    bad = ~((low > 0) & np.isfinite(low) & np.isfinite(high) & (high >= low))
    if bad.any():
        index = int(np.argmax(bad))
        raise ValueError(f"k_min/k_max at segment {index // arm.n_springs + 1}, spring "
                         f"{index % arm.n_springs + 1}: got [{low[index]}, {high[index]}], "
                         "allowed: finite with 0 < k_min <= k_max N/mm")
    return low, high


def _reference(arm: Arm, low: np.ndarray, high: np.ndarray, reference: Optional[ArrayLike],
               prefer: str) -> np.ndarray:
    if reference is not None:
        ref = as_float_array("reference", reference)
        if ref.size != low.size:
            raise ValueError(f"reference: expected {arm.n_segments * arm.n_springs} values "
                             f"(n_segments, n_springs), got shape {ref.shape}")
        return ref.reshape(-1)
    if prefer not in _PREFER:
        raise ValueError(f"prefer: got {prefer!r}, allowed: {', '.join(map(repr, _PREFER))}")
    level = {"uniform": 0.5 * (low + high), "soft": low, "stiff": high}[prefer]
    # A uniform ring per segment at that level (its mean over the ring's bounds).
    ring = level.reshape(arm.n_segments, arm.n_springs).mean(axis=1, keepdims=True)
    return np.broadcast_to(ring, (arm.n_segments, arm.n_springs)).reshape(-1).copy()


def solve_stiffness(arm: Arm, target: ArrayLike, k_min: ArrayLike, k_max: ArrayLike,
                    tendon_length: Optional[float] = None, reference: Optional[ArrayLike] = None,
                    prefer: str = "uniform", tol: float = 1e-9,
                    return_tendon_length: bool = False) -> Any:
    """The stiffness ``(n_segments, n_springs)`` N/mm that puts the end effector exactly at
    ``target`` (mm), in the paper's model.

    One segment: at a fixed length the equilibrium ``A xi + B = M(xi) K = 0`` (Eq. 14, 19) is
    linear in ``K``, so this is one QP (clarabel): the ring closest to ``reference`` with
    ``M(xi_target) K = 0`` and ``k_min <= K <= k_max``; the tendon is ``|target|`` (with a
    thick top plate, the length of the chord that puts the plate's face at the target).
    Several segments: a bounded Gauss-Newton iteration on the whole-arm Jacobian from ``reference``,
    choosing the tendon too unless ``tendon_length`` is given; it is a local method.

    Args:
        reference: the stiffness to stay close to; default set by ``prefer``: a uniform ring
            per segment at the middle of its bounds (``"uniform"``), at ``k_min`` (``"soft"``)
            or at ``k_max`` (``"stiff"``).
        tol: several segments: the accepted end-effector error, mm.
        return_tendon_length: also return the tendon length (mm) the solution needs (one
            segment: ``|target|``; several: the given or the chosen one), as
            ``(stiffness, tendon_length)``.

    Raises:
        UnreachableError: (a ``ValueError``) no stiffness within the bounds reaches the target;
            ``.distance`` is the distance to the nearest reachable point where computable.
    """
    point = as_float_array("target", target)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f"target: expected a finite position of shape (3,) in mm, got {point!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: got {tol}, allowed: finite and > 0 mm")
    low, high = _bounds(arm, k_min, k_max)
    ref = _reference(arm, low, high, reference, prefer)
    if not np.all(np.isfinite(ref) & (ref > 0)):
        raise ValueError("reference: expected finite stiffnesses > 0 N/mm")
    if arm.n_segments == 1:
        ring = _solve_one_segment(arm, point, low, high, ref, tendon_length)
        tendon = float(np.linalg.norm(_chord(arm, point)))
        return (ring, tendon) if return_tendon_length else ring
    rest = float(arm.rest_length.sum())
    start = float(np.clip(np.linalg.norm(point), 0.3 * rest, rest))
    limits = (0.05 * rest, rest, start)
    # A local method that can stall (at a kink where a plate limit starts to bind, say): from
    # the reference first, then from a few seeded perturbations of it; the best is kept.
    rng = np.random.default_rng(0)
    best = None
    for attempt in range(6):
        start_k = ref if attempt == 0 else np.clip(ref * rng.uniform(0.5, 1.5, ref.size), low, high)
        k, tendon, residual, _ = arm._core.solve_arm_stiffness(
            point.tolist(), low.tolist(), high.tolist(), start_k.tolist(),
            None if tendon_length is None else float(tendon_length), limits, "paper",
            "project", float(tol), 200)
        if best is None or residual < best[2]:
            best = (k, tendon, residual)
        if residual <= tol:
            break
    assert best is not None
    k, tendon, residual = best
    if residual > tol:
        raise UnreachableError(
            f"target {point.tolist()} mm: the bounded Gauss-Newton solve stopped "
            f"{residual:.6g} mm away (a local method: the target may be unreachable with "
            "these bounds, or need another start via `reference`)", distance=float(residual))
    stiffness = np.array(k).reshape(arm.n_segments, arm.n_springs)
    return (stiffness, float(tendon)) if return_tendon_length else stiffness


def _chord(arm: Arm, point: np.ndarray) -> np.ndarray:
    """One segment: the chord tip (where the springs end) that puts the top plate's outer face
    at ``point``; ``point`` itself for a thin plate."""
    chord = arm._core.chord_for_face(0, point.tolist())
    if chord is None:
        raise UnreachableError(
            f"target {point.tolist()} mm: no pose of positive length puts the "
            f"{arm.plate_thickness[0]} mm thick top plate's face there")
    return np.array(chord)


def _solve_one_segment(arm: Arm, face: np.ndarray, low: np.ndarray, high: np.ndarray,
                       ref: np.ndarray, tendon_length: Optional[float]) -> np.ndarray:
    point = _chord(arm, face)
    d = float(np.linalg.norm(point))
    if tendon_length is not None and not np.isclose(tendon_length, d, rtol=1e-12):
        raise UnreachableError(
            f"target at distance {d} mm from the base, but a one-segment tip always lies at "
            f"the tendon length ({tendon_length} mm) from it",
            distance=abs(d - float(tendon_length)))
    if not point[2] > 0:
        raise UnreachableError(f"target z = {point[2]} mm: a segment's tip stays above its base")
    l0 = float(arm.rest_length[0])
    xi = point[:2]
    if d >= l0 and np.hypot(*xi) > 0:
        raise UnreachableError(
            f"|target| = {d} mm is not shorter than the rest length {l0} mm: the segment is "
            "straight there and stiffness cannot bend it", distance=float(np.hypot(*xi)))
    ring = arm._core.ring_for_tip(0, xi.tolist(), d, low.tolist(), high.tolist(), ref.tolist())
    if ring is None:
        boundary = reachable(arm, low, high, d).boundary
        lean = reachable(arm, low, high, d).radius
        angles = np.linspace(0.0, 2 * np.pi, lean.size, endpoint=False)
        chords = np.stack([lean * np.cos(angles), lean * np.sin(angles)], axis=1)
        raise UnreachableError(
            f"target {face.tolist()} mm: no stiffness within the bounds holds the tip there "
            f"at tendon length {d} mm", distance=_distance_to_polygon(xi, chords)
            if arm.plate_thickness[0] == 0 else None)
    return np.array(ring).reshape(1, arm.n_springs)


def _distance_to_polygon(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance from ``point`` to the closed polygon's edges (the target lies outside)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, edge) / np.einsum("ij,ij->i", edge, edge), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * edge - point, axis=1)))


@dataclass(frozen=True)
class Reachable:
    """Reachable end-effector positions at one tendon length (from :func:`reachable`).

    Attributes:
        tendon_length: mm.
        boundary: one segment: ``(n_directions, 3)`` points of the exact boundary of the
            reachable end-effector positions (a closed curve; on the sphere
            ``|p| = tendon_length`` for a thin plate, the top plate's outer face otherwise),
            else None.
        angles: one segment: ``(n_directions,)`` their azimuths, rad.
        radius: one segment: ``(n_directions,)`` the reach ``|xi|`` of the segment's chord
            (where its springs end) along each azimuth, mm.
        arm: the arm it was computed for.
        samples: several segments: ``(n_samples, 3)`` tips of random stiffness within the
            bounds (a Monte-Carlo sample of the reachable set), else None.
    """

    tendon_length: float
    boundary: Optional[np.ndarray]
    angles: Optional[np.ndarray]
    radius: Optional[np.ndarray]
    samples: Optional[np.ndarray]
    arm: Optional[Arm] = None

    def contains(self, points: ArrayLike) -> np.ndarray:
        """One segment: whether each ``(..., 3)`` point is reachable: its chord (the point
        itself for a thin plate) at the tendon length from the base (to 1e-9 relative) and
        within the boundary's lean at its azimuth."""
        if self.radius is None or self.angles is None:
            raise ValueError("contains: only a one-segment Reachable has an exact boundary")
        p = np.asarray(points, dtype=float)
        if self.arm is not None and self.arm.plate_thickness[0] > 0:
            flat = p.reshape(-1, 3)
            chords = [self.arm._core.chord_for_face(0, q.tolist()) for q in flat]
            p = np.array([c if c is not None else [np.nan] * 3 for c in chords]).reshape(p.shape)
        azimuth = np.mod(np.arctan2(p[..., 1], p[..., 0]), 2 * np.pi)
        reach = np.interp(azimuth, np.append(self.angles, 2 * np.pi),
                          np.append(self.radius, self.radius[0]))
        on_sphere = np.abs(np.linalg.norm(p, axis=-1) - self.tendon_length) <= (
            1e-9 * self.tendon_length)
        return np.asarray(on_sphere & (p[..., 2] > 0)
                          & (np.hypot(p[..., 0], p[..., 1]) <= reach * (1 + 1e-12) + 1e-300))


def reachable(arm: Arm, k_min: ArrayLike, k_max: ArrayLike, tendon_length: float,
              n_directions: int = 180, n_samples: int = 20000, seed: int = 0) -> Reachable:
    """The end-effector positions reachable with stiffness in ``[k_min, k_max]`` at a tendon
    length (mm), in the paper's model.

    One segment: the exact boundary, azimuth by azimuth: the largest lean ``|xi|`` whose free
    equilibrium some ring within the bounds holds (the feasibility of ``M(xi) K = 0``, bisected
    to 1e-9 of the length), capped at the plate-collision limit (beyond it the paper projects
    onto the limit). Several segments: a Monte-Carlo sample of ``n_samples`` random stiffnesses
    (uniform within the bounds) through the batched ``forward``.
    """
    low, high = _bounds(arm, k_min, k_max)
    length = float(tendon_length)
    if not (np.isfinite(length) and length > 0):
        raise ValueError(f"tendon_length: got {length}, allowed: finite and > 0 mm")
    if arm.n_segments == 1:
        angles = np.linspace(0.0, 2 * np.pi, int(n_directions), endpoint=False)
        if length >= arm.rest_length[0]:  # a slack tendon: the segment rests straight
            rest = float(arm.rest_length[0])
            boundary = np.tile([0.0, 0.0, rest + float(arm.plate_thickness[0])],
                               (angles.size, 1))
            return Reachable(rest, boundary, angles, np.zeros(angles.size), None, arm)
        radius = np.asarray(arm._core.reach_boundary(0, angles, length, low.tolist(),
                                                     high.tolist()))
        z = np.sqrt(np.maximum(length ** 2 - radius ** 2, 0.0))
        boundary = np.stack([radius * np.cos(angles), radius * np.sin(angles), z], axis=1)
        if arm.plate_thickness[0] > 0:  # the top plate's outer face, not the chord
            boundary = np.array([arm._core.face_for_chord(0, p.tolist()) for p in boundary])
        return Reachable(length, boundary, angles, radius, None, arm)
    rng = np.random.default_rng(seed)
    shape = (int(n_samples), arm.n_segments, arm.n_springs)
    stiffness = rng.uniform(low.reshape(shape[1:]), high.reshape(shape[1:]), size=shape)
    samples = np.asarray(arm.forward(stiffness, length).position)
    return Reachable(length, None, None, None, samples)


@dataclass
class FitResult:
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


def fit_stiffness(arm: Arm, tendon_lengths: ArrayLike, positions: ArrayLike,
                  k_min: ArrayLike, k_max: ArrayLike, initial: Optional[ArrayLike] = None,
                  tendon_forces: Optional[ArrayLike] = None, lengths: str = "paper",
                  weights: Optional[ArrayLike] = None, force_weight: float = 1.0,
                  regularization: float = 1e-3, loss: str = "linear", f_scale: float = 1.0,
                  n_starts: int = 8, seed: int = 0, workspace: Optional[str] = None,
                  **least_squares_options: Any) -> FitResult:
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

    tendons = as_float_array("tendon_lengths", tendon_lengths).reshape(-1)
    measured = as_float_array("positions", positions)
    if measured.shape != (tendons.size, 3):
        raise ValueError(f"positions: expected shape ({tendons.size}, 3) to match "
                         f"tendon_lengths, got {measured.shape}")
    low, high = _bounds(arm, k_min, k_max)
    start = (_reference(arm, low, high, None, "uniform") if initial is None
             else as_float_array("initial", initial).reshape(-1))
    if start.size != low.size:
        raise ValueError(f"initial: expected {low.size} values, got {start.size}")
    start = np.clip(start, low, high)
    w = np.ones(tendons.size) if weights is None else as_float_array("weights", weights)
    if w.shape != tendons.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"weights: expected {tendons.size} finite values >= 0")
    if tendons.size == 0:
        raise ValueError("tendon_lengths: expected at least one pose")
    if not np.all(np.isfinite(measured)):
        raise ValueError("positions: expected finite values (mm)")
    forces = None if tendon_forces is None else as_float_array("tendon_forces", tendon_forces)
    if forces is not None and forces.shape != tendons.shape:
        raise ValueError(f"tendon_forces: expected shape {tendons.shape}, got {forces.shape}")
    if forces is not None and not np.all(np.isfinite(forces)):
        raise ValueError("tendon_forces: expected finite values (N)")
    if workspace is None:
        workspace = "project" if lengths == "paper" else "exact"
    _check_mode("lengths", lengths, _LENGTHS)
    _check_mode("workspace", workspace, _WORKSPACES)
    if lengths == "exact" and workspace == "project":
        raise ValueError("workspace: lengths='exact' is the true energy minimum, which with the "
                         "plate limit is workspace='exact' (without it, 'none'); 'project' is "
                         "not an energy minimum to combine it with")
    shape = (arm.n_segments, arm.n_springs)
    pin = forces is None
    mean0 = float(start.mean())
    root_w = np.sqrt(w)[:, None]

    size = tendons.size * 3 + (0 if forces is None else tendons.size) + int(pin) + low.size

    def residual(k: np.ndarray) -> np.ndarray:
        try:
            jac = arm.jacobian(k.reshape(shape), tendons, lengths=lengths, workspace=workspace)
        except ValueError:
            # A trial stiffness for which the model has no pose at some tendon length (Eq. 18
            # needs a negative segment length): a cost the trust region will reject.
            return np.full(size, 1e6)
        parts = [(root_w * (jac.position - measured)).reshape(-1)]
        if forces is not None:
            parts.append(force_weight * (jac.tendon_force - forces))
        if pin:
            parts.append(np.array([np.sqrt(tendons.size) * (k.mean() - mean0)]))
        parts.append(regularization * (k - start))
        return np.concatenate(parts)

    def jacobian(k: np.ndarray) -> np.ndarray:
        jac = arm.jacobian(k.reshape(shape), tendons, lengths=lengths, workspace=workspace)
        rows = [(root_w[:, :, None] * jac.stiffness.reshape(tendons.size, 3, -1))
                .reshape(-1, k.size)]
        if forces is not None:
            rows.append(force_weight * jac.tendon_force_stiffness.reshape(tendons.size, -1))
        if pin:
            rows.append(np.full((1, k.size), np.sqrt(tendons.size) / k.size))
        rows.append(regularization * np.eye(k.size))
        return np.concatenate(rows)

    rng = np.random.default_rng(seed)
    starts = [start] + [rng.uniform(low, high) for _ in range(max(int(n_starts), 1) - 1)]
    if forces is not None:
        # Positions fix everything but the overall scale, which the forces fix (the force is
        # proportional to the stiffness scale): fit the positions first, rescale to the forces,
        # and refine from there.
        shape_only = fit_stiffness(arm, tendons, measured, low.reshape(shape),
                                   high.reshape(shape), start, None, lengths,
                                   weights, force_weight, regularization, loss, f_scale,
                                   n_starts, seed, workspace, **least_squares_options)
        model = np.asarray(arm.forward(shape_only.x, tendons, lengths=lengths,
                                       workspace=workspace).tendon_force)
        factor = float(model @ forces / (model @ model)) if model @ model > 0 else 1.0
        starts = [np.clip(shape_only.x.reshape(-1) * factor, low, high)]
    fit = None
    for first in starts:
        if pin:  # every start on the pinned scale
            first = np.clip(first * (mean0 / first.mean()), low, high)
        trial = least_squares(residual, first, jac=jacobian, bounds=(low, high), method="trf",
                              loss=loss, f_scale=f_scale, **least_squares_options)
        if fit is None or trial.cost < fit.cost:
            fit = trial
    assert fit is not None
    stiffness = fit.x.reshape(shape)
    final = arm.forward(stiffness, tendons, lengths=lengths, workspace=workspace)
    data_rows = fit.jac[:tendons.size * 3 + (0 if forces is None else tendons.size)]
    singular = np.linalg.svd(data_rows, compute_uv=False)
    rank = int(np.sum(singular > 1e-8 * singular[0])) if singular.size and singular[0] > 0 else 0
    residuals = np.asarray(final.position) - measured
    return FitResult(
        x=stiffness, success=bool(fit.success), message=str(fit.message), status=int(fit.status),
        fun=fit.fun, cost=float(fit.cost), nfev=int(fit.nfev), njev=int(fit.njev or 0),
        residuals=residuals, rms_mm=float(np.sqrt(np.mean(np.sum(residuals ** 2, axis=1)))),
        scale_pinned=pin,
        tendon_force_residuals=None if forces is None else np.asarray(final.tendon_force) - forces,
        rank=rank)

