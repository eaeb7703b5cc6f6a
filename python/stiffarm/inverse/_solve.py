"""The direct stiffness solve (beyond the paper): the stiffness that puts the end effector at a
target."""

from __future__ import annotations

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from .._arm import DEFAULT_MODEL, Arm, as_arm
from .._arrays import Seed, as_option, as_position, as_real, random_generator
from .._bounds import reference_ring, spring_bounds
from .._core import Model
from .._errors import SolverError, invalid, unreachable
from .._results import StiffnessSolution, distance_to_polygon
from ._reach import reachable
from ._shaping import TipStiffnessGoal, shape_stiffness


def solve_stiffness(
    arm: Arm,
    target: ArrayLike,
    k_min: ArrayLike,
    k_max: ArrayLike,
    *,
    tendon_length: Optional[float] = None,
    model: Model = DEFAULT_MODEL,
    reference: Optional[ArrayLike] = None,
    prefer: str = "uniform",
    tol: float = 1e-9,
    stiffness_goal: Optional[TipStiffnessGoal] = None,
    stiffness_weights: Optional[ArrayLike] = None,
    hold: str = "length",
    stiffness_tol: float = 0.01,
    seed: Seed = None,
) -> StiffnessSolution:
    """The stiffness ``(n_segments, n_springs)`` N/mm that puts the end effector exactly at
    ``target`` (mm) in ``model``; or, with ``stiffness_goal``, the one among those whose tip
    stiffness is closest to a goal (which needs exact lengths).

    One segment: at a fixed length the equilibrium ``A xi + B = M(xi) K = 0`` (Eq. 14, 19) is
    linear in ``K``, so this is one QP (clarabel): the ring closest to ``reference`` with
    ``M(xi_target) K = 0`` and ``k_min <= K <= k_max``; the tendon is ``|target|`` (with a
    thick top plate, the length of the chord that puts the plate's face at the target). One
    segment's length is the tendon's in every model, and a free equilibrium is Eq. 14's in
    every model, so the ring is the same in each (checked with :meth:`Arm.forward` in
    ``model``).
    Several segments: a bounded Gauss-Newton iteration on the whole-arm Jacobian from
    ``reference``, choosing the tendon too unless ``tendon_length`` is given; it is a local
    method.

    Args:
        model: the :class:`Model` (keyword-only; default ``Model.exact()``) the tip is placed
            in: re-solve the pose with the same one.
        reference: the stiffness to stay close to; default set by ``prefer``: a uniform ring
            per segment at the middle of its bounds (``"uniform"``), at ``k_min`` (``"soft"``)
            or at ``k_max`` (``"stiff"``).
        tol: the accepted end-effector error, mm, at least 1e-12 (one segment: the QP's ring
            re-solved with :meth:`Arm.forward` must put the tip within it, or ``SolverError``).
        stiffness_goal: a goal for the tip stiffness (:meth:`Arm.tip_stiffness`): a
            symmetric positive definite ``(3, 3)`` matrix in N/mm, or a pair
            ``(directions (k, 3), stiffness (k,) N/mm)`` for the stiffness ``u^T K_tip u``
            along chosen directions only. The solve then picks, among the rings within the
            bounds that hold the target, the one minimising
            ``sum_j w_j ln(u_j^T K_tip u_j / s_j)^2`` (relative errors; a matrix is matched
            along x, y, z and the three diagonals xy, xz, yz, which determine it): SLSQP
            from several rings holding the target, in ``model`` (exact lengths, where the
            tip stiffness exists) with the tendon's length held (``tendon_length``, or the one
            the first solve chooses). A local method; needs SciPy. ``reference`` and
            ``prefer`` are then not used. ``tol`` defaults to 1e-9 mm here too.
        stiffness_weights: ``(k,)`` weights ``w_j >= 0`` of the goal's directions (default
            all 1; six, in the order above, for a matrix).
        hold: ``"length"`` or ``"force"``: the tendon's response in the tip stiffness, as in
            :meth:`Arm.tip_stiffness`.
        stiffness_tol: with a goal, the largest ``|ln(achieved / goal)|`` along a weighted
            direction that counts as met (0.01: within about 1%); the goal is an optimum, so
            an unmet one is ``success=False`` with the residuals and a message, not an error.
        seed: of the random starts (several segments: the perturbed references tried after
            the first; with a goal: the random starting rings): ``None`` (default) draws fresh
            ones, an integer >= 0 or a ``numpy.random.Generator`` makes them reproducible.

    Returns:
        a :class:`StiffnessSolution`.

    Examples:
        >>> import stiffarm
        >>> segment = stiffarm.paper.control_segment()
        >>> solution = stiffarm.solve_stiffness(segment, [0.9, 0.3, 4.5], 0.05, 2.0)
        >>> solution.success, solution.stiffness.shape
        (True, (1, 6))
        >>> pose = segment.forward(solution.stiffness, solution.tendon_length)
        >>> [round(float(v), 9) for v in pose.position]
        [0.9, 0.3, 4.5]

    Raises:
        UnreachableError: (a ``ValueError``) no stiffness within the bounds reaches the target;
            ``.distance`` is the distance to the nearest reachable point where computable.
    """
    as_arm(arm)
    point = as_position("target", target, finite=True)
    # Below 1e-12 mm no position of a millimetre arm is resolved in float64 (it carried a
    # hidden floor, and several segments reported a reachable target unreachable).
    tol = as_real("tol", tol, low=1e-12, unit="mm")
    stiffness_tol = as_real(
        "stiffness_tol", stiffness_tol, low=0.0, low_open=True, unit="(in ln(achieved / goal))"
    )
    as_option("hold", hold)
    rng = random_generator("seed", seed)
    arm._check_model(model, "forward" if stiffness_goal is None else "tip_stiffness")
    low, high = spring_bounds(arm, k_min, k_max)
    ref = reference_ring(arm, low, high, reference, prefer)
    if not np.all(np.isfinite(ref) & (ref > 0)):
        raise invalid("reference", "expected finite stiffnesses > 0 N/mm")
    if tendon_length is not None:
        tendon_length = as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
    if stiffness_goal is not None:
        return StiffnessSolution(
            **shape_stiffness(
                arm,
                point,
                low,
                high,
                stiffness_goal,
                stiffness_weights,
                tendon_length,
                hold,
                tol,
                stiffness_tol,
                model,
                rng,
            )
        )
    if stiffness_weights is not None:
        raise invalid(
            "stiffness_weights", "weights are the stiffness_goal's: pass stiffness_goal too"
        )
    if arm.n_segments == 1:
        return _solve_one_segment(arm, point, low, high, ref, tendon_length, tol, model)
    return _solve_arm(arm, point, low, high, ref, tendon_length, tol, model, rng)


