"""Position and tip stiffness together: the stiffness an arm can present at one tip
position, and the rings that shape it.

An arm of ``N = n_segments * n_springs`` tunable springs holding its tip at a point keeps
``N - 3`` degrees of freedom; along them the tip stiffness ``K_tip`` (:meth:`Arm.tip_stiffness`)
changes. Both problems here are smooth constrained optimisations over the springs' logarithms
(every ratio weighs the same, and the bounds stay boxes), the tip held at the target by three
equality constraints, with the analytic derivatives of the core (:meth:`Arm.jacobian`,
:meth:`Arm.tip_stiffness_jacobian`), solved by SciPy's SLSQP from several feasible starts.
They are local methods: the best of the starts is reported, not a proven optimum.

The tip stiffness needs exact lengths (Eq. 18's springs in series are not the minimum of an
energy, so they have none); the position is held in the same model, so the two are of one
equilibrium.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from .._arm import DEFAULT_MODEL, Arm, as_arm
from .._arrays import (
    Seed,
    as_count,
    as_float_array,
    as_option,
    as_position,
    as_real,
    random_generator,
    require,
)
from .._core import Model
from .._errors import StiffarmError, invalid, unreachable
from .._results import StiffnessRange

#: The directions a 3x3 goal is matched along: the axes, then the diagonals of each pair. The
#: quadratic form along these six determines a symmetric matrix.
GOAL_DIRECTIONS = (
    np.array(
        [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 0.0],
            [1.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
        ]
    )
    / np.sqrt([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])[:, None]
)

#: SLSQP's iterations per start and its tolerance on a range's objective (a logarithm: 1e-8
#: is a relative change of 1e-8 in the stiffness). On the Table I arm most starts crawl along the
#: bounds with changes near 1e-6 and would not stop at 1e-10 within 100 iterations; the best
#: ring any of them meets is kept (a sweep of 24 ranges: 9 s at 60 and 1e-8, 15 s at 100 and
#: 1e-7, neither narrower).
_MAX_ITERATIONS = 60
_FTOL = 1e-8
#: ... and a goal's (the squared residuals' half sum: 1e-14 is residuals near 1e-7), which
#: converges where a range's crawls, and is worth the iterations: on the Table I arm a 3x3
#: goal's best start meets it to 1e-10 in 82 iterations, and is 1.6e-3 off stopped at 60.
_GOAL_FTOL = 1e-14
_GOAL_ITERATIONS = 200

#: The largest stiffness a goal may ask for, N/mm: the stiffness bounds' own range.
_LARGEST = 1e100

TipStiffnessGoal = Union[ArrayLike, Tuple[ArrayLike, ArrayLike]]


def unit_vectors(name: str, vectors: ArrayLike) -> np.ndarray:
    """Rows of ``vectors`` ``(k, 3)`` (or one ``(3,)``) as unit vectors; ``StiffarmError``
    naming ``name`` for a zero, non-finite or misshapen one. Unit rows are kept as given (a
    goal read back from a controller is then the same), and huge ones do not overflow."""
    array = as_float_array(name, vectors)
    rows = array[None, :] if array.ndim == 1 else array
    if rows.ndim != 2 or rows.shape[1] != 3 or rows.shape[0] == 0:
        raise invalid(name, f"expected unit directions of shape (3,) or (k, 3), got {array.shape}")
    scale = np.abs(rows).max(axis=1, keepdims=True) if np.all(np.isfinite(rows)) else None
    if scale is None or not np.all(scale > 0):
        raise invalid(name, "expected finite, nonzero directions")
    lengths = np.linalg.norm(rows / scale, axis=1, keepdims=True) * scale
    unit = np.abs(lengths - 1.0) <= 1e-14
    return np.where(unit, rows, (rows / scale) / (lengths / scale))


def parse_goal(
    goal: Any,
    weights: Optional[ArrayLike],
    name: str = "stiffness_goal",
    weights_name: str = "stiffness_weights",
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(directions (k, 3) unit, stiffness (k,) N/mm, weights (k,), largest 1)`` of a goal:
    a symmetric positive definite ``(3, 3)`` matrix (matched along :data:`GOAL_DIRECTIONS`)
    or a pair ``(directions (k, 3), stiffness (k,))`` (a tuple or a list). New read-only
    arrays, never views of the caller's."""
    if isinstance(goal, (tuple, list)) and len(goal) == 2:
        directions = unit_vectors(name, goal[0])
        values = as_float_array(name, goal[1]).reshape(-1)
        if values.shape != directions.shape[:1]:
            raise invalid(
                name,
                "expected (directions (k, 3), stiffness (k,)) or a (3, 3) matrix, got "
                f"{directions.shape[0]} directions and shape {np.shape(goal[1])}",
            )
    else:
        matrix = as_float_array(name, goal)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise invalid(
                name,
                f"expected a finite (3, 3) matrix in N/mm or (directions, stiffness), got "
                f"shape {matrix.shape}",
            )
        if np.abs(matrix).max() > _LARGEST:
            raise invalid(name, f"expected entries within {_LARGEST:g} N/mm")
        if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=1e-12 * np.abs(matrix).max()):
            raise invalid(name, "expected a symmetric matrix (a stiffness is)")
        directions = GOAL_DIRECTIONS
        values = np.einsum("jr,rc,jc->j", directions, matrix, directions)
        if np.linalg.eigvalsh(0.5 * (matrix + matrix.T)).min() <= 0:
            raise invalid(name, "expected a positive definite matrix (a stable tip's stiffness)")
    if not (np.all(np.isfinite(values)) and np.all(values > 0) and np.all(values <= _LARGEST)):
        raise invalid(
            name, f"expected stiffnesses > 0 and within {_LARGEST:g} N/mm, got {values.tolist()}"
        )
    if weights is None:
        weight = np.ones(len(values))
    else:
        weight = as_float_array(weights_name, weights).reshape(-1)
        if weight.shape != values.shape or not np.all(np.isfinite(weight) & (weight >= 0)):
            raise invalid(
                weights_name,
                f"expected {len(values)} finite values >= 0 (one per goal direction"
                + (
                    "; a (3, 3) goal is matched along x, y, z, xy, xz, yz"
                    if len(values) == 6
                    else ""
                )
                + f"), got {np.shape(weights)}",
            )
        if not weight.max() > 0:
            raise invalid(weights_name, "expected at least one weight > 0")
        # Only their ratios matter; the largest 1 keeps the objective from overflowing.
        weight = weight / weight.max()
    # New arrays, read-only: a controller keeps them, and never a view of the caller's.
    goal = tuple(np.array(part) for part in (directions, values, weight))
    for part in goal:
        part.flags.writeable = False
    return goal


