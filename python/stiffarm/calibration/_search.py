"""The calibration's search: the whitened residuals and Jacobian folded in pieces, SciPy's
trust-region reflective method on the folded normal equations, and the multistart that
screens starts in the paper's closed form."""

from __future__ import annotations

import collections
import contextlib
from dataclasses import dataclass
from typing import (
    Any,
    Callable,
    Deque,
    Iterable,
    Iterator,
    List,
    Optional,
    Tuple,
)

import numpy as np

from .. import _progress
from .._arm import Arm
from .._arrays import require
from .._core import Model
from .._errors import SolverError, StiffarmError
from . import _basins as basins_module
from ._inputs import _PIECE, _guess_registration
from ._measurements import Measurements
from ._problem import PENALTY, FitProblem
from ._trf import TOLERANCE, robust, strictly_feasible, trf
from ._uncertainty import PULL, fold

#: Several starts: each runs to this relative cost tolerance (or this many evaluations), and
#: the best ``_FINISHED`` go on to convergence.
_SCREEN = 1e-4
_SCREEN_EVALUATIONS = 60
_FINISHED = 2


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
    factor = fold(factor, problem.prior_rows(theta, True)[1])  # the priors are measurements too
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


#: Rows appended to a fit's cost outside the loss, ``constraint(x, jacobian) -> (rows,
#: their Jacobian)`` (a profile's penalty), or None.
Constraint = Optional[Callable[[np.ndarray, bool], Tuple[np.ndarray, Optional[np.ndarray]]]]


def _objective(
    problem: FitProblem,
    reference: np.ndarray,
    options: dict,
    constraint: Constraint = None,
) -> Tuple[
    Callable[[np.ndarray], Tuple[float, np.ndarray, np.ndarray]],
    Callable[[np.ndarray], Optional[float]],
]:
    """The fit's cost with the pull towards ``reference`` (and the priors' and
    ``constraint``'s rows), as ``linearise(x)`` (the cost, ``R`` and ``z`` of the folded
    ``[J | r]``) and ``evaluate(x)`` (a trial's cost, None where a residual is not finite)."""
    constraint = problem.with_priors(constraint)
    pull = PULL / problem.vector("scale")
    loss = options.get("loss", "linear")
    f_scale = float(options.get("f_scale", 1.0))
    n = reference.size

    def pulled(x: np.ndarray, jacobian: bool) -> Tuple[float, np.ndarray, Optional[np.ndarray]]:
        total, f, rows = robust(
            loss, pull * (x - reference), np.diag(pull) if jacobian else None, f_scale
        )
        if constraint is None:
            return total, f, rows
        extra, extra_rows = constraint(x, jacobian)
        joined = None if rows is None or extra_rows is None else np.vstack([rows, extra_rows])
        return total + float(extra @ extra), np.concatenate([f, extra]), joined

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

    return linearise, evaluate


def _solve(
    problem: FitProblem,
    start: np.ndarray,
    reference: np.ndarray,
    options: dict,
    constraint: Constraint = None,
) -> Any:
    """The weighted least-squares fit from ``start``, with the pull towards ``reference``:
    ``least_squares``' trust-region reflective method (``trf``, the exact trust-region
    solver) with the same options, bounds, ``x_scale``, losses, tolerances and result, but
    on the folded normal equations: each point's residuals and Jacobian are evaluated piece
    by piece and kept only as the triangular factor ``R`` of ``[J | r]`` (``m + 1`` square:
    ``J^T J = R^T R``, ``J^T r = R^T z``) and the cost, so that no matrix of rows x
    parameters exists (SciPy kept four, 127 MiB at 50,000 samples). ``constraint(x, jacobian)``
    gives rows appended to the pull's, outside the loss (a profile's penalty), after the
    priors' (:meth:`FitProblem.prior_rows`)."""
    optimize: Any = require("scipy.optimize", "fit", "calibrate")
    linearise, evaluate = _objective(problem, reference, options, constraint)
    lower, upper = problem.vector("lower"), problem.vector("upper")
    n = start.size
    with _one_blas_thread():
        result = trf(
            linearise,
            evaluate,
            np.clip(start, lower, upper),
            lower,
            upper,
            problem.vector("scale"),
            problem.size() + n,
            float(options.get("ftol", TOLERANCE)),
            float(options.get("xtol", TOLERANCE)),
            float(options.get("gtol", TOLERANCE)),
            options.get("max_nfev") or 100 * n,
        )
    return optimize.OptimizeResult(**result)