def chord(arm: Arm, point: np.ndarray) -> np.ndarray:
    """One segment: the chord tip (where the springs end) that puts the top plate's outer face
    at ``point``; ``point`` itself for a thin plate."""
    tip = arm._core.chord_for_face(0, point.tolist())
    if tip is None:
        raise unreachable(
            f"target {point.tolist()} mm: no pose of positive length puts the "
            f"{arm.plate_thickness[0]} mm thick top plate's face there"
        )
    return np.array(tip)


def _solve_one_segment(
    arm: Arm,
    face: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    ref: np.ndarray,
    tendon_length: Optional[float],
    tol: float,
    model: Model,
) -> StiffnessSolution:
    point = chord(arm, face)
    d = float(np.hypot(np.hypot(point[0], point[1]), point[2]))  # no underflow near 1e-300
    if tendon_length is not None:
        tendon_length = as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
    if tendon_length is not None and not np.isclose(tendon_length, d, rtol=1e-12):
        raise unreachable(
            f"target at distance {d} mm from the base, but a one-segment tip always lies at "
            f"the tendon length ({tendon_length} mm) from it",
            distance=abs(d - float(tendon_length)),
        )
    if not point[2] > 0:
        raise unreachable(f"target z = {point[2]} mm: a segment's tip stays above its base")
    l0 = float(arm.rest_length[0])
    xi = point[:2]
    if d > l0 and np.hypot(*xi) == 0:
        raise unreachable(
            f"|target| = {d} mm is beyond the rest length {l0} mm: the tendon only pulls, so "
            f"the tip is never further than {l0} mm from the base",
            distance=d - l0,
        )
    if d >= l0 and np.hypot(*xi) > 0:
        raise unreachable(
            f"|target| = {d} mm is not shorter than the rest length {l0} mm: the segment is "
            "straight there and stiffness cannot bend it",
            distance=float(np.hypot(*xi)),
        )
    # Eq. 3: the plates collide beyond |s| = d / (2 R_o) (no bound left past d = 2 R_o).
    plate_radius = float(arm.plate_radius[0])
    most = arm._core.max_inclination_sine(0, d)
    inclination = float(np.arcsin(min(1.0, np.hypot(*xi) / d)))
    if np.hypot(*xi) / d > most * (1 + 1e-12):
        excess = inclination - float(np.arcsin(most))
        raise unreachable(
            f"target {face.tolist()} mm is inclined {np.degrees(inclination):.6g} degrees, "
            f"beyond the plate-collision limit (Eq. 3) of {np.degrees(np.arcsin(most)):.6g} "
            f"degrees at length {d:.6g} mm (plate radius {plate_radius} mm)",
            distance=2.0 * d * float(np.sin(excess / 2.0)) if arm.plate_thickness[0] == 0 else None,
        )
    ring = arm._core.ring_for_tip(
        0,
        tip=xi.tolist(),
        length=d,
        lower=low.tolist(),
        upper=high.tolist(),
        reference=ref.tolist(),
    )
    if ring is None:
        region = reachable(arm, low, high, d)
        chords = np.stack(
            [region.radius * np.cos(region.angles), region.radius * np.sin(region.angles)], axis=1
        )
        raise unreachable(
            f"target {face.tolist()} mm: no stiffness within the bounds holds the tip there "
            f"at tendon length {d} mm",
            distance=distance_to_polygon(xi, chords) if arm.plate_thickness[0] == 0 else None,
        )
    stiffness = np.array(ring).reshape(1, arm.n_springs)
    residual = float(np.linalg.norm(arm.forward(stiffness, d, model=model).position - face))
    if residual > tol:
        raise SolverError(
            f"target {face.tolist()} mm: the ring the QP found puts the tip {residual:.6g} mm "
            f"away (more than tol = {tol} mm); please report this target and bounds"
        )
    return StiffnessSolution(
        stiffness=stiffness,
        tendon_length=d,
        residual=residual,
        iterations=0,
        success=True,
        status="converged",
        message="the ring closest to the reference with its equilibrium there",
    )


