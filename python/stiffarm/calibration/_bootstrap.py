"""The parametric bootstrap of a calibration: data sets simulated from the fitted model with
the fitted sigmas (Gaussian noise per coordinate; an orientation's as a rotation vector per
axis, turning the predicted orientation in the tracker's frame), each refitted from the fit
in threads (the core's evaluations release the GIL), and percentile intervals of the named
quantities over the refits."""

from __future__ import annotations

import copy
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _rotations as rot
from .._results import Result
from ._intervals import Interval, make_interval
from ._measurements import Measurements
from ._problem import FitProblem
from ._quantities import quantities_at
from ._search import _one_blas_thread, _solve

#: A bootstrap whose share of failed refits exceeds this does not succeed.
_FAILED = 0.1
#: Replicates beyond each percentile below which the tails are too thin to read.
_TAIL = 5


@dataclass(frozen=True, repr=False, eq=False)
class Bootstrap(Result):
    """A parametric bootstrap of a calibration (from :meth:`Calibration.bootstrap`).

    Attributes:
        intervals: by quantity name, the percentile :class:`Interval` (``method
            "bootstrap"``) with the linearised one beside it.
        samples: by quantity name, the refitted values ``(n_succeeded,)``.
        n: how many data sets were simulated.
        n_failed: how many refits failed (no pose at a sample, or no convergence).
        workers: the threads the refits ran in.
        seconds: the wall time of the refits, s.
        success: whether at most 10% of the refits failed and each tail holds at least five.
        status: ``"done"``, ``"failed_refits"`` or ``"thin_tails"``.
        message: the same in words.
    """

    intervals: Dict[str, Interval]
    samples: Dict[str, np.ndarray]
    n: int
    n_failed: int
    workers: int
    seconds: float
    success: bool
    status: str
    message: str

    def __repr__(self) -> str:
        return (
            f"Bootstrap({self.n} refits, {self.n_failed} failed, {len(self.intervals)} "
            f"quantities, {self.workers} workers, {self.seconds:.3g} s, {self.status})"
        )


def _turns(omega: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(n, 4)`` of rotation vectors ``(n, 3)`` (rad)."""
    angle = np.linalg.norm(omega, axis=1)
    # sin(a / 2) / a, finite at a = 0 (np.sinc(x) = sin(pi x) / (pi x)).
    half = 0.5 * np.sinc(angle / (2 * np.pi))
    return np.column_stack([np.cos(angle / 2), half[:, None] * omega])


def simulate(
    problem: FitProblem, theta: np.ndarray, rng: np.random.Generator
) -> List[Measurements]:
    """One data set like the calibration's, from the model at ``theta`` with its sigmas."""
    values = problem.unpack(theta)
    out = []
    for s, data in enumerate(problem.settings):
        seen = problem.predict(
            values, values["stiffness"][s], data.tendon_length, data.tip_force, False
        )
        n, kinds = len(data), problem.kinds[s]
        position = quaternion = force = None
        if "position" in kinds:
            position = seen["position"] + rng.normal(0.0, problem.sigma["position"], (n, 3))
        if "orientation" in kinds:
            noise = rng.normal(0.0, problem.sigma["orientation"], (n, 3))
            quaternion = rot.multiply(_turns(noise), seen["quaternion"])
        if "force" in kinds:
            force = seen["tendon_force"] + rng.normal(0.0, problem.sigma["force"], n)
        out.append(
            Measurements(
                data.tendon_length,
                position=position,
                quaternion=quaternion,
                tendon_force=force,
                tip_force=data.tip_force,
            )
        )
    return out


def _refit(
    problem: FitProblem,
    theta: np.ndarray,
    names: Sequence[str],
    options: dict,
    seed: np.random.SeedSequence,
) -> Optional[np.ndarray]:
    """The named quantities refitted to one simulated data set, or None where the refit
    failed. Each refit has its own copy of the problem (the fit swaps its settings)."""
    replica = copy.copy(problem)
    rng = np.random.default_rng(seed)
    replica.settings = simulate(problem, theta, rng)
    replica.priors = problem.drawn_priors(theta, rng)
    replica._arms = {}
    replica.last_error = None
    fit = _solve(replica, theta, theta, options)
    if not fit.success or replica.last_error is not None:
        return None
    found = {q.name: q.value for q in quantities_at(replica, np.asarray(fit.x))}
    return np.array([found[name] for name in names])


def bootstrap(
    problem: FitProblem,
    theta: np.ndarray,
    reference: Dict[str, Tuple[float, float, str]],
    n: int,
    rng: np.random.Generator,
    level: float,
    workers: int,
    options: dict,
) -> Bootstrap:
    """``n`` refits to data simulated at ``theta``; ``reference`` holds each named quantity's
    fitted value, linearised standard error and unit."""
    names = list(reference)
    seeds = np.random.SeedSequence(int(rng.integers(2**63))).spawn(n)
    solve_options = dict(
        loss=options.get("loss", "linear"), f_scale=float(options.get("f_scale", 1.0))
    )
    start = time.perf_counter()
    with _one_blas_thread():
        if workers == 1:
            results = [_refit(problem, theta, names, solve_options, seed) for seed in seeds]
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                results = list(
                    pool.map(lambda seed: _refit(problem, theta, names, solve_options, seed), seeds)
                )
    seconds = time.perf_counter() - start
    done = [values for values in results if values is not None]
    failed = n - len(done)
    table = np.array(done).reshape(len(done), len(names))
    status, message = "done", f"{len(done)} of {n} refits"
    if failed > _FAILED * n:
        status, message = "failed_refits", f"{failed} of {n} refits failed"
    elif len(done) * (1 - level) / 2 < _TAIL:
        status = "thin_tails"
        message = (
            f"{len(done)} refits leave under {_TAIL} beyond each percentile at level "
            f"{level:g}: take n >= {int(np.ceil(2 * _TAIL / (1 - level)))}"
        )
    intervals: Dict[str, Interval] = {}
    samples: Dict[str, np.ndarray] = {}
    for column, name in enumerate(names):
        value, stderr, unit = reference[name]
        column_values = table[:, column]
        samples[name] = column_values
        if column_values.size:
            ends = np.quantile(column_values, [(1 - level) / 2, (1 + level) / 2])
        else:
            ends = np.array([np.nan, np.nan])
        state = "closed" if status == "done" else status
        intervals[name] = make_interval(
            name, value, stderr, unit, level, "bootstrap", (ends[0], ends[1]), state, message
        )
    return Bootstrap(
        intervals=intervals,
        samples=samples,
        n=int(n),
        n_failed=int(failed),
        workers=int(workers),
        seconds=float(seconds),
        success=status == "done",
        status=status,
        message=message,
    )