#: The valley walk (:func:`_walk`) stops where a step lowers the cost by less than this, and
#: after this many evaluations.
_WALK_GAIN = 1e-3
_WALK_EVALUATIONS = 400


def _along(
    evaluate: Callable[[np.ndarray], Optional[float]],
    bounds: Tuple[np.ndarray, np.ndarray],
    x: np.ndarray,
    cost: float,
    direction: np.ndarray,
    lengths: Iterable[float],
    left: int,
) -> Tuple[float, np.ndarray, float, int]:
    """The lowest cost at ``x + t direction`` over ``lengths`` in turn, stopping at the first
    that is worse than one found before or after ``left`` evaluations: its cost, point and
    ``t`` (``t = 0`` where none is lower than ``cost``), and the evaluations spent."""
    best, spent = (cost, x, 0.0), 0
    for t in lengths:
        if spent >= left:
            break
        trial = strictly_feasible(x + t * direction, *bounds, 0.0)
        value = evaluate(trial)
        spent += 1
        if value is not None and value < best[0]:
            best = (value, trial, t)
        elif best[2] > 0:
            break  # past the best length
    return best[0], best[1], best[2], spent


def _walk(
    problem: FitProblem,
    trial: Any,
    reference: np.ndarray,
    options: dict,
    constraint: Constraint = None,
) -> Any:
    """``trial`` carried on along the Gauss-Newton step, shortened by a line search, and then
    along the line through the point two steps back (parallel tangents: the steps zig-zag
    across a narrow valley, their sum follows it), while that lowers the cost. Where the data
    barely fix some directions (a ring's spring pattern beyond its bending vector and axial
    stiffness, seen only through a law's few percent) the cost has a long curved valley along
    which the trust region's steps shrink until a tolerance stops them: on a lab take's seed
    3, 5 above the optimum a tolerance of 1e-15 reached after 2,900 evaluations. The step is
    bounded (a bounded linear least squares on ``R``); the walk's evaluations count in
    ``nfev``. ``constraint`` as :func:`_solve`'s (a profile's penalty)."""
    optimize: Any = require("scipy.optimize", "fit", "calibrate")
    linearise, evaluate = _objective(problem, reference, options, constraint)
    bounds = (problem.vector("lower"), problem.vector("upper"))
    movable = bounds[1] > bounds[0]
    budget = options.get("max_nfev")
    limit = _WALK_EVALUATIONS
    if budget is not None:
        limit = min(limit, int(budget) - int(trial.nfev))
    x, cost, spent, length = np.asarray(trial.x, dtype=float), float(trial.cost), 0, 1.0
    behind: Deque[np.ndarray] = collections.deque([x], maxlen=3)  # the last three points
    with _one_blas_thread():
        while spent + 2 <= limit:
            _, r, z = linearise(x)
            spent += 1
            step = np.zeros_like(x)
            room = (bounds[0][movable] - x[movable], bounds[1][movable] - x[movable])
            step[movable] = optimize.lsq_linear(r[:, movable], -z, bounds=room, method="bvls").x
            if not 0.5 * float(z @ z - np.sum((r @ step + z) ** 2)) > _WALK_GAIN:
                break
            halving = (min(1.0, 2.0 * length) * 0.5**k for k in range(14))
            value, x_new, length, used = _along(
                evaluate, bounds, x, cost, step, halving, limit - spent
            )
            spent += used
            if length == 0.0:
                break
            behind.append(x_new)
            if len(behind) == 3:
                doubling = (2.0**k for k in range(6))
                value, x_far, t, used = _along(
                    evaluate, bounds, x_new, value, x_new - behind[0], doubling, limit - spent
                )
                spent += used
                if t > 0:
                    behind[-1] = x_new = x_far
            gain, x, cost = cost - value, x_new, value
            if gain < _WALK_GAIN:
                break
    if spent:
        trial.x, trial.cost = x, cost
        trial.nfev = int(trial.nfev) + spent
    return trial


