"""Profile-likelihood intervals of a calibration's named quantities.

The interval of a quantity ``g(theta)`` at level ``p`` is the set of values ``c`` whose
profile cost ``C(c) = min {cost(theta) : g(theta) = c}`` stays within ``2 (C(c) - C_fit) <=
q``, ``q`` the chi-square quantile ``chi2_1(p)`` on the whitened residuals (with sigmas
estimated from the residuals, the F quantile ``F(1, rows - rank; p)``, which allows for the
estimate). Each ``C(c)`` is the calibration's own fit (the same trust region, bounds and
loss) with the constraint as a stiff penalty row ``(g(theta) - c) / (tau s)``. Each end is
found by a safeguarded secant on the signed root ``z(c) = sqrt(2 (C(c) - C_fit))``, which is
linear in ``c`` for a quadratic cost (``z = |c - g| / s``, ``s`` the linearised standard
error) and close to linear in a curved valley, each fit started from the nearest point found
before, moved along the linear predictor ``cov grad g / s^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np

from .._arrays import require
from ._intervals import Interval, make_interval
from ._problem import FitProblem
from ._quantities import quantity_at
from ._search import _one_blas_thread, _solve

#: The penalty row's scale in linearised standard errors: the constraint then holds to about
#: ``tau^2 |c - g|`` (1e-4 of the distance), below the interval's resolution, while the
#: penalty's singular value stays within 100 of the data's along the quantity (at 1e-3 the
#: trust region stopped on its step tolerance short of the constrained minimum in a curved
#: valley, at costs up to 10 above it).
_TAU = 1e-2
#: An end is accepted where ``z`` is within this share of the threshold's root (about 1% of
#: the half-width), or the bracket around it is narrower than this share of its distance.
_TOLERANCE = 0.01
#: Constrained fits per side at most.
_STEPS = 14
#: An interval that has not closed this many linearised standard errors out is ``"open"``.
_FARTHEST = 200.0
#: A value the bounds let the quantity reach: the fit's constraint met to this share of a
#: linearised standard error (beyond the penalty's own ``tau^2`` share of the distance).
_REACHED = 0.01
#: A constrained cost this far below the fit's (``2 delta cost``) shows the fit is no minimum.
_BELOW = 0.01


def threshold(level: float, estimated: bool, rows: int, rank: int) -> float:
    """The largest ``2 delta cost`` inside the interval: ``chi2_1(level)``, or with sigmas
    estimated from the residuals ``F(1, rows - rank; level)``."""
    stats: Any = require("scipy.stats", "fit", "Calibration.interval")
    if estimated:
        return float(stats.f.ppf(level, 1, max(rows - rank, 1)))
    return float(stats.chi2.ppf(level, 1))


@dataclass
class _Point:
    t: float  # distance from the fitted value, in linearised standard errors
    z: float  # sqrt(2 delta cost)
    x: np.ndarray


@dataclass
class _End:
    t: float
    status: str
    note: str
    x: Optional[np.ndarray] = None


class _Profile:
    """The profile of one quantity about the fit."""

    def __init__(
        self,
        problem: FitProblem,
        theta: np.ndarray,
        cov: np.ndarray,
        name: str,
        options: dict,
        root: float,
    ) -> None:
        self.problem, self.name, self.root = problem, name, root
        self.options = dict(
            loss=options.get("loss", "linear"), f_scale=float(options.get("f_scale", 1.0))
        )
        # The optimum polished with its pull centred on itself (the fit's pull was centred on
        # its start): the profile's costs are then all of one function.
        best = _solve(problem, theta, theta, self.options)
        self.theta, self.cost = np.asarray(best.x), float(best.cost)
        quantity = quantity_at(problem, self.theta, name)
        self.value, self.unit = float(quantity.value), quantity.unit
        self.stderr = float(np.sqrt(max(quantity.gradient @ cov @ quantity.gradient, 0.0)))
        self.shift = cov @ quantity.gradient / self.stderr**2 if self.stderr > 0 else None
        self.lower, self.upper = problem.vector("lower"), problem.vector("upper")
        self.labels = problem.labels()

    def at(self, t: float, direction: int, start: np.ndarray) -> Tuple[np.ndarray, float, bool]:
        """The constrained fit at ``g = value + direction t s`` from ``start``: its
        parameters, ``2 delta cost`` and whether the constraint holds there."""
        target = self.value + direction * t * self.stderr
        width = _TAU * self.stderr
        problem, name = self.problem, self.name

        def constraint(x: np.ndarray, jacobian: bool) -> Tuple[np.ndarray, Optional[np.ndarray]]:
            quantity = quantity_at(problem, x, name)
            rows = quantity.gradient[None, :] / width if jacobian else None
            return np.array([(quantity.value - target) / width]), rows

        fit = _solve(
            problem,
            np.clip(start, self.lower, self.upper),
            self.theta,
            self.options,
            constraint,
        )
        reached = quantity_at(problem, fit.x, name).value
        penalty = 0.5 * ((reached - target) / width) ** 2
        held = abs(reached - target) <= (_REACHED + 2 * _TAU**2 * t) * self.stderr
        return np.asarray(fit.x), 2.0 * (float(fit.cost) - penalty - self.cost), held

    def reach(self, direction: int) -> float:
        """How far (linearised standard errors) a parameter profiled by its label may go
        before its own bound; ``inf`` for a combination (its reach shows in the fits)."""
        if self.name not in self.labels:
            return math.inf
        column = self.labels.index(self.name)
        bound = self.upper[column] if direction > 0 else self.lower[column]
        return abs(bound - self.value) / self.stderr if np.isfinite(bound) else math.inf

    def side(self, direction: int) -> _End:
        root = self.root
        cap = self.reach(direction)
        if cap <= 1e-9:
            return _End(0.0, "at_bound", "the fitted value is on its bound")
        below: List[_Point] = [_Point(0.0, 0.0, self.theta)]
        above: Optional[_Point] = None
        unreachable = math.inf
        t = min(root, cap)
        for _ in range(_STEPS):
            known = below + ([above] if above is not None else [])
            near = min(known, key=lambda point: abs(point.t - t))
            assert self.shift is not None
            start = near.x + direction * (t - near.t) * self.stderr * self.shift
            x, rise, held = self.at(t, direction, start)
            if rise < -_BELOW:
                return _End(
                    t,
                    "lower_cost",
                    f"a cost {-rise / 2:.3g} below the fit's at {self._at(t, direction):.6g}: "
                    "the fit is no minimum (refit from there)",
                    x,
                )
            if not held:
                unreachable = min(unreachable, t)
            else:
                z = math.sqrt(max(rise, 0.0))
                point = _Point(t, z, x)
                if z < root:
                    below.append(point)
                    below.sort(key=lambda p: p.t)
                elif above is None or t < above.t:
                    above = point
                if abs(z - root) <= _TOLERANCE * root:
                    return _End(t, "closed", "")
            last = below[-1]
            if above is not None:
                if above.t - last.t <= _TOLERANCE * above.t:
                    return _End(self._crossing(last, above), "closed", "")
                t = self._crossing(last, above)
                # Safeguard: at least 5% into the bracket from either end.
                span = above.t - last.t
                t = min(max(t, last.t + 0.05 * span), above.t - 0.05 * span)
                continue
            limit = min(unreachable, cap)
            near_limit = math.isfinite(limit) and limit - last.t <= _TOLERANCE * max(limit, 1.0)
            if last.t >= cap * (1 - 1e-9) or near_limit:
                return _End(
                    last.t,
                    "at_bound",
                    "the parameter bounds (k_min, k_max or the parameter's own) stop the "
                    f"quantity at {self._at(last.t, direction):.6g} before the cost reaches "
                    "the threshold",
                )
            if last.t >= _FARTHEST:
                return _End(last.t, "open", f"not closed {_FARTHEST:g} standard errors out")
            t = self._extrapolate(below)
            if t >= unreachable:
                t = 0.5 * (last.t + unreachable)
            t = min(t, cap)
        last = below[-1]
        if above is not None:
            return _End(self._crossing(last, above), "closed", "")
        return _End(last.t, "open", f"not closed after {_STEPS} constrained fits")

    def _extrapolate(self, below: List[_Point]) -> float:
        """The next distance beyond the points below the threshold: the secant through the
        last two towards the root, at least 1.2 and at most 4 times the last distance."""
        last, before = below[-1], below[-2] if len(below) > 1 else below[0]
        if last.t == 0:
            return self.root  # every point out so far was beyond reach: start again there
        guess = 4.0 * last.t
        if last.z > before.z:
            guess = last.t + (self.root - last.z) * (last.t - before.t) / (last.z - before.z)
        return float(min(max(guess, 1.2 * last.t), 4.0 * last.t, _FARTHEST * 1.01))

    def _crossing(self, below: _Point, above: _Point) -> float:
        """Where ``z`` reaches the root between a point below and one above (``z`` linear)."""
        return below.t + (self.root - below.z) * (above.t - below.t) / (above.z - below.z)

    def _at(self, t: float, direction: int) -> float:
        return self.value + direction * t * self.stderr


def profile_interval(
    problem: FitProblem,
    theta: np.ndarray,
    cov: np.ndarray,
    name: str,
    level: float,
    options: dict,
    limit: float,
) -> Interval:
    """The profile-likelihood :class:`Interval` of the quantity ``name`` at ``level``, with
    ``limit`` the largest ``2 delta cost`` inside (:func:`threshold`)."""
    with _one_blas_thread():
        curve = _Profile(problem, theta, cov, name, options, math.sqrt(limit))
        if curve.stderr == 0:
            return make_interval(
                name, curve.value, 0.0, curve.unit, level, "profile", (curve.value,) * 2,
                "closed", "the quantity does not move with the data",
            )  # fmt: skip
        ends = [curve.side(-1), curve.side(+1)]
    statuses = [end.status for end in ends]
    status = next((s for s in ("lower_cost", "open", "at_bound") if s in statuses), "closed")
    notes = [f"{side}: {end.note}" for side, end in zip(("lower", "upper"), ends) if end.note]
    message = "; ".join(notes) if notes else "both ends found where the cost crosses the threshold"
    lower = curve.value - ends[0].t * curve.stderr
    upper = curve.value + ends[1].t * curve.stderr
    return make_interval(
        name, curve.value, curve.stderr, curve.unit, level, "profile", (lower, upper), status,
        message,
    )  # fmt: skip
