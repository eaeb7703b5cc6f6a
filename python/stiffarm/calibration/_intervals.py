"""Confidence intervals of a calibration's named quantities beyond the linearised ones: the
:class:`Interval` result of a profile or a bootstrap, and the test of whether the linearised
standard error can be trusted.

A Gauss-Newton standard error describes the cost as a quadratic bowl around the fit. Where
it is a curved valley, the set of values the data allow stretches much further along it on
one side or both; an interval ``WIDER`` times the linearised one on a side says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

from .._arrays import as_real
from .._results import Result

#: A profile or bootstrap interval wider than the linearised one on either side by more than
#: this factor marks the linearised standard error as not to be trusted. At 1.5 the nominal
#: 95% linearised interval covers about 81% of a Gaussian of the wider spread
#: (``P(|Z| < 1.96 / 1.5)``): it misses four times as often as it claims. The profile's
#: endpoints are found to about 1% and a 200-replicate bootstrap's percentiles to about 10%,
#: and on a nearly quadratic cost both agree with the linearised interval within 20%
#: (see the documentation's measurements), so a factor of 1.5 is not reached by chance.
WIDER = 1.5
#: The largest level an interval takes: beyond it the chi-square threshold and the
#: bootstrap's tails need far more than a calibration's data.
LEVEL_RANGE = (0.0, 0.9999)


def as_level(level: object) -> float:
    """A confidence level in ``(0, 0.9999]``, or ``StiffarmError`` naming ``level``."""
    return as_real("level", level, low=LEVEL_RANGE[0], high=LEVEL_RANGE[1], low_open=True)


def normal_quantile(level: float) -> float:
    """``z`` with ``P(|Z| < z) = level`` for a standard normal ``Z``."""
    from scipy.stats import norm

    return float(norm.ppf(0.5 + level / 2))


@dataclass(frozen=True, repr=False, eq=False)
class Interval(Result):
    """A confidence interval of one named quantity of a calibration.

    Attributes:
        name: the quantity (a :class:`Combination`'s name or a parameter's label).
        value: its fitted value, in ``unit``.
        lower: the interval's lower end (``unit``).
        upper: the interval's upper end (``unit``).
        level: the confidence level (0.95: 95%).
        method: ``"profile"`` (the values whose cost, minimised over every other direction,
            stays within the chi-square threshold) or ``"bootstrap"`` (percentiles of
            refits to data simulated from the fit).
        linearised: ``(lower, upper)`` from the Gauss-Newton standard error,
            ``value -+ z stderr``, for comparison.
        widening: the larger of the two sides' half-widths over the linearised one's (1 for a
            quadratic cost; ``inf`` for an interval that does not close).
        trusted: whether the linearised standard error holds here: ``widening`` at most
            :data:`WIDER`.
        unit: the quantity's unit.
        success: whether both ends were found where the cost crosses the threshold
            (``status`` ``"closed"`` or ``"recentred"``).
        status: ``"closed"``; ``"recentred"`` (closed, about an optimum below the fit: the
            fit refitted from where it stopped, or a constrained refit, fell by over 0.1 in
            twice the cost, so the fit had stopped short; ``value``, the ends, the threshold
            and ``linearised`` are all about the refitted optimum, and ``message`` gives both
            values: refit from there); ``"at_bound"`` (an end reaches the range the
            parameter bounds allow, ``k_min``/``k_max``; the interval ends there); ``"open"``
            (the cost did not reach the threshold on a side within the search);
            ``"unconverged"`` (a constrained refit next to an end, or the fit itself, was
            still lowering its cost when its restarts ran out: that end may be too near);
            ``"lower_cost"`` (refits kept finding lower costs after the profile had started
            again about them twice); for a bootstrap, ``"failed_refits"`` (over 10% of the
            refits failed) or ``"thin_tails"`` (under five refits beyond a percentile).
        message: the same in words, with the side.
    """

    name: str
    value: float
    lower: float
    upper: float
    level: float
    method: str
    linearised: Tuple[float, float]
    widening: float
    trusted: bool
    unit: str
    success: bool
    status: str
    message: str

    def __repr__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        flag = "" if self.trusted else f", linearised not trusted ({self.widening:.2g}x)"
        return (
            f"Interval({self.name} = {self.value:.6g}{unit}, {self.method} "
            f"{100 * self.level:g}% [{self.lower:.6g}, {self.upper:.6g}], linearised "
            f"[{self.linearised[0]:.6g}, {self.linearised[1]:.6g}], {self.status}{flag})"
        )


def widening(value: float, lower: float, upper: float, linearised: Tuple[float, float]) -> float:
    """The larger of the two sides' half-widths over the linearised half-width."""
    half = linearised[1] - value
    if not half > 0:
        return 1.0 if lower == upper == value else math.inf
    return max((value - lower) / half, (upper - value) / half)


def make_interval(
    name: str,
    value: float,
    stderr: float,
    unit: str,
    level: float,
    method: str,
    ends: Tuple[float, float],
    status: str,
    message: str,
) -> Interval:
    """The :class:`Interval` of ``ends``, with the linearised one and their comparison."""
    z = normal_quantile(level)
    linearised = (value - z * stderr, value + z * stderr)
    wider = widening(value, ends[0], ends[1], linearised)
    return Interval(
        name=name,
        value=float(value),
        lower=float(ends[0]),
        upper=float(ends[1]),
        level=float(level),
        method=method,
        linearised=(float(linearised[0]), float(linearised[1])),
        widening=float(wider),
        trusted=bool(wider <= WIDER),
        unit=unit,
        success=status in ("closed", "recentred"),
        status=status,
        message=message,
    )