def _search(
    problem: FitProblem,
    n_starts: int,
    rng: np.random.Generator,
    guess: bool,
    options: dict,
    low: np.ndarray,
    high: np.ndarray,
    bar: _progress.Bar,
) -> Tuple[Any, Tuple[np.ndarray, np.ndarray], List[Found]]:
    """The best of several local fits, and every distinct basin they found. A several-segment
    sweep has local minima (a ring bent the wrong way, found from about a third of random
    starts on a three-segment arm), so every start is first fitted loosely, in the paper's
    closed form where the model has no loads and linear springs (about 30x cheaper than the
    exact modes at the plate limit, and about as close to the data). With several settings
    each setting's rings are then searched on their own, the shared parameters held
    (:mod:`._basins`), and the best rings of every setting assembled into one more start.
    The best ``_FINISHED`` starts, the assembly and its alternatives (another basin of one
    setting that screened about as well) converge there; the distinct basins among them
    are finished in the model asked for."""
    first = {name: block.value.copy() for name, block in problem.blocks.items()}
    final = problem.model
    screen = _screening(problem)
    # Screened in the model asked for (a law, loads): its evaluations are the costly ones.
    in_model = screen == final
    loose = dict(options, ftol=_SCREEN, max_nfev=_SCREEN_EVALUATIONS)
    candidates: List[_Candidate] = []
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
            with _thinned(problem, in_model):
                trial = _solve(problem, start, start, loose)
            x, cost = trial.x, float(trial.cost)
        candidates.append(
            _Candidate(
                cost, attempt, x, start, (problem.registration0.copy(), problem.marker0.copy())
            )
        )
        bar.update()
    candidates.sort(key=lambda item: (item.cost, item.attempt))
    chosen = candidates[:_FINISHED]
    if _by_setting_search(problem, n_starts):
        # Rounds: each setting's rings searched with the shared parameters of the best start
        # so far, assembled and fitted together, which moves the shared parameters; again
        # while that lowers the cost by more than the ambiguity threshold (a start with one
        # setting in a wrong basin holds frames that are off for every setting).
        best = candidates[0]
        for _ in range(_ROUNDS):
            with _thinned(problem, in_model) as every:
                assembled = _assemble(problem, best, rng, n_starts, loose, (low, high), bar, every)
            chosen = chosen + assembled
            gain = 2.0 * (best.cost - assembled[0].cost) * every
            if assembled[0].cost < best.cost:
                best = assembled[0]
            if gain <= basins_module.ambiguity_threshold():
                break
    # Where the starts were screened in the model asked for (a law, loads), every chosen start
    # to a medium tolerance, then those near the best to convergence: a start far from the
    # best in cost is another basin whatever its last digits, and the converging crawl
    # (hundreds of evaluations at the plate limit) was most of a lab take's search.
    budget = options.get("max_nfev")
    medium = dict(options)
    if in_model:
        medium.update(ftol=_MEDIUM, xtol=_MEDIUM)
        medium["max_nfev"] = min(_MEDIUM_EVALUATIONS, budget or _MEDIUM_EVALUATIONS)
    finished: List[Tuple[_Candidate, Any]] = []
    for candidate in chosen:
        problem.registration0, problem.marker0 = candidate.state
        trial = _solve(problem, candidate.x, candidate.start, medium)
        finished.append((candidate, trial))
        bar.update()
    for k in _near_best([float(trial.cost) for _, trial in finished]) if in_model else []:
        candidate, trial = finished[k]
        left = None if budget is None else int(budget) - int(trial.nfev)
        if left is not None and left < 1:
            continue  # the evaluations asked for are spent: the fit stays where it stopped
        problem.registration0, problem.marker0 = candidate.state
        converged = _solve(problem, trial.x, candidate.start, dict(options, max_nfev=left))
        converged.nfev = int(converged.nfev) + int(trial.nfev)
        finished[k] = (candidate, converged)
        bar.update()
    basins = _distinct(problem, finished)
    if screen != final:
        # From the closed form's optimum the exact model is a few steps away (crawling
        # along a sloppy valley there would cost 30x as much per step): each distinct basin
        # that screened near the best is finished there.
        problem.model = final
        kept = [basins[k] for k in _near_best([b.cost for b in basins])]
        for found in kept:
            problem.registration0, problem.marker0 = found.state
            trial = _solve(problem, found.trial.x, found.start, options)
            found.trial, found.cost = trial, float(trial.cost)
            bar.update()
        for found in kept:
            problem.registration0, problem.marker0 = found.state
            found.residuals, _ = _evaluate(problem, found.trial.x)
        groups = basins_module.cluster([b.residuals for b in kept], [b.cost for b in kept])
        for group in groups:
            kept[group[0]].starts = sum(kept[i].starts for i in group)
        basins = [kept[group[0]] for group in groups]
    problem.model = final
    best = basins[0]
    problem.registration0, problem.marker0 = best.state
    best.trial, best.start = _polish(problem, best.trial, options, screen)
    best.state = (problem.registration0.copy(), problem.marker0.copy())
    best.cost = float(best.trial.cost)
    # The other basins near the best walked alike, so that their costs compare with the
    # walked best's (the ambiguity test reads the difference); one may end below it.
    for found in [basins[k] for k in _near_best([b.cost for b in basins]) if k != 0]:
        problem.registration0, problem.marker0 = found.state
        found.trial = _walk(problem, found.trial, found.start, options)
        found.cost = float(found.trial.cost)
    basins.sort(key=lambda found: found.cost)
    best = basins[0]
    problem.registration0, problem.marker0 = best.state
    _count_starts(problem, basins, [c for c in candidates if c not in chosen])
    return best.trial, best.state, basins


