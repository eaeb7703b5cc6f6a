"""Reading lab data: OptiTrack Motive's CSV export (the paper's tracker, Sec. V), and an
encoder log's clock aligned with a take's.

Motive writes a format row of ``key,value`` pairs (``Format Version``, ..., ``Rotation Type``,
``Length Units``, ...), a blank line, then header rows ``Type`` (``Rigid Body``, ``Marker``, ...),
``Name``, ``ID``, the ``Rotation``/``Position`` row and the axis row ``Frame, Time (Seconds), X,
Y, Z, W, X, Y, Z, ...``; then one row per frame. Quaternions are in the order X, Y, Z, W;
positions in the ``Length Units``; the frame is Motive's, Y up by default. A frame where the
rigid body was not tracked has empty cells. A rigid body's columns may also hold its ``Mean
Marker Error`` (an empty axis cell) and be followed by its markers' (``Rigid Body Marker``:
Position X, Y, Z and ``Marker Quality``; ``Marker``: Position X, Y, Z), named ``body:marker``.
"""

from __future__ import annotations

import codecs
import csv
import io
import math
import os
import warnings
from typing import Dict, List, Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from . import _rotations as rot
from ._arrays import as_choice, as_float_array, as_real
from ._errors import invalid
from ._results import ClockAlignment, MotiveTake
from .calibration._priors import Prior

__all__ = [
    "ClockAlignment",
    "MotiveTake",
    "align_clock",
    "read_motive_csv",
    "registration_from_body",
]

_UNITS = {"meters": 1000.0, "centimeters": 10.0, "millimeters": 1.0}


def _label(row: List[str], label: str) -> bool:
    """Whether a header row is labelled ``label`` (Motive writes it in the first or second
    cell, depending on the version)."""
    return any(cell.strip() == label for cell in row[:2])


def _as_path(path: object) -> str:
    """``path`` as a file name (str), or ``StiffarmError`` naming ``path``: a ``str`` or an
    ``os.PathLike`` of one. Integers (which ``open`` reads as file descriptors: ``0`` is stdin),
    ``None``, bytes and other objects are refused, and so is text with line breaks that names no
    file (a file's content passed for its path)."""
    name = path
    if isinstance(path, os.PathLike):
        try:
            name = os.fspath(path)
        except TypeError:
            name = None
    if not isinstance(name, str):
        got = type(path).__name__
        if isinstance(path, (bool, np.bool_)):
            hint = ""
        elif isinstance(path, (int, np.integer)):
            hint = " (an integer would be read as an open file descriptor; 0 is stdin)"
        elif isinstance(path, (bytes, bytearray)) or isinstance(name, bytes):
            hint = " (decode a bytes file name with os.fsdecode; write a file's content to a file)"
        else:
            hint = ""
        raise invalid("path", f"expected a file path (str or os.PathLike[str]), got {got}{hint}")
    if "\x00" in name:
        raise invalid("path", "a file path cannot contain a NUL character")
    if ("\n" in name or "\r" in name) and not os.path.exists(name):
        raise invalid(
            "path",
            "got text that looks like the CSV's content, not a file path: write it to a file "
            "and pass the file's path",
        )
    return name


_BOMS = (  # UTF-32 first: its little-endian mark starts with UTF-16's
    (codecs.BOM_UTF32_LE, "utf-32-le", "UTF-32"),
    (codecs.BOM_UTF32_BE, "utf-32-be", "UTF-32"),
    (codecs.BOM_UTF8, "utf-8", "UTF-8"),
    (codecs.BOM_UTF16_LE, "utf-16-le", "UTF-16"),
    (codecs.BOM_UTF16_BE, "utf-16-be", "UTF-16"),
)


