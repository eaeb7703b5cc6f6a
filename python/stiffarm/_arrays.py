"""Coercion of array arguments to float64, with clear errors for what cannot be numbers."""

from __future__ import annotations

import numpy as np

_REAL_KINDS = frozenset("biuf")


def as_float_array(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 ndarray (any contiguity), or ``StiffarmError`` naming ``name``.

    Booleans and integers are accepted and converted; complex, string and non-numeric object
    arrays are rejected rather than silently truncated.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value  # the common fast path: no copy, no checks
    array = np.asarray(value)
    if array.dtype.kind in _REAL_KINDS:
        return array.astype(np.float64, copy=False)
    if array.dtype.kind == "O":
        try:
            converted = array.astype(np.float64)
        except (TypeError, ValueError):
            pass
        else:
            return converted
    from ._errors import invalid

    raise invalid(
        name,
        f"expected real numbers, got an array of dtype {array.dtype}"
        + (" (complex values have no physical meaning here)" if array.dtype.kind == "c" else ""),
    )


def require(module: str, extra: str, purpose: str) -> object:
    """Import an optional dependency, or raise ImportError saying how to install it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"{purpose} needs {module.split('.')[0]}: pip install 'stiffarm[{extra}]'"
        ) from error