#: The best fit is restarted while a restart lowers its cost by more than this (relative),
#: at most ``_RESTARTS`` times.
_RESTART_GAIN = 1e-7
_RESTARTS = 3


def _polish(
    problem: FitProblem, trial: Any, options: dict, screen: Model
) -> Tuple[Any, np.ndarray]:
    """``trial`` restarted from where it stopped, the rotations re-referenced there, the pull
    centred there and a fresh trust region (through the screening model's optimum first,
    where it is another), while that lowers the cost; and the last start. In a curved
    valley (the ring patterns a law barely fixes) a fit's steps shrink until a tolerance
    stops it short (a lab take of four settings stopped 7 above a restart's optimum in twice
    the cost, more than a parameter's worth); then the valley walk (:func:`_walk`)."""
    final, start = problem.model, trial.x
    for _ in range(_RESTARTS):
        problem.set(trial.x)
        start = trial.x = problem.theta()  # the same point, its rotations now 0
        point = start
        if screen != final:
            problem.model = screen
            point = _solve(problem, start, start, options).x
            problem.model = final
        again = _solve(problem, point, start, options)
        gain = float(trial.cost) - float(again.cost)
        if gain <= 0:
            break
        again.nfev = int(again.nfev) + int(trial.nfev)
        trial = again
        if gain <= _RESTART_GAIN * abs(float(trial.cost)):
            break
    problem.model = final
    return _walk(problem, trial, start, options), start


#: Where the starts are screened in the model asked for (a law, loads), the screening fits
#: (the loose ones of the starts and of the per-setting search) see at most this many samples
#: per setting, every k-th: a sweep's basins are the shape of its cost, not its noise, and a
#: sweep of 150 samples screened on 50 costs a third. (In the closed form, 30x cheaper,
#: the whole data cost little; thinned there, the tests' linear take ended in another basin
#: on a seed where the whole data found the best: 30 above at 80 samples, and 110 above at
#: 64 with the medium pass too, where either alone found the best.)
_SCREEN_SAMPLES = 64