def _decode(data: bytes, name: str) -> str:
    """The text of a Motive export. A byte-order mark decides (UTF-8, UTF-16 or UTF-32; Motive
    on Windows may write UTF-16); without one, a file starting ``Format Version`` in UTF-16 is
    read as such; otherwise UTF-8 if the bytes are valid UTF-8, else Windows-1252 (Motive's
    ANSI code page for non-ASCII body names), else Latin-1 (which decodes any bytes)."""
    for bom, codec, label in _BOMS:
        if data.startswith(bom):
            try:
                return data[len(bom) :].decode(codec)
            except UnicodeDecodeError as error:
                raise invalid(
                    "path",
                    f"{name}: starts with a {label} byte-order mark but byte "
                    f"{len(bom) + error.start} is not {label} ({error.reason}); export the "
                    "file again",
                ) from None
    for codec in ("utf-16-le", "utf-16-be"):
        if data.startswith("Format Version".encode(codec)):
            try:
                return data.decode(codec)
            except UnicodeDecodeError as error:
                raise invalid(
                    "path",
                    f"{name}: looks like UTF-16 without a byte-order mark but byte {error.start} "
                    f"is not UTF-16 ({error.reason}); export the file again",
                ) from None
    for codec in ("utf-8", "cp1252"):
        try:
            return data.decode(codec)
        except UnicodeDecodeError:
            pass
    return data.decode("latin-1")


def _cell(row: List[str], column: int) -> str:
    return row[column].strip() if column < len(row) else ""