def _solve_arm(
    arm: Arm,
    point: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    ref: np.ndarray,
    tendon_length: Optional[float],
    tol: float,
    model: Model,
    rng: np.random.Generator,
) -> StiffnessSolution:
    rest = float(arm.rest_length.sum())
    start = float(np.clip(np.linalg.norm(point), 0.3 * rest, rest))
    limits = (0.05 * rest, rest, start)
    # A local method that can stall (at a kink where a plate limit starts to bind, say): from
    # the reference first, then from a few seeded perturbations of it; the best is kept.
    best = None
    for attempt in range(6):
        start_k = ref if attempt == 0 else np.clip(ref * rng.uniform(0.5, 1.5, ref.size), low, high)
        solved = arm._core.solve_arm_stiffness(
            target=point.tolist(),
            lower=low.tolist(),
            upper=high.tolist(),
            reference=start_k.tolist(),
            tendon_length=None if tendon_length is None else float(tendon_length),
            tendon_low=limits[0],
            tendon_high=limits[1],
            tendon_start=limits[2],
            model=model,
            tol=float(tol),
            max_iterations=200,
        )
        if best is None or solved["residual"] < best["residual"]:
            best = solved
        if solved["residual"] <= tol:
            break
    assert best is not None
    k, tendon = best["stiffness"], best["tendon_length"]
    residual, iterations = best["residual"], best["iterations"]
    if residual > tol:
        raise unreachable(
            f"target {point.tolist()} mm: the bounded Gauss-Newton solve stopped "
            f"{residual:.6g} mm away (a local method: the target may be unreachable with "
            "these bounds, or need another start via `reference`)",
            distance=float(residual),
        )
    return StiffnessSolution(
        stiffness=np.array(k).reshape(arm.n_segments, arm.n_springs),
        tendon_length=float(tendon),
        residual=float(residual),
        iterations=int(iterations),
        success=True,
        status="converged",
        message=f"converged to within tol = {tol} mm",
    )
