"""Coercion of array arguments to float64, with clear errors for what cannot be numbers."""

from __future__ import annotations

import numpy as np

_REAL_KINDS = frozenset("biuf")


def as_float_array(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 ndarray (any contiguity), or ``StiffarmError`` naming ``name``.

    Booleans and integers are accepted and converted; ``None`` (alone or inside an array),
    complex, string and non-numeric object arrays are rejected rather than silently turned into
    NaN or truncated, and so are masked arrays (whose masks the computation cannot honour).
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value  # the common fast path: no copy, no checks
    if type(value) is float:
        return np.array(value)  # one configuration's scalar: no dtype inspection
    from ._errors import invalid

    if value is None:
        raise invalid(name, "got None, expected real numbers")
    if isinstance(value, np.ma.MaskedArray):
        raise invalid(
            name,
            "got a masked array; its mask cannot be honoured: pass "
            "`array.filled(...)` or the unmasked values",
        )
    array = np.asarray(value)
    if array.dtype.kind in _REAL_KINDS:
        return array.astype(np.float64, copy=False)
    if array.dtype.kind == "O":
        if any(item is None for item in array.flat):
            raise invalid(name, "got None among the values, expected real numbers")
        try:
            converted = array.astype(np.float64)
        except (TypeError, ValueError):
            pass
        else:
            return converted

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


def as_count(name: str, value: object, smallest: int) -> int:
    """A count argument: an integer (not a bool, not 1.5) of at least ``smallest``."""
    from ._errors import invalid

    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise invalid(name, f"expected an integer >= {smallest}, got {value!r}")
    if value < smallest:
        raise invalid(name, f"got {value}, allowed: an integer >= {smallest}")
    return int(value)
