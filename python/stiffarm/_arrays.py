"""Coercion of array arguments to float64, with clear errors for what cannot be numbers."""

from __future__ import annotations

from typing import Optional, Sequence, Union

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
    try:
        array = np.asarray(value)
    except ValueError as error:  # ragged nesting: NumPy refuses an inhomogeneous shape
        raise invalid(name, f"expected a rectangular array of real numbers ({error})") from None
    if array.dtype.kind in _REAL_KINDS:
        return array.astype(np.float64, copy=False)
    if array.dtype.kind == "O":
        if any(item is None for item in array.flat):
            raise invalid(name, "got None among the values, expected real numbers")
        try:
            converted = array.astype(np.float64)
        except OverflowError:
            raise invalid(name, "got an integer beyond float64's range (about 1.8e308)") from None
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


def as_count(name: str, value: object, smallest: int, largest: Optional[int] = None) -> int:
    """A count argument: an integer (not a bool, not 1.5) of at least ``smallest`` (and at
    most ``largest``)."""
    from ._errors import invalid

    allowed = f"an integer >= {smallest}" + ("" if largest is None else f" and <= {largest:,}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise invalid(name, f"expected {allowed}, got {value!r}")
    if value < smallest or (largest is not None and value > largest):
        raise invalid(name, f"got {value}, allowed: {allowed}")
    return int(value)


#: The string options physics functions take besides the model, and their values (the core
#: checks the values again; these name the argument when it is no string at all).
OPTIONS = {
    "hold": ("length", "force"),
    "method": ("qp", "pinv", "lyapunov"),
}


def as_option(name: str, value: object) -> str:
    """One of :data:`OPTIONS`' values for ``name``, or ``InvalidOptionError`` listing them."""
    return as_choice(name, value, OPTIONS[name])


def as_real(
    name: str,
    value: object,
    *,
    low: Optional[float] = None,
    high: Optional[float] = None,
    low_open: bool = False,
    unit: str = "",
) -> float:
    """One finite real number within ``[low, high]`` (``(low, high]`` with ``low_open``), or
    ``StiffarmError`` naming ``name`` and the allowed range. Bools, strings, ``None`` and
    arrays of more than one value are refused rather than read as numbers."""
    from ._errors import invalid

    allowed = "one finite number"
    if low is not None:
        allowed += f" {'>' if low_open else '>='} {low:g}"
    if high is not None:
        allowed += f"{' and' if low is not None else ''} <= {high:g}"
    allowed += f" {unit}" if unit else ""
    if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
        raise invalid(name, f"got {value!r}, allowed: {allowed}")
    try:
        array = as_float_array(name, value)
    except ValueError as error:  # complex, text inside an array: say the range too
        raise invalid(name, f"{str(error).split(': ', 1)[-1]}; allowed: {allowed}") from None
    if array.ndim != 0 and array.size != 1:
        raise invalid(name, f"expected one number, got shape {array.shape}; allowed: {allowed}")
    number = float(array.reshape(()))
    inside = np.isfinite(number)
    if low is not None:
        inside = inside and (number > low if low_open else number >= low)
    if high is not None:
        inside = inside and number <= high
    if not inside:
        raise invalid(name, f"got {number!r}, allowed: {allowed}")
    return number


def as_number(name: str, value: object) -> float:
    """One real number of any value (the core checks its range and names it), or
    ``StiffarmError`` naming ``name``: a bool is no number (``True`` is no rate)."""
    from ._errors import invalid

    if isinstance(value, (bool, np.bool_)):
        raise invalid(name, f"got {value!r}, expected a real number")
    array = as_float_array(name, value)
    if array.ndim != 0:
        raise invalid(name, f"expected one number, got shape {array.shape}")
    return float(array)


def as_position(name: str, value: object, *, finite: bool = False) -> np.ndarray:
    """A position ``(3,)`` in mm (finite where ``finite``; else the core names a NaN), or
    ``StiffarmError`` naming ``name``."""
    from ._errors import invalid

    point = as_float_array(name, value)
    if point.shape != (3,) or (finite and not np.all(np.isfinite(point))):
        kind = "a finite position" if finite else "a position"
        shown = repr(point) if point.shape == (3,) else f"shape {point.shape}"
        raise invalid(name, f"expected {kind} of shape (3,) in mm, got {shown}")
    return point


#: What every ``seed=`` takes, as NumPy's and SciPy's do.
Seed = Union[None, int, np.random.Generator]


def as_seed(name: str, value: object) -> Seed:
    """A random seed as NumPy and SciPy take one: ``None`` (fresh entropy), an integer >= 0
    (not a bool, not 1.5) or a ``numpy.random.Generator`` (its stream used, and advanced)."""
    if value is None or isinstance(value, np.random.Generator):
        return value
    if isinstance(value, np.random.RandomState):
        from ._errors import invalid

        raise invalid(
            name,
            "got a legacy RandomState; allowed: None, an integer >= 0 or a "
            "numpy.random.Generator (np.random.default_rng(...))",
        )
    return as_count(name, value, 0)


def random_generator(name: str, value: object) -> np.random.Generator:
    """The ``numpy.random.Generator`` a ``seed=`` argument stands for (see :func:`as_seed`)."""
    return np.random.default_rng(as_seed(name, value))


def as_choice(name: str, value: object, allowed: Sequence[str]) -> str:
    """One of the ``allowed`` strings, or ``InvalidOptionError`` naming ``name`` and them."""
    if isinstance(value, str) and value in allowed:
        return value
    from ._core import InvalidOptionError

    error = InvalidOptionError(
        f"{name}: got {value!r}, allowed: {', '.join(repr(a) for a in allowed)}"
    )
    error.argument = name
    error.batch_index = None
    raise error
