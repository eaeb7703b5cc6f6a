"""Measured samples of an arm, as a calibration takes them."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from .. import _display
from .._arrays import as_float_array
from .._errors import StiffarmError, invalid

#: ``Measurements.from_frame``'s default column names, by field.
DEFAULT_COLUMNS: Dict[str, Union[str, Sequence[str]]] = {
    "tendon_length": "tendon_length",
    "position": ("x", "y", "z"),
    "quaternion": ("qw", "qx", "qy", "qz"),
    "tendon_force": "tendon_force",
    "tip_force": ("fx", "fy", "fz"),
    "marker_error": "marker_error",
}

_WIDTHS = {"position": 3, "quaternion": 4, "tip_force": 3}
_FIELDS = (
    "tendon_length",
    "position",
    "quaternion",
    "tendon_force",
    "tip_force",
    "marker_error",
)
#: A frame is flagged where its mean marker error exceeds this many times its take's median
#: (Motive's error on a mislabelled frame is 10-25x its median; a good frame's stays within
#: about 2x) ...
MARKER_ERROR_RATIO = 5.0
#: ... and this many mm (below it an error is a tracker's resolution, whatever the median:
#: a take whose median is 0.01 mm is not mislabelled at 0.06 mm).
MARKER_ERROR_FLOOR = 0.1


def _samples(name: str, value: ArrayLike, count: int, width: Optional[int]) -> np.ndarray:
    array = as_float_array(name, value)
    shape = (count,) if width is None else (count, width)
    if array.shape != shape:
        expected = f"({count},)" if width is None else f"({count}, {width})"
        raise invalid(name, f"expected shape {expected} (one row per sample), got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise invalid(name, f"sample {row} is not finite ({array[row]!r})")
    array = array.copy()
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Measurements:
    """Samples of one arm at one stiffness setting, in the tracker's frame.

    Every field holds one row per sample; only ``tendon_length`` is required.

    Attributes:
        tendon_length: ``(n,)`` mm, as the tendon's encoder reads it (its zero may be off:
            a calibration can fit the offset).
        position: ``(n, 3)`` the tracked point (mm) in the tracker's frame, or None.
        quaternion: ``(n, 4)`` the tracked body's orientation ``[w, x, y, z]`` in the
            tracker's frame, or None. Stored as given; rows far from unit norm, or that look
            like ``[x, y, z, w]``, are warned about.
        tendon_force: ``(n,)`` the tendon's tension, N (positive; a slack tendon's noisy
            readings may dip below 0), or None.
        tip_force: ``(n, 3)`` a known force on the end effector (N, tracker's frame), or None.
        marker_error: ``(n,)`` the tracker's own per-frame fit error of the tracked body, mm
            (>= 0; Motive's Mean Marker Error, which :func:`stiffarm.io.read_motive_csv`
            reads), or None. :func:`stiffarm.calibrate` leaves out the frames
            :meth:`flagged_frames` flags.

    Positions whose spread looks like metres (under 1 mm over all samples, every coordinate
    under 5 in size) are warned about: the library works in mm. So are marker errors whose
    median is below 0.005 mm (metres: a tracker's error of 0.1-1 mm is 1e-4-1e-3 m; no
    optical tracker fits its markers to 5 micrometres).
    """

    tendon_length: np.ndarray
    position: Optional[np.ndarray] = None
    quaternion: Optional[np.ndarray] = None
    tendon_force: Optional[np.ndarray] = None
    tip_force: Optional[np.ndarray] = None
    marker_error: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        tendon = as_float_array("tendon_length", self.tendon_length)
        if tendon.ndim != 1 or tendon.size == 0:
            raise invalid(
                "tendon_length", f"expected shape (n_samples,) with n >= 1, got {tendon.shape}"
            )
        count = tendon.size
        object.__setattr__(self, "tendon_length", _samples("tendon_length", tendon, count, None))
        for name in _FIELDS[1:]:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _samples(name, value, count, _WIDTHS.get(name)))
        if self.marker_error is not None and (self.marker_error < 0).any():
            row = int(np.argmax(self.marker_error < 0))
            raise invalid(
                "marker_error",
                f"sample {row} is {float(self.marker_error[row]):g} mm, allowed: a distance "
                ">= 0 mm",
            )
        self._warn_implausible()

    def _warn_implausible(self) -> None:
        if self.tendon_force is not None and np.median(self.tendon_force) < 0:
            # A noisy load cell reads a little below 0 at a slack tendon; mostly negative
            # readings are a sign convention (the library's tension is positive).
            warnings.warn(
                "tendon_force: most samples are negative; the library's tendon tension is "
                "positive (a tendon only pulls): flip the sign if your load cell reads "
                "tension as negative",
                UserWarning,
                stacklevel=3,
            )
        if self.position is not None and len(self.position) > 1:
            spread = float(np.ptp(self.position, axis=0).max())
            if spread < 1.0 and float(np.abs(self.position).max()) < 5.0:
                warnings.warn(
                    f"position: the samples span only {spread:.3g} and stay within 5 of the "
                    "origin; they look like metres, and the library works in mm (multiply by "
                    "1000)",
                    UserWarning,
                    stacklevel=3,
                )
        if self.quaternion is not None:
            norms = np.linalg.norm(self.quaternion, axis=1)
            if np.abs(norms - 1.0).max() > 1e-3:
                warnings.warn(
                    f"quaternion: norms from {norms.min():.4g} to {norms.max():.4g}, not unit",
                    UserWarning,
                    stacklevel=3,
                )
            # [x, y, z, w] read as [w, x, y, z]: a small rotation's w (near 1) lands last.
            first, last = np.abs(self.quaternion[:, 0]), np.abs(self.quaternion[:, 3])
            if np.median(last) > 0.9 and np.median(first) < 0.5:
                warnings.warn(
                    "quaternion: the last component is near 1 and the first small in most "
                    "samples; these look like [x, y, z, w] (the order Motive and ROS use) of "
                    "a body near the tracker's axes, not the library's [w, x, y, z]: reorder "
                    "with q[:, [3, 0, 1, 2]] (a body turned half a turn about z looks so in "
                    "either order: calibrate tells them apart by the fitted arm)",
                    UserWarning,
                    stacklevel=3,
                )
        if self.marker_error is not None and np.median(self.marker_error) < 0.005:
            warnings.warn(
                f"marker_error: the median is {np.median(self.marker_error):.3g}, below any "
                "optical tracker's 0.005 mm; it looks like metres (Motive writes the file's "
                "length units), and the library works in mm (multiply by 1000)",
                UserWarning,
                stacklevel=3,
            )

    def flagged_frames(self) -> np.ndarray:
        """``(n,)`` bool: the frames whose ``marker_error`` is more than
        :data:`MARKER_ERROR_RATIO` (5) times the median over these samples and above
        :data:`MARKER_ERROR_FLOOR` (0.1 mm); all False without ``marker_error``.

        Such a frame is a mislabel (a marker taken for another, or a stray reflection taken
        for a marker), not a noisier measurement: the tracker solved the body's pose from the
        wrong points, so the pose is off by up to the markers' spacing. A calibration leaves
        these frames out rather than down-weights them, since no weight makes a wrong pose
        right. The median is robust as long as fewer than half the frames are mislabelled."""
        if self.marker_error is None:
            return np.zeros(len(self), dtype=bool)
        return self.marker_error > self._marker_error_limit()

    def _marker_error_limit(self) -> float:
        """The marker error (mm) above which :meth:`flagged_frames` flags a frame."""
        assert self.marker_error is not None
        return max(MARKER_ERROR_RATIO * float(np.median(self.marker_error)), MARKER_ERROR_FLOOR)

    def __len__(self) -> int:
        return int(self.tendon_length.size)

    def __repr__(self) -> str:
        kinds = [name for name in _FIELDS[1:] if getattr(self, name) is not None]
        low, high = float(self.tendon_length.min()), float(self.tendon_length.max())
        return (
            f"Measurements({len(self)} samples, tendon {low:g}-{high:g} mm, "
            f"measured: {', '.join(kinds) or 'nothing but the tendon'})"
        )

    def _repr_html_(self) -> str:
        return _display.html_of(self)

    @classmethod
    def from_frame(
        cls, frame: Any, columns: Optional[Dict[str, Union[str, Sequence[str]]]] = None
    ) -> Measurements:
        """Measurements from a pandas DataFrame (or any mapping of column name to array).

        ``columns`` maps a field to its column name (``tendon_length``, ``tendon_force``) or
        names (``position``: x, y, z; ``quaternion``: w, x, y, z; ``tip_force``: x, y, z),
        overriding :data:`DEFAULT_COLUMNS` (``"tendon_length"``, ``("x", "y", "z")``,
        ``("qw", "qx", "qy", "qz")``, ``"tendon_force"``, ``("fx", "fy", "fz")``,
        ``"marker_error"``). A field
        whose columns are all absent is None; partly present is an error.

        Raises:
            StiffarmError: naming ``frame`` where it is no table (None, a list) or a column
                holds no numbers (text, even text that reads as a number; None; several
                values per row; another length than the others), naming ``columns`` where
                an override is no field's or has the wrong number of names.
        """
        names = _column_names(columns)
        if not (hasattr(frame, "keys") and hasattr(frame, "__getitem__")):
            raise invalid(
                "frame",
                "expected a pandas DataFrame or a mapping of column name to values, got "
                f"{type(frame).__name__}",
            )
        available = set(frame.keys())
        values: Dict[str, Any] = {}
        count: Optional[int] = None
        for field_name, column in names.items():
            wanted = [column] if isinstance(column, str) else list(column)
            present = [c for c in wanted if c in available]
            if not present:
                if field_name == "tendon_length":
                    raise invalid("columns", f"no column {column!r} for tendon_length")
                continue
            if len(present) != len(wanted):
                missing = [c for c in wanted if c not in available]
                raise invalid("columns", f"{field_name}: columns {missing} are missing")
            arrays = []
            for c in wanted:
                array = _column(frame, c)
                if count is not None and array.size != count:
                    raise invalid(
                        "frame",
                        f"column {c!r} has {array.size} rows, the columns before it {count}",
                    )
                count = array.size
                arrays.append(array)
            stacked = np.column_stack(arrays)
            values[field_name] = stacked[:, 0] if isinstance(column, str) else stacked
        return cls(**values)

    def _take(self, start: int, stop: int) -> Measurements:
        """Samples ``start:stop`` as views, unchecked (they were checked whole): pieces of a
        calibration's samples, so that per-sample derivatives need not exist for all of them
        at once."""
        return self._rows(slice(start, stop))

    def _rows(self, rows: Union[slice, np.ndarray]) -> Measurements:
        """The samples ``rows`` selects (a slice: views; a mask: copies), unchecked."""
        return _unchecked(
            **{
                name: None if getattr(self, name) is None else getattr(self, name)[rows]
                for name in _FIELDS
            }
        )

    def to_dataframe(self, columns: Optional[Dict[str, Union[str, Sequence[str]]]] = None) -> Any:
        """The same as :meth:`to_frame` (the name every result's table form has)."""
        return self.to_frame(columns)

    def to_frame(self, columns: Optional[Dict[str, Union[str, Sequence[str]]]] = None) -> Any:
        """A pandas DataFrame with the measured fields under ``columns`` (as in
        :meth:`from_frame`); needs pandas."""
        try:
            import pandas
        except ImportError as error:  # pragma: no cover - pandas is optional
            raise ImportError("Measurements.to_frame needs pandas: pip install pandas") from error
        names = {**DEFAULT_COLUMNS, **(columns or {})}
        data: Dict[str, np.ndarray] = {}
        for field_name, column in names.items():
            value = getattr(self, field_name)
            if value is None:
                continue
            if isinstance(column, str):
                data[column] = value
            else:
                for index, name in enumerate(column):
                    data[name] = value[:, index]
        return pandas.DataFrame(data)


def _unchecked(**fields: Optional[np.ndarray]) -> Measurements:
    """A :class:`Measurements` of ``fields`` as given: no checks, no copies, no warnings (for
    the library's own placeholders and pieces of checked samples)."""
    out = object.__new__(Measurements)
    for name in _FIELDS:
        object.__setattr__(out, name, fields.get(name))
    return out


def _column_names(
    columns: Optional[Dict[str, Union[str, Sequence[str]]]],
) -> Dict[str, Union[str, Sequence[str]]]:
    """:data:`DEFAULT_COLUMNS` with ``columns``' overrides, each checked: one name for
    ``tendon_length`` and ``tendon_force``, as many names as components for the others."""
    if columns is None:
        return dict(DEFAULT_COLUMNS)
    if not isinstance(columns, Mapping):
        raise invalid(
            "columns",
            "expected a dict of field to column name(s) such as {'tendon_length': 'enc'}, got "
            f"{type(columns).__name__}",
        )
    unknown = set(columns) - set(DEFAULT_COLUMNS)
    if unknown:
        raise invalid(
            "columns", f"unknown fields {sorted(unknown, key=str)}; allowed {list(DEFAULT_COLUMNS)}"
        )
    for field_name, column in columns.items():
        width = _WIDTHS.get(field_name)
        if width is None:
            if not isinstance(column, str):
                raise invalid("columns", f"{field_name}: expected one column name, got {column!r}")
        elif (
            isinstance(column, str)
            or not isinstance(column, (list, tuple))
            or len(column) != width
            or not all(isinstance(c, str) for c in column)
        ):
            raise invalid("columns", f"{field_name}: expected {width} column names, got {column!r}")
    return {**DEFAULT_COLUMNS, **columns}


def _column(frame: Any, name: str) -> np.ndarray:
    """One column of ``frame`` as float64 ``(n,)``, or ``StiffarmError`` naming ``frame``
    and the column: text (even text that reads as a number: a column of it is a header row
    or a unit read as data), missing values as None, several values per row."""
    raw = np.asarray(frame[name])
    if raw.dtype.kind in "OSU" and any(isinstance(item, (str, bytes)) for item in raw.flat):
        text = next(item for item in raw.flat if isinstance(item, (str, bytes)))
        shown = text.decode(errors="replace") if isinstance(text, bytes) else str(text)
        raise invalid(
            "frame",
            f"column {name!r}: holds text (such as {shown!r}), expected real numbers: convert "
            "it first (pandas.to_numeric) or drop the rows that are not samples",
        )
    try:
        array = as_float_array("frame", raw)
    except StiffarmError as error:
        reason = str(error).split(": ", 1)[-1]
        raise invalid("frame", f"column {name!r}: {reason}") from None
    if array.ndim != 1:
        raise invalid(
            "frame", f"column {name!r}: expected one number per row, got shape {array.shape}"
        )
    return array
