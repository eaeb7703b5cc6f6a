"""Short summaries of result objects for the REPL and Jupyter, and their table form.

A result prints as its type, a headline of key figures and one line per field: its shape, unit
and range (small arrays in full), never the raw arrays (a ``ControlResult`` of a long run holds
100,000 rows). ``_repr_html_`` gives the same as a table. ``to_dataframe`` lays a result with one
row per configuration, step or sample out as a pandas DataFrame (pandas is optional).
"""

from __future__ import annotations

import dataclasses
import html
import math
from typing import Any, Dict, Iterable, List, Sequence, Tuple

import numpy as np

#: Units of the fields, by name (the names are the same across result types).
UNITS: Dict[str, str] = {
    "position": "mm",
    "quaternion": "",
    "segment_tips": "mm",
    "segment_lengths": "mm",
    "tendon_force": "N",
    "energy": "N*mm",
    "potential": "N*mm",
    "spring_lengths": "mm",
    "spring_forces": "N",
    "position_by_stiffness": "mm per N/mm",
    "position_by_tendon_length": "mm/mm",
    "quaternion_by_stiffness": "per N/mm",
    "quaternion_by_tendon_length": "per mm",
    "tendon_force_by_stiffness": "N per N/mm",
    "tendon_force_by_tendon_length": "N/mm",
    "position_by_tip_force": "mm/N",
    "quaternion_by_tip_force": "per N",
    "tendon_force_by_tip_force": "N/N",
    "position_by_stiffness_stiffness": "mm per (N/mm)^2",
    "position_by_stiffness_tendon_length": "per N/mm",
    "position_by_tendon_length_tendon_length": "per mm",
    "position_stderr": "mm",
    "orientation_stderr": "rad",
    "marker_error": "mm",
    "stiffness": "N/mm",
    "stiffness_rate": "N/mm/s",
    "tendon_rate": "mm/s",
    "tendon_length": "mm",
    "error": "mm",
    "residual": "mm",
    "target": "mm",
    "time": "s",
    "t": "s",
    "boundary": "mm",
    "samples": "mm",
    "angles": "rad",
    "radius": "mm",
    "tip_force": "N",
}

#: Column names of a field's components in a table (as :meth:`Measurements.from_frame`
#: reads them); other fields' columns are ``name[i]``, ``name[i,j]``.
COMPONENTS: Dict[str, Tuple[str, ...]] = {
    "position": ("x", "y", "z"),
    "quaternion": ("qw", "qx", "qy", "qz"),
    "tip_force": ("fx", "fy", "fz"),
    "position_stderr": ("x_stderr", "y_stderr", "z_stderr"),
    "orientation_stderr": ("rx_stderr", "ry_stderr", "rz_stderr"),
    "boundary": ("x", "y", "z"),
    "samples": ("x", "y", "z"),
}

#: Longest text of one field's summary.
_WIDTH = 72


def _short(text: str, tail: str = "...") -> str:
    """``text`` cut to :data:`_WIDTH` characters, ending in ``tail`` where it was cut."""
    return text if len(text) <= _WIDTH else text[: _WIDTH - len(tail)] + tail


def _number(value: float) -> str:
    return f"{value:.4g}"


def describe(value: Any, unit: str = "") -> str:
    """One field's value in a few words, with its ``unit`` after the numbers: a scalar or a
    short array in full, a larger array as its shape and range (and how many entries are not
    finite), flags as a count."""
    units = f" {unit}" if unit else ""
    if value is None:
        return "None"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, str):
        return _short(repr(value), "...'")
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return _number(float(value)) + units
    if isinstance(value, np.ndarray):
        return _describe_array(value, units)
    if isinstance(value, dict):
        if all(isinstance(v, (int, float)) for v in value.values()) and len(value) <= 4:
            return ", ".join(f"{k} {_number(v)}" for k, v in value.items())
        return _short(
            f"{len(value)} entr{'y' if len(value) == 1 else 'ies'}: "
            + ", ".join(str(k) for k in value)
        )
    if isinstance(value, (list, tuple)):
        text = ", ".join(str(v) for v in value)
        if value and all(isinstance(v, str) for v in value) and len(text) <= _WIDTH:
            return text
        return f"{len(value)} item{'' if len(value) == 1 else 's'}"
    return _short(repr(value))