def _number(text: str, where: str) -> float:
    """A finite number from a cell's text, or ``StiffarmError`` naming ``where`` (the file, line
    and column): ``nan`` and ``inf`` are refused (Motive leaves an untracked cell empty)."""
    if not text:
        raise invalid("path", f"{where}: the cell is empty, allowed: a finite number")
    try:
        value = float(text)
    except ValueError:
        raise invalid("path", f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise invalid("path", f"{where}: got {text!r}, allowed: a finite number")
    return value


def _frame_number(text: str, where: str) -> int:
    """Motive's frame number from a cell's text: an integer (``12`` or ``12.0``) within int64."""
    if not text:
        raise invalid("path", f"{where}: the frame number is empty, allowed: an integer")
    try:
        value: Optional[int] = int(text)
    except ValueError:  # not integer text: "12.0" is still a frame number, "12.5" is not
        value = None
    if value is None:
        number = _number(text, where)
        if not number.is_integer():
            raise invalid("path", f"{where}: got {text!r}, allowed: an integer frame number")
        value = int(number)
    if not -(2**63) <= value < 2**63:
        raise invalid("path", f"{where}: frame number {text!r} is beyond int64's range")
    return value


def read_motive_csv(
    path: Union[str, os.PathLike[str]],
    rigid_body: Optional[str] = None,
    missing: str = "raise",
) -> MotiveTake:
    """Read one rigid body's track from an OptiTrack Motive CSV export.

    The file may be UTF-8 or UTF-16 (with or without a byte-order mark), UTF-32 (with one),
    Windows-1252 or Latin-1: Motive on Windows writes non-ASCII body names in
    either. Every cell read is checked: frame numbers are integers, times (s) and the
    quaternion's components finite numbers, positions finite once converted to mm; an
    untracked frame is one with empty cells.

    Args:
        path: the CSV file: a ``str`` or ``os.PathLike`` (not an open file, not a file
            descriptor, not bytes).
        rigid_body: the rigid body's name; ``None`` when the file holds exactly one.
        missing: frames where the body was not tracked (empty cells): ``"raise"`` (default,
            a ``StiffarmError`` naming the first such frames) or ``"drop"`` (left out).

    Besides the pose it keeps what Motive writes of the body's fit (each may be absent from
    an export, and empty in a tracked frame, read as NaN): the ``Mean Marker Error`` column
    (the mean distance of the body's markers from where its definition puts them, in mm:
    Motive's own mislabel signal, many times its median on a mislabelled frame), the
    ``Marker`` columns of the body's labelled markers (named ``rigid_body:...``, as seen) and
    its ``Rigid Body Marker`` columns (where the definition puts each at the solved pose) with
    their ``Marker Quality``. Unlabelled markers, other bodies' and a marker without all of
    Position X, Y, Z are not read.

    Returns:
        a :class:`MotiveTake`: positions in mm, quaternions ``[w, x, y, z]``, at least one
        frame; ``marker_error`` mm (None without the column), ``markers``,
        ``body_markers`` (mm) and ``marker_quality`` by marker name.

    Raises:
        StiffarmError: ``path`` not a path; not a Motive CSV, an Euler export (``Rotation
            Type`` other than ``Quaternion``), unknown length units, a header row (Name,
            Rotation/Position, axis) shorter than the Type row or a rigid body without a
            name, no or several rigid bodies without ``rigid_body``, an unknown name, two
            rigid bodies of that name, no frame rows; a cell that is not a finite number (a
            frame number that is not an integer, a position beyond float64 in mm), naming its
            line and column, in the marker columns too; untracked frames with
            ``missing="raise"``, or every frame untracked.
        OSError: the file cannot be read (``FileNotFoundError``, ...).
    """
    name = _as_path(path)
    if rigid_body is not None and not isinstance(rigid_body, str):
        raise invalid(
            "rigid_body",
            f"expected a rigid body's name (str) or None, got {type(rigid_body).__name__}",
        )
    missing = as_choice("missing", missing, ("raise", "drop"))
    with open(name, "rb") as handle:
        text = _decode(handle.read(), name)
    reader = csv.reader(io.StringIO(text, newline=""))
    rows: List[List[str]] = []
    lines: List[int] = []  # the file's line number (1-based) where each row ends
    try:
        for row in reader:
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as error:
        raise invalid("path", f"{name} near line {reader.line_num}: not CSV ({error})") from None
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise invalid("path", f"{name}: not a Motive CSV (its first cell is not 'Format Version')")
    first = [cell.strip() for cell in rows[0]]
    settings = dict(zip(first[0::2], first[1::2]))
    rotation = settings.get("Rotation Type", "")
    if rotation != "Quaternion":
        raise invalid(
            "path",
            f"{name}: Rotation Type is {rotation!r}; only quaternion exports are read (export "
            "again with Rotation Type = Quaternion: Euler angles lose the sign conventions)",
        )
    unit = settings.get("Length Units", "")
    if unit.lower() not in _UNITS:
        raise invalid("path", f"{name}: Length Units {unit!r}, allowed: {sorted(_UNITS)}")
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
        raise invalid("path", f"{name}: no 'Frame, Time' header row after the Type/Name/ID rows")
    header = rows[axis_index - 4 : axis_index + 1]
    kinds, names, ids, quantities, axes = [[cell.strip() for cell in row] for row in header]
    if not (_label(header[0], "Type") or "Rigid Body" in kinds):
        raise invalid("path", f"{name}: no 'Type' header row above the axis row")
    body_columns = [c for c, kind in enumerate(kinds) if kind == "Rigid Body"]
    if not body_columns:
        raise invalid("path", f"{name}: no rigid body in the file")
    last = body_columns[-1]
    type_line = lines[axis_index - 4]
    needed = (
        (1, "Name", names),
        (3, "Rotation/Position", quantities),
        (4, "axis (Frame, Time, X, Y, Z, ...)", axes),
    )
    for offset, label, cells in needed:
        if len(cells) <= last:
            raise invalid(
                "path",
                f"{name} line {lines[axis_index - 4 + offset]}: the {label} row has "
                f"{len(cells)} cells but the Type row (line {type_line}) has a Rigid Body "
                f"column at column {last + 1}; every header row needs a cell per column",
            )
    unnamed = next((c for c in body_columns if not names[c]), None)
    if unnamed is not None:
        raise invalid(
            "path",
            f"{name} line {lines[axis_index - 3]}, column {unnamed + 1}: a Rigid Body column "
            "with no name in the Name row",
        )
    bodies = sorted({names[c] for c in body_columns})
    if rigid_body is None:
        if len(bodies) > 1:
            raise invalid("rigid_body", f"the file holds {bodies}; name one")
        rigid_body = bodies[0]
    if rigid_body not in bodies:
        raise invalid("rigid_body", f"no rigid body {rigid_body!r}; the file holds {bodies}")

    def column(quantity: str, axis: str) -> int:
        found = [
            c
            for c in body_columns
            if (names[c], quantities[c], axes[c]) == (rigid_body, quantity, axis)
        ]
        if not found:
            raise invalid(
                "path", f"{name}: rigid body {rigid_body!r} has no {quantity} {axis} column"
            )
        if len(found) > 1:
            shown = ", ".join(
                f"{c + 1} (ID {ids[c] if c < len(ids) and ids[c] else '?'})" for c in found
            )
            raise invalid(
                "path",
                f"{name}: {len(found)} rigid bodies are named {rigid_body!r} (their {quantity} "
                f"{axis} columns: {shown}); rigid bodies are picked by name: rename one in "
                "Motive and export again, or delete the other's columns",
            )
        return found[0]

    rotation_columns = [column("Rotation", a) for a in ("W", "X", "Y", "Z")]
    position_columns = [column("Position", a) for a in ("X", "Y", "Z")]
    wanted = rotation_columns + position_columns
    error_columns = [
        c
        for c, kind in enumerate(kinds)
        if kind == "Rigid Body"
        and names[c] == rigid_body
        and c < len(quantities)
        and quantities[c] == "Mean Marker Error"
    ]
    extra = _marker_columns(kinds, names, quantities, axes, rigid_body)
    data = [
        (line, row)
        for line, row in zip(lines[axis_index + 1 :], rows[axis_index + 1 :])
        if any(cell.strip() for cell in row)
    ]
    if not data:
        raise invalid(
            "path", f"{name}: no frame rows after the axis header row (line {lines[axis_index]})"
        )
    frame = np.empty(len(data), dtype=np.int64)
    time = np.empty(len(data))
    values = np.full((len(data), len(wanted)), np.nan)
    # The marker error and the markers may be empty in a tracked frame (a marker hidden):
    # NaN there, never a reason to drop the frame.
    optional = error_columns[:1] + [c for _, _, cells in extra for c in cells]
    optional_values = np.full((len(data), len(optional)), np.nan)
    width = len(rows[axis_index])
    for r, (line, row) in enumerate(data):
        # A row longer than the header (an unquoted decimal comma, say) shifts every column
        # after the extra cell: no value of it can be trusted.
        if len(row) > width and any(cell.strip() for cell in row[width:]):
            raise invalid(
                "path",
                f"{name} line {line}: {len(row)} cells, more than the {width} of the axis "
                f"header row (line {lines[axis_index]}): a cell split in two (a decimal comma?) "
                "shifts every column after it",
            )
        frame[r] = _frame_number(_cell(row, 0), f"{name} line {line}, column 1 (Frame)")
        time[r] = _number(_cell(row, 1), f"{name} line {line}, column 2 (Time)")
        for k, c in enumerate(wanted):
            cell = _cell(row, c)
            if cell:
                where = f"{name} line {line}, column {c + 1} ({quantities[c]} {axes[c]})"
                value = _number(cell, where)
                if k >= 4 and not math.isfinite(value * scale):
                    raise invalid(
                        "path",
                        f"{where}: {cell} {unit} is beyond float64's range in mm, allowed: "
                        "a finite position",
                    )
                values[r, k] = value
        for k, c in enumerate(optional):
            cell = _cell(row, c)
            if cell:
                label = " ".join(part for part in (names[c], quantities[c], axes[c]) if part)
                where = f"{name} line {line}, column {c + 1} ({label})"
                value = _number(cell, where)
                if quantities[c] != "Marker Quality" and not math.isfinite(value * scale):
                    raise invalid("path", f"{where}: {cell} {unit} is beyond float64's range in mm")
                optional_values[r, k] = value
    untracked = np.isnan(values).any(axis=1)
    if untracked.all():
        raise invalid(
            "path",
            f"{name}: rigid body {rigid_body!r} is not tracked in any of the file's {len(data)} "
            f"frames (empty cells); no sample to read, with missing={missing!r} or otherwise",
        )
    if untracked.any() and missing == "raise":
        shown = ", ".join(str(f) for f in frame[untracked][:5])
        raise invalid(
            "path",
            f"{name}: rigid body {rigid_body!r} is not tracked in {int(untracked.sum())} frames "
            f"(empty cells; first: {shown}); pass missing='drop' to leave them out",
        )
    kept = ~untracked
    optional_values = optional_values[kept]
    at = len(error_columns[:1])
    groups: Dict[str, Dict[str, np.ndarray]] = {"Marker": {}, "Rigid Body Marker": {}, "": {}}
    for kind, marker, cells in extra:
        groups[kind][marker] = optional_values[:, at : at + len(cells)]
        at += len(cells)
    quality = {marker: q[:, 0] for marker, q in groups[""].items()}
    return MotiveTake(
        frame=frame[kept],
        time=time[kept],
        position=values[kept, 4:7] * scale,
        quaternion=values[kept, 0:4],
        rigid_body=rigid_body,
        length_unit=unit,
        marker_error=optional_values[:, 0] * scale if error_columns else None,
        markers={m: p * scale for m, p in groups["Marker"].items()},
        body_markers={m: p * scale for m, p in groups["Rigid Body Marker"].items()},
        marker_quality=quality,
    )


def _marker_columns(
    kinds: List[str],
    names: List[str],
    quantities: List[str],
    axes: List[str],
    rigid_body: str,
) -> List[Tuple[str, str, List[int]]]:
    """The rigid body's marker columns as ``(kind, marker name, columns)``: each ``Marker``
    (the labelled marker as seen) and ``Rigid Body Marker`` (where the body's definition puts
    it at the solved pose) of a name ``rigid_body:...`` with its Position X, Y, Z columns, and
    kind ``""`` for a rigid-body marker's ``Marker Quality`` column."""
    prefix = f"{rigid_body}:"
    found: Dict[Tuple[str, str], Dict[str, int]] = {}
    for c, kind in enumerate(kinds):
        if kind not in ("Marker", "Rigid Body Marker") or c >= len(names):
            continue
        if not names[c].startswith(prefix) or c >= len(quantities):
            continue
        if quantities[c] == "Position" and c < len(axes) and axes[c] in ("X", "Y", "Z"):
            found.setdefault((kind, names[c]), {}).setdefault(axes[c], c)
        elif quantities[c] == "Marker Quality":
            found.setdefault(("", names[c]), {}).setdefault("quality", c)
    out: List[Tuple[str, str, List[int]]] = []
    for (kind, marker), cells in found.items():
        if kind == "":
            out.append((kind, marker, [cells["quality"]]))
            continue
        if all(a in cells for a in ("X", "Y", "Z")):  # (a marker cut short is not read)
            out.append((kind, marker, [cells[a] for a in ("X", "Y", "Z")]))
    return out


def _times(name: str, value: object) -> np.ndarray:
    """Sample times (s): 1-D, finite, strictly increasing, at least 4."""
    times = as_float_array(name, value)
    if times.ndim != 1 or times.size < 4:
        raise invalid(name, f"expected s of shape (n,) with n >= 4, got shape {times.shape}")
    if not np.all(np.isfinite(times)):
        raise invalid(name, f"sample {int(np.argmin(np.isfinite(times)))} is not finite")
    steps = np.diff(times)
    if np.any(steps <= 0):
        at = int(np.argmax(steps <= 0)) + 1
        raise invalid(name, f"sample {at} is not after the one before it: times must increase")
    return times


def _track(name: str, value: object, count: int, width: Optional[int]) -> np.ndarray:
    array = as_float_array(name, value)
    shape = (count,) if width is None else (count, width)
    if array.shape != shape:
        raise invalid(name, f"expected shape {shape} (one row per time), got {array.shape}")
    if not np.all(np.isfinite(array)):
        row = int(np.argwhere(~np.isfinite(array))[0][0])
        raise invalid(name, f"sample {row} is not finite (drop untracked frames first)")
    return array


#: Coarse offsets tried at most; the best is refined on a grid a tenth of a frame fine.
_COARSE = 4000
#: Frames the coarse search correlates at most (every k-th).
_FRAMES = 2000
#: A peak is clear where every other leaves this many times its unexplained variance.
_CLEAR = 2.0


def align_clock(
    log_time: object,
    tendon_length: object,
    take_time: object,
    position: object,
    *,
    guess: float = 0.0,
    max_offset: Optional[float] = None,
) -> ClockAlignment:
    """The offset between an encoder log's clock and a motion-capture take's, from the
    motion itself: the tendon length is cross-correlated with the tip's motion.

    The score of an offset ``d`` is the multiple correlation of the log's tendon length
    (linearly interpolated at the take's times minus ``d``) with the features ``x, y, z,
    |p - mean|^2`` of the tracked point ``p``: a tendon sweep moves the tip towards and away
    from the base, and the squared distance from any fixed point (the base, wherever it is in
    the tracker's frame) is linear in these features, so no registration, sign or scale
    needs to be known. Offsets are tried on a grid (at most 4,000 points, no coarser than a
    frame) over every offset within ``max_offset`` of ``guess`` where the records overlap by
    at least half the shorter; the best is refined on a grid a tenth of the take's frame
    fine, then by a parabola through its neighbours.

    A motion that repeats (a periodic sweep) correlates as well one period away:
    ``runner_up`` says so and ``status`` is ``"ambiguous"`` (with a warning); narrow
    ``max_offset`` below half a period around a ``guess``, or start the log with a sync
    event the take sees too (a quick tug on the tendon before the sweep), which only the
    right offset lines up.

    Args:
        log_time: ``(m,)`` s, the encoder log's times on its own clock, increasing.
        tendon_length: ``(m,)`` mm, the encoder's readings (any zero: only their changes
            matter).
        take_time: ``(n,)`` s, the take's times (``MotiveTake.time``), increasing.
        position: ``(n, 3)`` mm, the tracked point (``MotiveTake.position``), tracker's frame.
        guess: s, the offset the search is centred on (default 0).
        max_offset: s > 0, how far from ``guess`` to search; None: every offset where the
            records overlap by half the shorter.

    Returns:
        a :class:`ClockAlignment`: ``offset`` (add it to ``log_time`` to put the log on the
        take's clock), ``correlation``, ``runner_up``, ``tendon_length`` at the take's
        times, ``success``, ``status``, ``message``.

    Raises:
        StiffarmError: times not 1-D, finite and increasing (at least 4 of each), a track
            of another length than its times or not finite (untracked frames: drop them),
            ``guess`` not finite, ``max_offset`` not > 0, or no offset within it where the
            records overlap by half the shorter.
    """
    log = _times("log_time", log_time)
    tendon = _track("tendon_length", tendon_length, log.size, None)
    take = _times("take_time", take_time)
    point = _track("position", position, take.size, 3)
    centre = as_real("guess", guess, unit="s")
    reach = (
        None
        if max_offset is None
        else as_real("max_offset", max_offset, low=0.0, low_open=True, unit="s")
    )
    overlap = 0.5 * min(log[-1] - log[0], take[-1] - take[0])
    low, high = take[0] - log[-1] + overlap, take[-1] - log[0] - overlap
    if reach is not None:
        low, high = max(low, centre - reach), min(high, centre + reach)
    if not low <= high:
        raise invalid(
            "max_offset",
            f"no offset within {reach:g} s of guess {centre:g} s makes the records overlap by half "
            f"the shorter ({overlap:.4g} s): the offsets that do lie in "
            f"[{take[0] - log[-1] + overlap:.6g}, {take[-1] - log[0] - overlap:.6g}] s",
        )
    centred = point - point.mean(axis=0)
    features = np.column_stack(
        [np.ones(take.size), centred, np.einsum("ij,ij->i", centred, centred)]
    )
    frame = float(np.median(np.diff(take)))
    step = max(frame, (high - low) / _COARSE)
    offsets = np.arange(low, high + 0.5 * step, step)
    every = max(1, take.size // _FRAMES)
    scores = np.array([_score(d, log, tendon, take[::every], features[::every]) for d in offsets])
    best = int(np.argmax(scores))
    fine = np.arange(offsets[best] - step, offsets[best] + step + frame / 20, frame / 10)
    fine_scores = np.array([_score(d, log, tendon, take, features) for d in fine])
    at = int(np.argmax(fine_scores))
    offset = float(fine[at])
    if 0 < at < fine.size - 1:
        left, middle, right = fine_scores[at - 1 : at + 2]
        curvature = left - 2 * middle + right
        if curvature < 0:
            offset += 0.5 * (left - right) / curvature * (frame / 10)
    correlation = _score(offset, log, tendon, take, features)
    runner_up = _runner_up(scores, best)
    if correlation < 0.5:
        status = "no_match"
        message = (
            f"no offset correlates the tendon with the tip's motion (best {correlation:.3f}): "
            "is the log from this take?"
        )
    elif 1.0 - runner_up**2 < _CLEAR * (1.0 - correlation**2):
        status = "ambiguous"
        message = (
            f"offsets far apart correlate alike ({runner_up:.3f} against {correlation:.3f} at "
            f"{offset:.6g} s): the motion repeats; narrow max_offset around a guess or add a "
            "sync event"
        )
    else:
        status, message = "aligned", f"aligned at {offset:.6g} s (correlation {correlation:.4f})"
    if status != "aligned":
        warnings.warn(f"align_clock: {message}", UserWarning, stacklevel=2)
    resampled = np.interp(take - offset, log, tendon, left=np.nan, right=np.nan)
    return ClockAlignment(
        offset=offset,
        correlation=correlation,
        runner_up=runner_up,
        tendon_length=resampled,
        success=status == "aligned",
        status=status,
        message=message,
    )


def _score(
    offset: float, log: np.ndarray, tendon: np.ndarray, take: np.ndarray, features: np.ndarray
) -> float:
    """The multiple correlation of the log's tendon, shifted by ``offset``, with the
    features of the take's frames it covers (0 where fewer than 8 or it does not vary)."""
    moved = take - offset
    inside = (moved >= log[0]) & (moved <= log[-1])
    if inside.sum() < 8:
        return 0.0
    target = np.interp(moved[inside], log, tendon)
    target = target - target.mean()
    total = float(target @ target)
    if total <= 0:
        return 0.0
    fitted = features[inside]
    coefficients = np.linalg.lstsq(fitted, target, rcond=None)[0]
    left = target - fitted @ coefficients
    return float(np.sqrt(max(0.0, 1.0 - float(left @ left) / total)))


def _runner_up(scores: np.ndarray, best: int) -> float:
    """The highest local maximum of ``scores`` outside the best's own peak (where the
    scores stay above halfway from their median to the best)."""
    half = 0.5 * (scores[best] + float(np.median(scores)))
    below = np.flatnonzero(scores <= half)
    left = below[below < best]
    right = below[below > best]
    start = int(left[-1]) if left.size else 0
    stop = int(right[0]) if right.size else scores.size - 1
    peaks = np.flatnonzero((scores[1:-1] >= scores[:-2]) & (scores[1:-1] >= scores[2:])) + 1
    others = peaks[(peaks < start) | (peaks > stop)]
    return float(scores[others].max()) if others.size else 0.0


#: How well a base-plate body's frame is known on the arm's base, beyond its frames' scatter
#: (mm, deg): where its definition in Motive puts its origin and axes against the plate's
#: machined ones.
BASE_BODY_FLOOR_MM = 1.0
BASE_BODY_FLOOR_DEG = 0.5
#: A base body whose frames scatter beyond this (mm, deg per axis) moved during the take.
_BASE_MOVED_MM = 2.0
_BASE_MOVED_DEG = 1.0


def registration_from_body(
    take: MotiveTake,
    body_in_base: Optional[ArrayLike] = None,
    *,
    floor_mm: float = BASE_BODY_FLOOR_MM,
    floor_deg: float = BASE_BODY_FLOOR_DEG,
) -> Prior:
    """The registration as a :class:`~stiffarm.Prior`, from a rigid body on the arm's base
    plate tracked in the same take (``read_motive_csv(path, rigid_body="Base")``): for
    ``calibrate(..., prior={"registration": registration_from_body(base)})``. With the
    marker axes free, turning the tracker frame about the base's z axis is otherwise a
    symmetry of the fit that no sweep removes.

    Args:
        take: the base body's :class:`MotiveTake` (its pose in the tracker's frame, mm).
        body_in_base: the body's pose in the arm's base frame, a 4x4 transform (mm) mapping
            the body's coordinates to the base frame's (the base frame: origin at the base
            plate's centre, z along the arm, x towards spring 1); ``None`` (default) for the
            identity, a body defined in Motive with its pivot at the plate's centre and its
            axes along the base's.
        floor_mm: how well the body's origin is known on the base, mm (default 1.0).
        floor_deg: how well its axes are known on the base, deg (default 0.5).

    Returns:
        ``Prior(value, sd, sd_deg)``: ``value`` the 4x4 base-to-tracker transform from the
        body's mean pose (the chordal mean of its quaternions, the mean of its positions),
        ``sd`` mm and ``sd_deg`` the RMS per axis of the frames' own registrations about it
        combined with the floors in quadrature (the frames' scatter is not divided by their
        count: a static body's tracking errors are correlated from frame to frame, and what
        the floor stands for does not average out).

    Warns:
        UserWarning: the body's frames scatter over 2 mm or 1 deg per axis (a base that moved,
            or mislabelled markers): the registration is then no single transform.
    """
    if not isinstance(take, MotiveTake):
        raise invalid(
            "take",
            "expected the base body's MotiveTake (read_motive_csv(path, rigid_body=...)), got "
            f"{type(take).__name__}",
        )
    floor_mm = as_real("floor_mm", floor_mm, low=1e-9, high=1e9, unit="mm")
    floor_deg = as_real("floor_deg", floor_deg, low=1e-7, high=180.0, unit="deg")
    placed = np.eye(4) if body_in_base is None else as_float_array("body_in_base", body_in_base)
    rotation = placed[:3, :3] if placed.shape == (4, 4) else None
    if (
        rotation is None
        or not np.all(np.isfinite(placed))
        or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
        or np.linalg.det(rotation) < 0
        or not np.allclose(placed[3], [0.0, 0.0, 0.0, 1.0])
    ):
        raise invalid(
            "body_in_base", f"expected a finite 4x4 rigid transform (mm), got shape {placed.shape}"
        )
    q = take.quaternion / np.linalg.norm(take.quaternion, axis=1, keepdims=True)
    # Each frame's registration: the body's pose times the inverse of its pose on the base.
    inverse = rot.conjugate(rot.from_matrix(rotation))
    turns = rot.multiply(q, inverse)
    shifts = take.position - np.einsum("nij,j->ni", rot.to_matrix(turns), placed[:3, 3])
    mean = rot.mean(turns)
    spread = np.array([rot.to_rotation_vector(rot.multiply(rot.conjugate(mean), t)) for t in turns])
    scatter_deg = float(np.rad2deg(np.sqrt(np.mean(spread**2))))
    translation = shifts.mean(axis=0)
    scatter_mm = float(np.sqrt(np.mean((shifts - translation) ** 2)))
    if scatter_mm > _BASE_MOVED_MM or scatter_deg > _BASE_MOVED_DEG:
        warnings.warn(
            f"take: the base body {take.rigid_body!r} scatters {scatter_mm:.3g} mm and "
            f"{scatter_deg:.3g} deg per axis over its {len(q)} frames, more than a static "
            f"body's ({_BASE_MOVED_MM:g} mm, {_BASE_MOVED_DEG:g} deg): the base moved or its "
            "markers were mislabelled; the prior's sd includes the scatter",
            UserWarning,
            stacklevel=2,
        )
    registration = np.eye(4)
    registration[:3, :3], registration[:3, 3] = rot.to_matrix(mean), translation
    return Prior(
        registration,
        sd=float(np.hypot(scatter_mm, floor_mm)),
        sd_deg=float(np.hypot(scatter_deg, floor_deg)),
    )
