"""Profile-likelihood intervals of a calibration's named quantities.

The interval of a quantity ``g(theta)`` at level ``p`` is the set of values ``c`` whose
profile cost ``C(c) = min {cost(theta) : g(theta) = c}`` stays within ``2 (C(c) - C_fit) <=
q``, ``q`` the chi-square quantile ``chi2_1(p)`` on the whitened residuals (with sigmas
estimated from the residuals, the F quantile ``F(1, rows - rank; p)``, which allows for the
estimate).

Each profile point is the calibration's own fit (the same trust region, bounds and loss)
with a loose penalty row ``(g(theta) - T) / (w s)`` towards a target ``T``, ``s`` the
linearised standard error. Its minimiser ``x`` is the exact constrained minimiser at the
value it reached, ``c = g(x)`` (the penalty's gradient is along ``grad g``, so ``x`` meets
the conditions of ``min cost s.t. g = c``, bounds included), and its data cost is ``C(c)``:
the constraint is eliminated rather than enforced, and the penalty can be loose enough
(``w = 0.5``) to leave the trust region a well-conditioned problem (a stiff one, ``w =
0.01``, stopped on the solver's tolerances up to 10 above the constrained minimum in a
curved valley). Each point is refitted from where it stopped, with a fresh trust region,
until its cost stops falling (as the search's polish), started from the nearest point found
before; a point whose cost is above a farther one's on the same side stopped short and is
refitted from the farther one. Each end is found by a safeguarded secant on the signed root
``z(c) = sqrt(2 (C(c) - C_fit))``, which is linear in ``c`` for a quadratic cost (``z = |c -
g| / s``) and close to linear in a curved valley.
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
from ._search import _factor, _one_blas_thread, _solve, _walk, data_cost
from ._uncertainty import analyse

#: The penalty row's width in linearised standard errors. The point's value is read where
#: the fit reached, so the width sets only the problem's conditioning and how far short of
#: its target a fit lands (by ``1 + h w^2`` for a profile of curvature ``h``, aimed for).
_WIDTH = 0.5
#: A point is refitted while a refit lowers ``2 cost`` by more than this, at most
#: ``_REFITS`` times; one still falling then is not converged.
_SETTLED = 0.01
_REFITS = 4
#: The solver's tolerances for the profile's fits: tighter than a fit's own (``1e-8``),
#: which stopped short while the trust region crawled along a curved valley.
_TIGHT = dict(ftol=1e-12, xtol=1e-12, gtol=1e-10)
#: An end is accepted where ``z`` is within this share of the threshold's root (about 1% of
#: the half-width), or the bracket around it is narrower than this share of its distance.
_TOLERANCE = 0.01
#: Constrained fits per side at most (refits of a point not counted).
_STEPS = 14
#: An interval that has not closed this many linearised standard errors out is ``"open"``.
_FARTHEST = 200.0
#: A constrained cost this far below the fit's (``2 delta cost``) shows the fit is no minimum.
_BELOW = 0.01
#: A fit whose refits from where it stopped lower ``2 cost`` by more than this is no
#: minimum: the interval is then about the refitted optimum, and says so (below it the ends
#: move by under 2% of the half-width; fits of a curved valley stopped up to 4 short).
_SHORT = 0.1
#: How many times a profile starts again about a lower cost one of its refits found.
_RECENTRES = 2
#: A side where a fit aimed this far beyond the last point moved the quantity less than this
#: share of the way has reached what the bounds allow.
_STALLED = 0.05
#: The farthest a side's search steps beyond its last point below the threshold, in
#: linearised standard errors (or twice that point's distance): a fit started far out along
#: the linear predictor lands outside a curved valley and stops far above its floor.
_STRIDE = 1.0
#: The stiffest penalty a side tightens to, where fits jump over a bracket's inside.
_TIGHTEST = 0.01


def threshold(level: float, estimated: bool, rows: int, rank: int) -> float:
    """The largest ``2 delta cost`` inside the interval: ``chi2_1(level)``, or with sigmas
    estimated from the residuals ``F(1, rows - rank; level)``."""
    stats: Any = require("scipy.stats", "fit", "Calibration.interval")
    if estimated:
        return float(stats.f.ppf(level, 1, max(rows - rank, 1)))
    return float(stats.chi2.ppf(level, 1))


@dataclass(eq=False)  # points are told apart by identity (each holds its parameters)
class _Point:
    t: float  # distance reached from the fitted value, in linearised standard errors
    z: float  # sqrt(2 delta cost), signed negative where the cost is below the fit's
    x: np.ndarray
    target: float  # the penalty's target, in the same units
    settled: bool  # whether refits stopped lowering the cost
    width: float = _WIDTH  # the penalty's width, in the same units
    checked: bool = False  # refitted from the point below it, as the bracket's upper end

    @property
    def slope(self) -> float:
        """The profile's ``d delta cost / dt`` here: the penalty's pull, ``(T - t) / w^2``
        (its gradient balances the cost's along ``grad g``)."""
        return (self.target - self.t) / self.width**2

    @property
    def total(self) -> float:
        """The penalised cost the point minimised, above the fit's: two fits of one target
        compare by it."""
        return (
            0.5 * math.copysign(self.z**2, self.z)
            + 0.5 * ((self.target - self.t) / self.width) ** 2
        )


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
        fitted: float,
    ) -> None:
        self.problem, self.name, self.root = problem, name, root
        self.options = dict(
            loss=options.get("loss", "linear"), f_scale=float(options.get("f_scale", 1.0))
        )
        self.options.update(_TIGHT)
        self.lower, self.upper = problem.vector("lower"), problem.vector("upper")
        self.labels = problem.labels()
        # The optimum polished with its pull centred on itself (the fit's pull was centred on
        # its start): the profile's costs are then all of one function.
        self.theta = theta
        best, self.settled = self._settle(theta, None)
        self.theta, self.cost = np.asarray(best.x), float(best.cost)
        # How far the calibration's fit (data cost ``fitted``) stopped short of the optimum
        # refitted here (2 delta cost).
        self.fallen = 2.0 * (fitted - data_cost(problem, self.theta, options))
        if self.recentred:
            # The linearised interval about the optimum the profile is about, not about where
            # the fit stopped (in a curved valley the Jacobian turns within a standard error).
            cov = covariance_at(problem, self.theta)
        quantity = quantity_at(problem, self.theta, name)
        self.value, self.unit = float(quantity.value), quantity.unit
        self.stderr = float(np.sqrt(max(quantity.gradient @ cov @ quantity.gradient, 0.0)))
        self.shift = cov @ quantity.gradient / self.stderr**2 if self.stderr > 0 else None

    @property
    def recentred(self) -> bool:
        """Whether the fit stopped short of the optimum this profile is about."""
        return self.fallen > _SHORT

    def _settle(self, start: np.ndarray, constraint: Any) -> Tuple[Any, bool]:
        """The fit from ``start`` refitted from where it stopped, with a fresh trust region,
        while that lowers ``2 cost`` by over ``_SETTLED``, then walked along its valley as
        the best fit was (:func:`._search._walk`); and whether it stopped falling."""
        fit = _solve(
            self.problem, np.clip(start, self.lower, self.upper), self.theta, self.options,
            constraint,
        )  # fmt: skip
        for _ in range(_REFITS):
            again = _solve(self.problem, fit.x, self.theta, self.options, constraint)
            drop = 2.0 * (float(fit.cost) - float(again.cost))
            if drop > 0:
                fit = again
            if drop <= _SETTLED:
                return _walk(self.problem, fit, self.theta, self.options, constraint), True
        return fit, False

    def at(self, target: float, direction: int, start: np.ndarray, width: float = _WIDTH) -> _Point:
        """The profile point of the fit pulled towards ``g = value + direction target s``
        by a penalty of ``width`` standard errors from ``start``: where it reached, its
        ``z`` and parameters."""
        goal = self.value + direction * target * self.stderr
        scaled = width * self.stderr
        problem, name = self.problem, self.name

        def constraint(x: np.ndarray, jacobian: bool) -> Tuple[np.ndarray, Optional[np.ndarray]]:
            quantity = quantity_at(problem, x, name)
            rows = quantity.gradient[None, :] / scaled if jacobian else None
            return np.array([(quantity.value - goal) / scaled]), rows

        fit, settled = self._settle(start, constraint)
        reached = quantity_at(problem, fit.x, name).value
        penalty = 0.5 * ((reached - goal) / scaled) ** 2
        rise = 2.0 * (float(fit.cost) - penalty - self.cost)
        z = math.copysign(math.sqrt(abs(rise)), rise)
        t = direction * (reached - self.value) / self.stderr
        return _Point(t, z, np.asarray(fit.x), target, settled, width)

    def reach(self, direction: int) -> float:
        """How far (linearised standard errors) a parameter profiled by its label may go
        before its own bound; ``inf`` for a combination (its reach shows in the fits)."""
        if self.name not in self.labels:
            return math.inf
        column = self.labels.index(self.name)
        bound = self.upper[column] if direction > 0 else self.lower[column]
        return abs(bound - self.value) / self.stderr if np.isfinite(bound) else math.inf

    def _aim(self, wanted: float, points: List[_Point], width: float) -> float:
        """The target that lands a fit near ``wanted``: ``wanted + w^2 C'(wanted)``, the
        profile's slope ``C'`` interpolated between the two points nearest (each point's
        own is the penalty's pull there); ``C' = t`` (a quadratic profile) with one."""
        near = sorted(points, key=lambda p: abs(p.t - wanted))[:2]
        slope = wanted
        if len(near) == 2 and abs(near[0].t - near[1].t) > 1e-9:
            a, b = near
            slope = a.slope + (wanted - a.t) * (b.slope - a.slope) / (b.t - a.t)
        return wanted + width**2 * max(slope, 0.0)

    def _from(self, near: _Point, target: float, direction: int, width: float) -> _Point:
        """The point of ``target`` started from ``near``, moved along the linear predictor
        ``cov grad g / s^2`` to where a quadratic profile would land."""
        assert self.shift is not None
        step = target / (1.0 + width**2) - near.t
        start = near.x + direction * step * self.stderr * self.shift
        return self.at(target, direction, start, width)

    def _better(self, point: _Point, near: _Point, direction: int) -> _Point:
        """``point`` or its target's fit from ``near``, whichever minimised the penalised
        cost further: a fit that jumped out of a curved valley stops far above its floor,
        and one that crawled along it stops short."""
        again = self.at(point.target, direction, near.x, point.width)
        return again if again.total < point.total else point

    def _monotone(self, points: List[_Point], direction: int) -> None:
        """Refit each point whose cost is above a farther one's from that one (it stopped
        short: the profile rises away from the optimum), and the first point above the
        threshold from the last below it (it may have jumped out of the valley)."""
        points.sort(key=lambda p: p.t)
        for i in range(len(points) - 1, 0, -1):
            farther = min(points[i:], key=lambda p: p.z)
            if i > 1 and points[i - 1].z > farther.z + 1e-9:  # (the fit itself stays)
                points[i - 1] = self._better(points[i - 1], farther, direction)
        points.sort(key=lambda p: p.t)
        last, first = self._bracket(points)
        if first is not None and not first.checked:
            at = points.index(first)
            points[at] = self._better(first, last, direction)
            points[at].checked = True
            points.sort(key=lambda p: p.t)

    def _bracket(self, points: List[_Point]) -> Tuple[_Point, Optional[_Point]]:
        """The farthest point below the threshold and the nearest above beyond it."""
        last = max((p for p in points if p.z < self.root), key=lambda p: p.t)
        above = [p for p in points if p.z >= self.root and p.t > last.t]
        return last, min(above, key=lambda p: p.t) if above else None

    def side(self, direction: int) -> Tuple[_End, List[_Point]]:
        root = self.root
        cap = self.reach(direction)
        points: List[_Point] = [_Point(0.0, 0.0, self.theta, 0.0, True, True)]
        if cap <= 1e-9:
            return _End(0.0, "at_bound", "the fitted value is on its bound"), points
        wanted = min(root, _STRIDE, cap)
        width = _WIDTH
        for _ in range(_STEPS):
            before, _first = self._bracket(points)
            target = self._aim(wanted, points, width)
            near = min(points, key=lambda p: abs(p.t - wanted))
            point = self._from(near, target, direction, width)
            if _first is not None and not before.t < point.t < _first.t:
                # The fit jumped over the bracket's inside: the profile's curvature is below
                # the penalty's -1 / w^2 there (a concave stretch between two branches of
                # the valley); a stiffer penalty reaches into it.
                width = max(0.25 * width, _TIGHTEST)
            points.append(point)
            self._monotone(points, direction)
            lowest = min(points, key=lambda p: p.z)
            if lowest.z < -math.sqrt(_BELOW):
                note = (
                    f"a cost {lowest.z**2 / 2:.3g} below the fit's at "
                    f"{self._at(lowest.t, direction):.6g}: the fit is no minimum (refit from there)"
                )
                return _End(lowest.t, "lower_cost", note, lowest.x), points
            last, first = self._bracket(points)
            narrowed = first is not None and (_first is None or first.t < _first.t)
            if last.t <= before.t and not narrowed:
                # No progress: the penalised fit's best lies back at a point found (a kink
                # where springs leave their bounds); a stiffer penalty holds it further out.
                width = max(0.25 * width, _TIGHTEST)
            close = [p for p in points if abs(p.z - root) <= _TOLERANCE * root]
            if close:
                return self._end(min(close, key=lambda p: p.t).t, direction, points), points
            if first is not None:
                if first.t - last.t <= _TOLERANCE * first.t:
                    return self._end(self._crossing(last, first), direction, points), points
                t = self._crossing(last, first)
                span = first.t - last.t
                wanted = min(max(t, last.t + 0.05 * span), first.t - 0.05 * span)
                continue
            stalled = wanted > before.t and last.t - before.t < _STALLED * (wanted - before.t)
            if last.t >= cap * (1 - 1e-9) or (stalled and before.t > 0 and width <= _TIGHTEST):
                note = (
                    "the parameter bounds (k_min, k_max or the parameter's own) stop the "
                    f"quantity at {self._at(last.t, direction):.6g} before the cost reaches "
                    "the threshold"
                )
                return _End(last.t, "at_bound", note), points
            if last.t >= _FARTHEST:
                return _End(last.t, "open", f"not closed {_FARTHEST:g} standard errors out"), points
            below = sorted((p for p in points if p.z < root), key=lambda p: p.t)
            wanted = min(self._extrapolate(below), max(2.0 * last.t, last.t + _STRIDE), cap)
        last, first = self._bracket(points)
        if first is not None:
            return self._end(self._crossing(last, first), direction, points), points
        return _End(last.t, "open", f"not closed after {_STEPS} constrained fits"), points

    def _end(self, t: float, direction: int, points: List[_Point]) -> _End:
        """A closed end at ``t``, or ``"unconverged"`` where a point next to it was still
        falling when its refits ran out."""
        near = sorted(points[1:], key=lambda p: abs(p.t - t))[:2]
        loose = [p for p in near if not p.settled]
        if loose:
            return _End(
                t, "unconverged",
                f"the constrained fit at {self._at(loose[0].t, direction):.6g} "
                f"was still lowering its cost after {_REFITS} refits: the end may be too near",
            )  # fmt: skip
        return _End(t, "closed", "")

    def _extrapolate(self, below: List[_Point]) -> float:
        """The next distance beyond the points below the threshold: the secant through the
        last two towards the root, at least 1.2 and at most 4 times the last distance."""
        last, before = below[-1], below[-2] if len(below) > 1 else below[0]
        if last.t <= 0:
            return self.root
        guess = 4.0 * last.t
        if last.z > before.z and last.t > before.t:
            guess = last.t + (self.root - last.z) * (last.t - before.t) / (last.z - before.z)
        return float(min(max(guess, 1.2 * last.t), 4.0 * last.t, _FARTHEST * 1.01))

    def _crossing(self, below: _Point, above: _Point) -> float:
        """Where ``z`` reaches the root between a point below and one above (``z`` linear)."""
        if above.z == below.z:
            return above.t
        return below.t + (self.root - below.z) * (above.t - below.t) / (above.z - below.z)

    def _at(self, t: float, direction: int) -> float:
        return self.value + direction * t * self.stderr