class _Infeasible(Exception):
    """The model has no stable pose, or no tip stiffness, at a ring the optimiser tried."""


class _Equilibrium:
    """The tip position and stiffness of one ring with their derivatives in every spring
    (flattened, ``N``), in ``model`` with the tendon's length held."""

    def __init__(self, arm: Arm, ring: np.ndarray, tendon: float, hold: str, model: Model) -> None:
        shaped = ring.reshape(arm.n_segments, arm.n_springs)
        try:
            # One core call, one equilibrium: SLSQP evaluates this a thousand times a range.
            tip = arm._evaluate("tip_stiffness_jacobian", shaped, tendon, model, hold=hold)
        except StiffarmError as error:
            raise _Infeasible(str(error)) from error
        self.tip = tip["tip_stiffness"]
        self.tip_by_stiffness = tip["tip_stiffness_jacobian"].reshape(3, 3, -1)
        self.position = tip["position"]
        self.position_by_stiffness = tip["position_by_stiffness"].reshape(3, -1)

    def along(self, directions: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``u^T K u`` (N/mm) per direction and its derivative in every spring."""
        values = np.einsum("jr,rc,jc->j", directions, self.tip, directions)
        slopes = np.einsum("jr,rcw,jc->jw", directions, self.tip_by_stiffness, directions)
        return values, slopes


class _Problem:
    """The tip held at ``target`` by a ring within the bounds; evaluations cached by ring."""

    def __init__(
        self, arm: Arm, target: np.ndarray, tendon: float, hold: str, model: Model
    ) -> None:
        self.arm, self.target, self.tendon, self.hold = arm, target, tendon, hold
        self.model = model
        self._cache: Dict[bytes, _Equilibrium] = {}

    def at(self, log_ring: np.ndarray) -> _Equilibrium:
        key = np.asarray(log_ring, float).tobytes()
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = _Equilibrium(
                self.arm, np.exp(log_ring), self.tendon, self.hold, self.model
            )
        return self._cache[key]

    def constraint(self, log_ring: np.ndarray) -> np.ndarray:
        return self.at(log_ring).position - self.target

    def constraint_jacobian(self, log_ring: np.ndarray) -> np.ndarray:
        return self.at(log_ring).position_by_stiffness * np.exp(log_ring)


#: ``objective(equilibrium) -> (value, gradient in every spring)``.
Objective = Callable[[_Equilibrium], Tuple[float, np.ndarray]]


def _optimise(
    problem: _Problem,
    objective: Objective,
    starts: Sequence[np.ndarray],
    low: np.ndarray,
    high: np.ndarray,
    tol: float,
    stop: Tuple[float, int] = (_FTOL, _MAX_ITERATIONS),
) -> Tuple[Optional[np.ndarray], int, int]:
    """The best ring holding the target that SLSQP meets from ``starts`` (rings holding it):
    ``(ring or None, iterations of the start that found it, starts that finished)``."""
    minimize = require("scipy.optimize", "fit", "stiffness shaping").minimize  # type: ignore[attr-defined]

    # The best ring seen that holds the target within tol, over every start: SLSQP's iterates
    # are not feasible, and one stopped by its iteration limit may end far from the
    # constraint; each start is itself feasible, so a start always leaves a candidate.
    best: List[Any] = [np.inf, None, 0]
    iterations: List[int] = []  # per start, SLSQP's

    def consider(f: float, log_ring: np.ndarray) -> None:
        at = problem.at(log_ring)
        if f < best[0] and np.linalg.norm(at.position - problem.target) <= tol:
            best[:] = [f, np.exp(log_ring), len(iterations)]

    def value(log_ring: np.ndarray) -> Tuple[float, np.ndarray]:
        log_ring = np.clip(log_ring, lower, upper)
        f, gradient = objective(problem.at(log_ring))
        consider(f, log_ring)
        return f, gradient * np.exp(log_ring)

    lower, upper = np.log(low), np.log(high)
    constraints = [{"type": "eq", "fun": problem.constraint, "jac": problem.constraint_jacobian}]
    finished = 0
    for start in starts:
        try:
            result = minimize(
                value,
                np.log(start),
                jac=True,
                method="SLSQP",
                bounds=list(zip(lower, upper)),
                constraints=constraints,
                options={"maxiter": stop[1], "ftol": stop[0]},
            )
            ring = _hold_target(problem, np.exp(np.clip(result.x, lower, upper)), low, high, tol)
            if ring is not None:
                consider(objective(problem.at(np.log(ring)))[0], np.log(ring))
            iterations.append(int(result.nit))
        except _Infeasible:
            iterations.append(0)
            continue
        finished += 1
    return best[1], iterations[best[2]] if best[1] is not None else 0, finished


def _hold_target(
    problem: _Problem, ring: np.ndarray, low: np.ndarray, high: np.ndarray, tol: float
) -> Optional[np.ndarray]:
    """``ring`` if it holds the target within ``tol`` mm, else the ring the core's bounded
    Gauss-Newton solve reaches from it (SLSQP meets its equalities only to its own
    tolerance), or None if that fails."""
    if np.linalg.norm(problem.at(np.log(ring)).position - problem.target) <= tol:
        return ring
    polished = _exact_solve(
        problem.arm, problem.target, low, high, ring, problem.tendon, tol, problem.model
    )
    return None if polished is None else polished[0]


def _exact_solve(
    arm: Arm,
    target: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    reference: np.ndarray,
    tendon: Optional[float],
    tol: float,
    model: Model,
) -> Optional[Tuple[np.ndarray, float]]:
    """``(ring, tendon)`` holding the tip at ``target`` in ``model``, from ``reference``
    (the tendon chosen too where ``tendon`` is None), or None."""
    rest = float(arm.rest_length.sum())
    start = float(np.clip(np.linalg.norm(target), 0.3 * rest, rest))
    solved = arm._core.solve_arm_stiffness(
        target=target.tolist(),
        lower=low.tolist(),
        upper=high.tolist(),
        reference=np.clip(reference, low, high).tolist(),
        tendon_length=tendon,
        tendon_low=0.05 * rest,
        tendon_high=rest,
        tendon_start=start,
        model=model,
        tol=float(tol),
        max_iterations=200,
    )
    if not solved["residual"] <= tol:
        return None
    return np.array(solved["stiffness"]), float(solved["tendon_length"])


def _starts(
    arm: Arm,
    target: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    tendon: Optional[float],
    count: int,
    rng: np.random.Generator,
    tol: float,
    model: Model,
    initial: Sequence[np.ndarray] = (),
) -> Tuple[List[np.ndarray], float]:
    """Up to ``count`` different rings holding the target, and the tendon length (``tendon``,
    or the one the first solve chose): from the ``initial`` rings, a uniform ring at the
    middle of the bounds, then log-uniform random rings."""
    tries = len(initial) + 1 + 3 * count

    def references():
        yield from initial
        yield np.sqrt(low * high)
        for _ in range(3 * count):
            yield np.exp(rng.uniform(np.log(low), np.log(high)))

    rings: List[np.ndarray] = []
    for reference in references():
        solved = _exact_solve(arm, target, low, high, reference, tendon, tol, model)
        if solved is None:
            continue
        if tendon is None:
            tendon = solved[1]
        rings.append(solved[0])
        if len(rings) == count:
            break
    if not rings or tendon is None:
        raise unreachable(
            f"target {target.tolist()} mm: no stiffness within the bounds holds the tip there "
            f"in {model!r} (tried {tries} starting rings)"
        )
    return rings, tendon


def _has_tip_stiffness(arm: Arm, ring: np.ndarray, tendon: float, hold: str, model: Model) -> None:
    """Raise the core's own error where the first ring holding the target has no tip
    stiffness (a taut segment with ``hold="length"`` rigid along its axis, say)."""
    shaped = ring.reshape(arm.n_segments, arm.n_springs)
    arm.tip_stiffness(shaped, tendon, model=model, hold=hold)


def _checked(arm: Any, target: ArrayLike, tol: Any, hold: Any) -> np.ndarray:
    as_arm(arm)
    point = as_position("target", target, finite=True)
    as_real("tol", tol, low=0.0, low_open=True, unit="mm")
    as_option("hold", hold)
    return point


#: ``n_starts`` above this is no search but a hang.
_MOST_STARTS = 1000


def _initial_rings(initial: Optional[ArrayLike], size: int) -> List[np.ndarray]:
    """The ``initial`` rings as flat arrays: one ring ``(n_segments, n_springs)`` or several
    ``(k, n_segments, n_springs)`` (a list of rings too)."""
    if initial is None:
        return []
    array = as_float_array("initial", initial)
    if array.size == 0 or array.size % size or not np.all(np.isfinite(array) & (array > 0)):
        raise invalid(
            "initial",
            f"expected rings of {size} finite stiffnesses > 0 N/mm each ((n_segments, "
            f"n_springs) or (k, n_segments, n_springs)), got shape {array.shape}",
        )
    return list(array.reshape(-1, size))


def _linear_springs(arm: Arm, what: str) -> None:
    """Linear springs only so far: the core's solve that puts rings on the target is built for
    them."""
    if arm.spring_law is not None:  # None: every spring linear
        raise invalid(
            "spring_law",
            f"{what} is built for linear springs so far (the solve that puts starting rings on "
            "the target needs them); tip_stiffness and tip_stiffness_jacobian take any law",
        )


def stiffness_range(
    arm: Arm,
    target: ArrayLike,
    k_min: ArrayLike,
    k_max: ArrayLike,
    direction: ArrayLike,
    *,
    tendon_length: Optional[float] = None,
    model: Model = DEFAULT_MODEL,
    hold: str = "length",
    n_starts: int = 6,
    seed: Seed = None,
    tol: float = 1e-6,
    initial: Optional[Sequence[ArrayLike]] = None,
) -> StiffnessRange:
    """The least and greatest tip stiffness ``u^T K_tip u`` along ``direction`` over every ring
    within the bounds that holds the end effector at ``target``.

    The springs' ``N - 3`` spare degrees of freedom at a fixed tip (``N`` springs) move
    ``K_tip``; this searches them. Each end is a local optimisation (SLSQP over the springs'
    logarithms, the tip held by three equality constraints, with the analytic derivatives of
    :meth:`Arm.jacobian` and :meth:`Arm.tip_stiffness_jacobian`) from ``n_starts`` different
    rings that hold the target; the best is kept, and each ring returned is re-solved to hold
    the tip within ``tol``. It is a local method: another start could find a wider range,
    and ``factor`` is a lower bound on the true one. In ``model`` (exact lengths: the tip
    stiffness needs them), the tendon's length held at ``tendon_length`` (the position and the
    stiffness are then of one equilibrium).
    Needs SciPy (``pip install 'stiffarm[fit]'``).

    Args:
        arm: the :class:`Arm`.
        target: the tip position, ``(3,)`` mm.
        k_min: the lower stiffness bounds, N/mm, a scalar or broadcastable to
            ``(n_segments, n_springs)``.
        k_max: the upper stiffness bounds, N/mm, likewise.
        direction: ``(3,)``, any length (normalised).
        tendon_length: mm; default: the tendon the first solve for the target chooses.
        model: the :class:`Model` (keyword-only; default ``Model.exact()``); it needs exact
            lengths, its ``collisions`` ``"exact"`` or ``"none"``.
        hold: ``"length"`` or ``"force"``, as in :meth:`Arm.tip_stiffness` (one taut segment
            with its length held is rigid along its axis: use ``"force"`` there).
        n_starts: how many feasible starting rings (a uniform ring at the middle of the bounds,
            then random ones), ``>= 1``.
        seed: of the random starting rings: ``None`` (default) draws fresh ones, an integer
            or a ``numpy.random.Generator`` makes them reproducible.
        tol: the tip's largest distance from the target, mm.
        initial: rings ``(n_segments, n_springs)`` N/mm to start from besides (first), each
            moved to hold the target: the ends of a neighbouring direction's range, say, for
            a sweep over directions that follows one family of optima (``n_starts`` may then
            be 0).

    Returns:
        a :class:`StiffnessRange`.

    Raises:
        UnreachableError: no ring within the bounds holds the tip at ``target``.
    """
    from .._bounds import spring_bounds

    _linear_springs(arm, "stiffness_range")
    point = _checked(arm, target, tol, hold)
    u = as_float_array("direction", direction)
    if u.shape != (3,):
        raise invalid("direction", f"expected a finite nonzero (3,) vector, got shape {u.shape}")
    try:
        u = unit_vectors("direction", u)[0]
    except StiffarmError:
        raise invalid("direction", f"expected a finite nonzero (3,) vector, got {u!r}") from None
    low, high = spring_bounds(arm, k_min, k_max)
    given = _initial_rings(initial, low.size)
    count = as_count("n_starts", n_starts, 0 if given else 1)
    if count > _MOST_STARTS:
        raise invalid("n_starts", f"got {count}, allowed: at most {_MOST_STARTS}")
    count += len(given)
    if tendon_length is not None:
        tendon_length = as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
    arm._check_model(model, "tip_stiffness")
    rings, tendon = _starts(
        arm,
        point,
        low,
        high,
        tendon_length,
        count,
        random_generator("seed", seed),
        tol,
        model,
        given,
    )
    problem = _Problem(arm, point, tendon, hold, model)
    _has_tip_stiffness(arm, rings[0], tendon, hold, model)
    ends = []
    finished = []
    for sign in (1.0, -1.0):

        def objective(at: _Equilibrium, sign: float = sign) -> Tuple[float, np.ndarray]:
            values, slopes = at.along(u[None, :])
            return sign * float(np.log(values[0])), sign * slopes[0] / values[0]

        ring, _, done = _optimise(problem, objective, rings, low, high, tol)
        if ring is None:
            raise unreachable(
                f"target {point.tolist()} mm: the optimiser found no stable ring holding it "
                "with a tip stiffness"
            )
        ends.append(ring)
        finished.append(done)
    at = [problem.at(np.log(ring)) for ring in ends]
    values = [float(u @ e.tip @ u) for e in at]
    shape = (arm.n_segments, arm.n_springs)
    return StiffnessRange(
        direction=u,
        least=values[0],
        greatest=values[1],
        factor=values[1] / values[0],
        least_stiffness=ends[0].reshape(shape),
        greatest_stiffness=ends[1].reshape(shape),
        least_tip_stiffness=at[0].tip,
        greatest_tip_stiffness=at[1].tip,
        tendon_length=tendon,
        residual=np.array([np.linalg.norm(e.position - point) for e in at]),
        n_starts=min(finished),
        message=(
            f"local optima of u^T K_tip u from {min(finished)} starting rings (SLSQP, "
            f"{model!r}, tendon {tendon:.6g} mm held, hold={hold!r}): a lower bound on the "
            "range"
        ),
    )


def shape_stiffness(
    arm: Arm,
    target: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    goal: Any,
    weights: Optional[ArrayLike],
    tendon_length: Optional[float],
    hold: str,
    tol: float,
    stiffness_tol: float,
    model: Model,
    rng: np.random.Generator,
    starts: int = 4,
) -> Dict[str, Any]:
    """:func:`solve_stiffness` with a tip-stiffness goal: the ring holding ``target`` whose
    stiffness along the goal's directions is closest to it,
    ``min sum_j w_j ln(u_j^T K_tip u_j / s_j)^2``. The fields of a ``StiffnessSolution``:
    ``success`` only where the tip is within ``tol`` mm and every weighted direction's
    ``|ln(achieved / goal)|`` within ``stiffness_tol``."""
    _linear_springs(arm, "solve_stiffness with a tip_stiffness goal")
    directions, values, weight = parse_goal(goal, weights)
    as_option("hold", hold)
    arm._check_model(model, "tip_stiffness")
    rings, tendon = _starts(arm, target, low, high, tendon_length, starts, rng, tol, model)
    problem = _Problem(arm, target, tendon, hold, model)
    _has_tip_stiffness(arm, rings[0], tendon, hold, model)

    def objective(at: _Equilibrium) -> Tuple[float, np.ndarray]:
        achieved, slopes = at.along(directions)
        residual = np.log(achieved / values)
        gradient = (weight * residual / achieved) @ slopes
        return 0.5 * float(weight @ residual**2), gradient

    stop = (_GOAL_FTOL, _GOAL_ITERATIONS)
    ring, iterations, done = _optimise(problem, objective, rings, low, high, tol, stop)
    if ring is None:
        raise unreachable(
            f"target {target.tolist()} mm: the optimiser found no stable ring holding it with "
            "a tip stiffness"
        )
    at = problem.at(np.log(ring))
    achieved = at.along(directions)[0]
    residuals = np.log(achieved / values)
    distance = float(np.linalg.norm(at.position - target))
    worst = float(np.max(np.abs(residuals[weight > 0]), initial=0.0))
    found = (
        f"the ring holding the target whose tip stiffness is closest to the goal (a local "
        f"optimum from {done} starting rings, SLSQP, {model!r}, tendon held)"
    )
    if distance > tol:
        message = f"{found}; but its tip is {distance:.3g} mm from the target (tol = {tol} mm)"
    elif worst > stiffness_tol:
        message = (
            f"{found}; the goal is not met: the stiffness is off by up to {worst:.3g} in "
            f"ln(achieved / goal) (a factor {np.exp(worst):.4g}; stiffness_tol = "
            f"{stiffness_tol}): the goal may lie beyond what the bounds allow at this target "
            "(see stiffness_range)"
        )
    else:
        message = found
    return dict(
        stiffness=ring.reshape(arm.n_segments, arm.n_springs),
        tendon_length=tendon,
        residual=distance,
        iterations=iterations,
        success=distance <= tol and worst <= stiffness_tol,
        status=(
            "position_not_met"
            if distance > tol
            else "goal_not_met"
            if worst > stiffness_tol
            else "converged"
        ),
        message=message,
        tip_stiffness=at.tip,
        stiffness_residuals=residuals,
    )