@contextlib.contextmanager
def _thinned(problem: FitProblem, thin: bool = True) -> Iterator[int]:
    """``problem``'s settings thinned to every k-th sample, at most ``_SCREEN_SAMPLES`` per
    setting, while the block runs (where ``thin``); yields k (1: nothing thinned)."""
    saved = problem.settings
    every = -(-max(len(data) for data in saved) // _SCREEN_SAMPLES) if thin else 1
    if every > 1:
        problem.settings = [data._rows(slice(None, None, every)) for data in saved]
    try:
        yield every
    finally:
        problem.settings = saved


#: Each setting's rings: ``n_starts`` starts, then more until its best basin was reached
#: ``_HITS`` times, ``_SETTING_STARTS * n_starts`` at the most. (A hard setting of a lab take,
#: three segments at the plate limit, had ten basins among 32 starts, its best reached from
#: one start in six.)
_SETTING_STARTS = 2
_HITS = 4

#: At most this many rounds of the per-setting search.
_ROUNDS = 3

#: At most this many basins are finished in the model asked for (after the screening model),
#: and converged after the medium tolerance's fits.
_BASINS = 4
#: The chosen starts' first fits: this relative tolerance, at most this many evaluations.
_MEDIUM = 1e-6
_MEDIUM_EVALUATIONS = 40


@dataclass
class _Candidate:
    """A screened start: its loose cost, its number, where it ended and began, and the
    reference rotations its parameters turn from."""

    cost: float
    attempt: int
    x: np.ndarray
    start: np.ndarray
    state: Tuple[np.ndarray, np.ndarray]


@dataclass
class Found:
    """A distinct basin the search finished in: its fit, start and reference rotations, its
    whitened residuals (for telling basins apart), and how many screened starts were near."""

    cost: float
    trial: Any
    start: np.ndarray
    state: Tuple[np.ndarray, np.ndarray]
    residuals: np.ndarray
    starts: int = 0


def _by_setting_search(problem: FitProblem, n_starts: int) -> bool:
    """Whether the settings' rings are searched one setting at a time: several settings,
    their rings free, several starts."""
    return n_starts > 1 and len(problem.settings) > 1 and "stiffness" in problem.free


def search_steps(problem: FitProblem, n_starts: int) -> int:
    """How many steps :func:`_search` reports to the progress bar (its most)."""
    steps = n_starts + min(_FINISHED, n_starts) + _BASINS
    if _by_setting_search(problem, n_starts):
        settings = len(problem.settings)
        steps += _ROUNDS * (settings * _SETTING_STARTS * n_starts + 2 * (1 + settings))
    if _screening(problem) != problem.model:
        steps += _BASINS
    return steps


def _assemble(
    problem: FitProblem,
    best: _Candidate,
    rng: np.random.Generator,
    n_starts: int,
    loose: dict,
    bounds: Tuple[np.ndarray, np.ndarray],
    bar: _progress.Bar,
    every: int,
) -> List[_Candidate]:
    """From the best screened start, each setting's rings searched alone (``n_starts``
    starts: its current rings and random ones, the shared parameters held), the best of every
    setting assembled into one start, and one alternative per setting where another of its
    basins screened within four times the ambiguity threshold (on samples thinned to every
    ``every``-th, whose costs are the whole's over ``every``); each fitted loosely together."""
    low, high = bounds
    problem.registration0, problem.marker0 = best.state
    problem.set(best.x)
    state = (problem.registration0.copy(), problem.marker0.copy())
    rings = problem.blocks["stiffness"].value.copy()
    alternatives: List[Tuple[int, np.ndarray]] = []
    margin = 4.0 * basins_module.ambiguity_threshold() / every
    for s in range(len(problem.settings)):
        one = basins_module.setting_problem(problem, s)
        ring = rings[s : s + 1]
        fits: List[Tuple[float, np.ndarray, np.ndarray]] = []
        for attempt in range(_SETTING_STARTS * n_starts):
            one.blocks["stiffness"].value = (
                ring.copy() if attempt == 0 else _random_rings(rng, problem.arm, ring, low, high)
            )
            start = one.theta()
            trial = _solve(one, start, start, loose)
            values = one.unpack(trial.x)["stiffness"]
            fits.append((float(trial.cost), values[0], one.residuals(trial.x)))
            bar.update()
            if attempt + 1 >= n_starts and attempt + 1 < _SETTING_STARTS * n_starts:
                groups = basins_module.cluster([f[2] for f in fits], [f[0] for f in fits])
                if len(groups[0]) >= _HITS:
                    break
        groups = basins_module.cluster([f[2] for f in fits], [f[0] for f in fits])
        rings[s] = fits[groups[0][0]][1]
        near = [g for g in groups[1:] if 2.0 * (fits[g[0]][0] - fits[groups[0][0]][0]) <= margin]
        if near:
            alternatives.append((s, fits[near[0][0]][1]))
    out = []
    for k, (s, ring) in enumerate([(None, None)] + alternatives):
        problem.registration0, problem.marker0 = state[0].copy(), state[1].copy()
        trial_rings = rings.copy()
        if s is not None:
            trial_rings[s] = ring
        problem.blocks["stiffness"].value = trial_rings
        start = problem.theta()
        trial = _solve(problem, start, start, loose)
        out.append(_Candidate(float(trial.cost), -1 - k, trial.x, start, state))
        bar.update()
    return out


def _near_best(costs: List[float]) -> List[int]:
    """The indices of the costs within four times the ambiguity threshold of the lowest (in
    twice the cost), lowest first, at most ``_BASINS``."""
    margin = 4.0 * basins_module.ambiguity_threshold()
    near = [k for k, cost in enumerate(costs) if 2.0 * (cost - min(costs)) <= margin]
    return sorted(near, key=lambda k: costs[k])[:_BASINS]


def _distinct(problem: FitProblem, finished: List[Tuple[_Candidate, Any]]) -> List[Found]:
    """The finished fits grouped into basins by their predictions, best first (each basin
    kept as its best fit)."""
    found = []
    for candidate, trial in finished:
        problem.registration0, problem.marker0 = candidate.state
        residual, failure = _evaluate(problem, trial.x)
        found.append(Found(float(trial.cost), trial, candidate.start, candidate.state, residual))
    groups = basins_module.cluster([f.residuals for f in found], [f.cost for f in found])
    for group in groups:
        found[group[0]].starts = len(group)
    return [found[group[0]] for group in groups]


def data_cost(problem: FitProblem, x: np.ndarray, options: dict) -> float:
    """The cost of the data and the priors at ``x`` (half the sum of the loss of the whitened
    residuals and of the priors' squared rows, without the pull towards the start); the
    no-pose cost where a sample has no pose."""
    loss = options.get("loss", "linear")
    f_scale = float(options.get("f_scale", 1.0))
    folded = _Fold(x.size, loss, f_scale, False)
    failure = _each_piece(problem, x, folded.take, jacobian=False, size=_BLOCK)
    prior = problem.prior_rows(x, False)[0]
    data = _no_pose_sum(problem, loss, f_scale) if failure is not None else folded.sum
    return 0.5 * (data + float(prior @ prior))


def _count_starts(problem: FitProblem, basins: List[Found], candidates: List[_Candidate]) -> None:
    """Add to each basin's finished starts the screened starts that were not finished but
    ended near it (their loose fits' whitened residuals within ``NEAR_BASIN`` RMS of its),
    in the model asked for."""
    for found in basins:
        problem.registration0, problem.marker0 = found.state
        found.residuals, _ = _evaluate(problem, found.trial.x)
    for candidate in candidates:
        problem.registration0, problem.marker0 = candidate.state
        residual, failure = _evaluate(problem, candidate.x)
        if failure is not None:
            continue
        distances = [basins_module.distance(residual, b.residuals) for b in basins]
        nearest = int(np.argmin(distances))
        if distances[nearest] < basins_module.NEAR_BASIN:
            basins[nearest].starts += 1


def _screening(problem: FitProblem) -> Model:
    """The model the starts are screened in: the paper's closed form where the model has no
    loads and linear springs (about 30x cheaper than the exact modes at the plate limit, and
    about as close to the data), the model itself otherwise."""
    loaded = problem.gravity is not None or any(d.tip_force is not None for d in problem.settings)
    if loaded or problem.arm.spring_law is not None:
        return problem.model
    return Model.paper()
