"""The exception hierarchy (created in the Rust core) and how the Python layer raises it.

``StiffarmError(ValueError)`` carries ``.argument`` (the argument to blame, or None) and
``.batch_index`` (the first failing configuration's index tuple, or None); its subclasses name
what went wrong. ``SolverError(RuntimeError)`` is a numerical failure on valid input.
"""

from __future__ import annotations

from typing import Optional

from ._core import (
    InvalidOptionError,
    NoPoseError,
    NotDifferentiableError,
    SolverError,
    StiffarmError,
    TendonTooShortError,
    UnreachableError,
)

__all__ = [
    "InvalidOptionError",
    "NoPoseError",
    "NotDifferentiableError",
    "SolverError",
    "StiffarmError",
    "TendonTooShortError",
    "UnreachableError",
    "invalid",
    "unreachable",
]


def invalid(argument: str, message: str) -> StiffarmError:
    """A ``StiffarmError`` about ``argument``: ``"argument: message"``."""
    error = StiffarmError(f"{argument}: {message}")
    error.argument = argument
    error.batch_index = None
    return error


def unreachable(message: str, distance: Optional[float] = None) -> UnreachableError:
    """An ``UnreachableError`` with ``.distance`` (mm to the nearest reachable point, or None)."""
    error = UnreachableError(message)
    error.argument = "target"
    error.batch_index = None
    error.distance = distance
    return error