def _describe_array(array: np.ndarray, units: str) -> str:
    shape = "x".join(str(n) for n in array.shape) or "scalar"
    if array.dtype == bool:
        if array.ndim == 0:
            return str(bool(array))
        return f"({shape}) {int(array.sum())} of {array.size} true"
    if not np.issubdtype(array.dtype, np.number):
        return f"({shape}) {array.dtype}"
    if array.ndim == 0:
        return _number(float(array)) + units
    if array.size <= 4 and array.ndim == 1:
        return "[" + ", ".join(_number(float(v)) for v in array) + "]" + units
    if array.size == 0:
        return f"({shape}) empty"
    finite = np.isfinite(array)
    text = f"({shape})"
    if finite.any():
        values = array[finite]
        low, high = float(values.min()), float(values.max())
        text += f" {_number(low)}" if low == high else f" {_number(low)} .. {_number(high)}"
        text += units
    missing = array.size - int(finite.sum())
    if missing:
        text += f", {missing} not finite"
    return text


def text(
    kind: str,
    headline: str,
    fields: Iterable[Tuple[str, Any]],
) -> str:
    """``kind(headline)`` and one indented line per field: its summary and unit."""
    rows = list(fields)
    width = max((len(name) for name, _ in rows), default=0)
    lines = [f"{kind}({headline})" if headline else f"{kind}()"]
    for name, value in rows:
        lines.append(f"  {name.ljust(width)}  {describe(value, UNITS.get(name, ''))}")
    return "\n".join(lines)


def html_table(
    kind: str,
    headline: str,
    fields: Iterable[Tuple[str, Any]],
) -> str:
    """The same as :func:`text`, as an HTML table for Jupyter."""
    cells = "".join(
        "<tr>"
        + "".join(
            f"<td>{cell}</td>"
            for cell in (
                f"<code>{html.escape(name)}</code>",
                html.escape(describe(value)),
                html.escape(UNITS.get(name, "")),
            )
        )
        + "</tr>"
        for name, value in fields
    )
    caption = html.escape(f"{kind}: {headline}" if headline else kind)
    return (
        f"<table><caption style='text-align:left'><b>{caption}</b></caption>"
        "<thead><tr><th>field</th><th>value</th><th>unit</th></tr></thead>"
        f"<tbody>{cells}</tbody></table>"
    )


def html_of(result: Any) -> str:
    """The table of a result whose own one-line ``repr`` is its headline."""
    headline = repr(result)
    kind = type(result).__name__
    if headline.startswith(kind + "(") and headline.endswith(")"):
        headline = headline[len(kind) + 1 : -1]
    return html_table(kind, headline, field_items(result))


def shape_text(shape: Sequence[int]) -> str:
    """A batch shape for a headline: ``"one configuration"`` or ``"batch 66"``/``"batch 4x5"``."""
    if len(shape) == 0:
        return "one configuration"
    return "batch " + "x".join(str(n) for n in shape)


def dataframe(
    columns: Iterable[Tuple[str, Any]],
    batch: Sequence[int],
    owner: str,
) -> Any:
    """A DataFrame of one row per entry of ``batch`` (row-major; a MultiIndex for several batch
    axes): each field's trailing entries become columns (:data:`COMPONENTS` names, else
    ``name[i]``/``name[i,j]``); ``None`` fields are left out."""
    try:
        import pandas
    except ImportError as error:
        raise ImportError(f"{owner}.to_dataframe needs pandas: pip install pandas") from error
    batch = tuple(batch)
    rows = math.prod(batch)
    data: Dict[str, np.ndarray] = {}
    for name, value in columns:
        if value is None:
            continue
        trailing = np.shape(value)[len(batch) :]
        # The trailing size spelled out: an empty batch has no rows to infer it from.
        array = np.asarray(value).reshape(rows, math.prod(trailing))
        if not trailing:
            data[name] = array[:, 0]
            continue
        labels = COMPONENTS.get(name)
        if labels is None or len(trailing) != 1 or trailing[0] != len(labels):
            labels = tuple(
                f"{name}[{','.join(str(i) for i in index)}]" for index in np.ndindex(*trailing)
            )
        for column, label in enumerate(labels):
            data[label] = array[:, column]
    index: Any = None
    if len(batch) > 1:
        index = pandas.MultiIndex.from_tuples(list(np.ndindex(*batch)))
    return pandas.DataFrame(data, index=index)


def field_items(result: Any) -> List[Tuple[str, Any]]:
    """``(name, value)`` of a NamedTuple's or dataclass's public fields."""
    if dataclasses.is_dataclass(result):
        names = [f.name for f in dataclasses.fields(result)]
    else:
        names = list(result._fields)
    return [(name, getattr(result, name)) for name in names if not name.startswith("_")]


def batch_shape(result: Any, trailing: Dict[str, int]) -> Tuple[int, ...]:
    """The batch shape of a result whose field ``name`` has ``trailing[name]`` axes past it,
    read off the first field present (``outputs=`` may leave any field ``None``)."""
    for name, axes in trailing.items():
        value = getattr(result, name)
        if value is not None:
            shape = np.shape(value)
            return tuple(shape[: len(shape) - axes])
    return ()