def covariance_at(problem: FitProblem, theta: np.ndarray) -> np.ndarray:
    """The Gauss-Newton covariance of the parameters at ``theta`` (as the fit's own)."""
    _, factor, failure = _factor(problem, theta, residuals=False)
    if failure is not None:
        raise failure
    return analyse(problem, theta, factor).cov


def _ends(curve: _Profile) -> List[_End]:
    return [curve.side(-1)[0], curve.side(+1)[0]]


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
    ``limit`` the largest ``2 delta cost`` inside (:func:`threshold`).

    The interval is about the lowest cost the profile finds: where the fit, refitted from
    where it stopped, or a constrained refit falls below the fit's cost, the profile starts
    again about that optimum (its value, its linearised error and the threshold all measured
    from there), at most ``_RECENTRES`` times, and says so (``"recentred"``)."""
    with _one_blas_thread():
        fitted = data_cost(problem, theta, options)
        start = theta
        for _ in range(_RECENTRES + 1):
            curve = _Profile(problem, start, cov, name, options, math.sqrt(limit), fitted)
            if curve.stderr == 0:
                return make_interval(
                    name, curve.value, 0.0, curve.unit, level, "profile", (curve.value,) * 2,
                    "closed", "the quantity does not move with the data",
                )  # fmt: skip
            ends = _ends(curve)
            lowest = next((end.x for end in ends if end.status == "lower_cost"), None)
            if lowest is None:
                break
            start = lowest
    statuses = [end.status for end in ends]
    order = ("lower_cost", "unconverged", "open", "at_bound")
    status = next((s for s in order if s in statuses), "closed")
    notes = [f"{side}: {end.note}" for side, end in zip(("lower", "upper"), ends) if end.note]
    if not curve.settled:
        status = "unconverged" if status == "closed" else status
        notes.insert(0, f"the fit was still lowering its cost after {_REFITS} refits")
    if curve.recentred:
        status = "recentred" if status == "closed" else status
        fit_value = quantity_at(problem, theta, name).value
        notes.insert(
            0,
            f"the fit had stopped short of the optimum (refitted, 2 cost fell by "
            f"{curve.fallen:.3g}; refit from there): the interval, its value and its "
            f"linearised one are about the refitted optimum {curve.value:.6g}, not the fit's "
            f"{fit_value:.6g}",
        )
    message = "; ".join(notes) if notes else "both ends found where the cost crosses the threshold"
    lower = curve.value - ends[0].t * curve.stderr
    upper = curve.value + ends[1].t * curve.stderr
    return make_interval(
        name, curve.value, curve.stderr, curve.unit, level, "profile", (lower, upper), status,
        message,
    )  # fmt: skip
