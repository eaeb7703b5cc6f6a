"""stiffarm: kinematics of segmented tunable-stiffness continuum manipulators.

A Python interface to a Rust core implementing the paper "Forward Kinematics and Control of a
Segmented Tunable-Stiffness 3-D Continuum Manipulator": an arm of ``n_segments`` segments, each
two rigid plates joined by ``n_springs`` springs of tunable stiffness on a circle, and a central
tendon that sets the arm's total length.

Units: millimetres, N/mm for spring stiffness, N for the tendon force, N*mm for energy.
Spring ``v`` (1-based, as in the paper) of a ring is stored at array index ``j = v - 1`` and by
default sits at ``2*pi*j/n_springs``: spring 1 on +x (the paper prints ``2*pi*v/N_v``, the same
ring turned by one spring); segments run from the base (index 0) to the tip.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from . import io, paper
from ._arm import Arm
from ._control import StiffnessController, simulate
from ._core import Model, get_threads, set_threads
from ._core import thread_setting_problem as _thread_setting_problem
from ._errors import (
    InvalidOptionError,
    NoPoseError,
    NotDifferentiableError,
    SolverError,
    StiffarmError,
    TendonTooShortError,
    UnreachableError,
)
from ._law import SpringLaw
from ._reproduce import reproduce
from ._results import (
    ControlAction,
    ControlResult,
    EquilibriumMatrices,
    Hessian,
    Jacobian,
    Pose,
    Prediction,
    Reachable,
    ReachableBoundary,
    ReachableSample,
    Stability,
    StiffnessRange,
    StiffnessSolution,
)
from .calibration import (
    Basin,
    Calibration,
    Combination,
    Measurements,
    Prior,
    Uncertainty,
    calibrate,
    expected_uncertainty,
)
from .inverse import reachable, solve_stiffness, stiffness_range

if _thread_setting_problem() is not None:  # an unusable STIFFARM_THREADS is not silent
    import warnings

    warnings.warn(_thread_setting_problem(), RuntimeWarning, stacklevel=2)

try:
    __version__ = version("stiffarm")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0+unknown"

__all__ = [
    "Arm",
    "Basin",
    "Calibration",
    "Combination",
    "EquilibriumMatrices",
    "ControlAction",
    "ControlResult",
    "Hessian",
    "InvalidOptionError",
    "Jacobian",
    "Measurements",
    "Model",
    "NoPoseError",
    "NotDifferentiableError",
    "Pose",
    "Prediction",
    "Prior",
    "Reachable",
    "ReachableBoundary",
    "ReachableSample",
    "SolverError",
    "SpringLaw",
    "Stability",
    "StiffarmError",
    "StiffnessController",
    "StiffnessRange",
    "StiffnessSolution",
    "TendonTooShortError",
    "Uncertainty",
    "UnreachableError",
    "__version__",
    "calibrate",
    "expected_uncertainty",
    "get_threads",
    "io",
    "paper",
    "plotting",
    "reachable",
    "reproduce",
    "set_threads",
    "simulate",
    "solve_stiffness",
    "stiffness_range",
    "widgets",
]


def __getattr__(name: str) -> object:
    # stiffarm.plotting and stiffarm.widgets without an explicit import; matplotlib and
    # ipywidgets load only when they are used.
    if name in ("plotting", "widgets"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'stiffarm' has no attribute {name!r}")
