"""Calibration from motion-capture data (beyond the paper): the measurements, the weighted
least-squares fit with its analytic Jacobian, and what the data can and cannot identify."""

from ._basins import Basin
from ._bootstrap import Bootstrap
from ._fit import Calibration, calibrate
from ._intervals import Interval
from ._measurements import Measurements
from ._planning import expected_uncertainty
from ._priors import Prior
from ._uncertainty import Combination, Uncertainty

__all__ = [
    "Basin",
    "Bootstrap",
    "Calibration",
    "Combination",
    "Interval",
    "Measurements",
    "Prior",
    "Uncertainty",
    "calibrate",
    "expected_uncertainty",
]
