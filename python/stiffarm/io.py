"""Reading lab data: OptiTrack Motive's CSV export (the paper's tracker, Sec. V).

Motive writes a format row of ``key,value`` pairs (``Format Version``, ..., ``Rotation Type``,
``Length Units``, ...), a blank line, then header rows ``Type`` (``Rigid Body``, ``Marker``, ...),
``Name``, ``ID``, the ``Rotation``/``Position`` row and the axis row ``Frame, Time (Seconds), X,
Y, Z, W, X, Y, Z, ...``; then one row per frame. Quaternions are in the order X, Y, Z, W;
positions in the ``Length Units``; the frame is Motive's, Y up by default. A frame where the
rigid body was not tracked has empty cells.
"""

from __future__ import annotations

import csv
import os
from typing import List, NamedTuple, Optional, Union

import numpy as np

from . import _display
from ._errors import invalid

__all__ = ["MotiveTake", "read_motive_csv"]

_UNITS = {"meters": 1000.0, "centimeters": 10.0, "millimeters": 1.0}


class MotiveTake(NamedTuple):
    """One rigid body's track from a Motive CSV.

    Attributes:
        frame: ``(n,)`` Motive's frame numbers (int).
        time: ``(n,)`` s.
        position: ``(n, 3)`` mm, the rigid body's pivot in Motive's frame (Y up by default).
        quaternion: ``(n, 4)`` its orientation ``[w, x, y, z]`` (reordered from Motive's
            X, Y, Z, W).
        rigid_body: the rigid body's name.
        length_unit: the file's ``Length Units`` (positions are converted to mm).
    """

    frame: np.ndarray
    time: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    rigid_body: str
    length_unit: str

    __repr__ = _display.Summarised.__repr__
    _repr_html_ = _display.Summarised._repr_html_

    def _headline(self) -> str:
        return f"{self.rigid_body!r}, {len(self.frame)} frames, file in {self.length_unit}"

    def to_dataframe(self):
        """A pandas DataFrame with one row per frame: ``frame``, ``time`` (s), ``x, y, z``
        (mm) and ``qw, qx, qy, qz``. Needs pandas."""
        names = ("frame", "time", "position", "quaternion")
        return _display.dataframe(
            [(name, getattr(self, name)) for name in names], (len(self.frame),), "MotiveTake"
        )


def _label(row: List[str], label: str) -> bool:
    """Whether a header row is labelled ``label`` (Motive writes it in the first or second
    cell, depending on the version)."""
    return any(cell.strip() == label for cell in row[:2])


def read_motive_csv(
    path: Union[str, os.PathLike[str]],
    rigid_body: Optional[str] = None,
    missing: str = "raise",
) -> MotiveTake:
    """Read one rigid body's track from an OptiTrack Motive CSV export.

    Args:
        path: the CSV file.
        rigid_body: the rigid body's name; ``None`` when the file holds exactly one.
        missing: frames where the body was not tracked (empty cells): ``"raise"`` (default,
            a ``StiffarmError`` naming the first such frames) or ``"drop"`` (left out).

    Returns:
        a :class:`MotiveTake`: positions in mm, quaternions ``[w, x, y, z]``.

    Raises:
        StiffarmError: not a Motive CSV, an Euler export (``Rotation Type`` other than
            ``Quaternion``), unknown length units, no or several rigid bodies without a name,
            a missing name, or untracked frames with ``missing="raise"``.
    """
    if missing not in ("raise", "drop"):
        raise invalid("missing", f"got {missing!r}, allowed: 'raise', 'drop'")
    with open(path, newline="", encoding="utf-8-sig") as handle:
        rows = list(csv.reader(handle))
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise invalid("path", f"{path}: not a Motive CSV (its first cell is not 'Format Version')")
    first = [cell.strip() for cell in rows[0]]
    settings = dict(zip(first[0::2], first[1::2]))
    rotation = settings.get("Rotation Type", "")
    if rotation != "Quaternion":
        raise invalid(
            "path",
            f"{path}: Rotation Type is {rotation!r}; only quaternion exports are read (export "
            "again with Rotation Type = Quaternion: Euler angles lose the sign conventions)",
        )
    unit = settings.get("Length Units", "")
    if unit.lower() not in _UNITS:
        raise invalid("path", f"{path}: Length Units {unit!r}, allowed: {sorted(_UNITS)}")
    scale = _UNITS[unit.lower()]
    axis_index = next(
        (
            i
            for i, row in enumerate(rows)
            if len(row) > 1 and row[0].strip() == "Frame" and row[1].strip().startswith("Time")
        ),
        None,
    )
    if axis_index is None or axis_index < 4:
        raise invalid("path", f"{path}: no 'Frame, Time' header row after the Type/Name/ID rows")
    header = rows[axis_index - 4 : axis_index + 1]
    kinds, names, _, quantities, axes = [[cell.strip() for cell in row] for row in header]
    if not (_label(header[0], "Type") or "Rigid Body" in kinds):
        raise invalid("path", f"{path}: no 'Type' header row above the axis row")
    bodies = sorted({names[c] for c, kind in enumerate(kinds) if kind == "Rigid Body"})
    if not bodies:
        raise invalid("path", f"{path}: no rigid body in the file")
    if rigid_body is None:
        if len(bodies) > 1:
            raise invalid("rigid_body", f"the file holds {bodies}; name one")
        rigid_body = bodies[0]
    if rigid_body not in bodies:
        raise invalid("rigid_body", f"no rigid body {rigid_body!r}; the file holds {bodies}")

    def column(quantity: str, axis: str) -> int:
        for c, (kind, name, what, which) in enumerate(zip(kinds, names, quantities, axes)):
            if (kind, name, what, which) == ("Rigid Body", rigid_body, quantity, axis):
                return c
        raise invalid("path", f"{path}: rigid body {rigid_body!r} has no {quantity} {axis} column")

    rotation_columns = [column("Rotation", a) for a in ("W", "X", "Y", "Z")]
    position_columns = [column("Position", a) for a in ("X", "Y", "Z")]
    wanted = [0, 1] + rotation_columns + position_columns
    data = [row for row in rows[axis_index + 1 :] if any(cell.strip() for cell in row)]
    values = np.full((len(data), len(wanted)), np.nan)
    for r, row in enumerate(data):
        for k, c in enumerate(wanted):
            cell = row[c].strip() if c < len(row) else ""
            if cell:
                try:
                    values[r, k] = float(cell)
                except ValueError:
                    raise invalid(
                        "path", f"{path}: frame row {r}: {cell!r} is not a number"
                    ) from None
    untracked = np.isnan(values[:, 2:]).any(axis=1)
    if untracked.any() and missing == "raise":
        frames = values[untracked, 0]
        shown = ", ".join(str(int(f)) for f in frames[:5] if np.isfinite(f))
        raise invalid(
            "path",
            f"{path}: rigid body {rigid_body!r} is not tracked in {int(untracked.sum())} frames "
            f"(empty cells; first: {shown}); pass missing='drop' to leave them out",
        )
    values = values[~untracked]
    return MotiveTake(
        frame=values[:, 0].astype(int),
        time=values[:, 1],
        position=values[:, 6:9] * scale,
        quaternion=values[:, 2:6],
        rigid_body=rigid_body,
        length_unit=unit,
    )
