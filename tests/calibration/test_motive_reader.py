"""The Motive CSV reader against hostile files: every cell it uses is checked (frame numbers,
times, quaternions, positions once in mm), rigid-body names are unambiguous, exports in the
encodings Motive writes are read, and what is not a path is refused. Each test writes a small
synthetic export in ``tmp_path``; its layout fixes the line and column an error must name."""

import os
import pathlib
import re

import numpy as np
import pytest
import stiffarm
from stiffarm.io import read_motive_csv

_AXES = [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]
_FIRST_DATA_LINE = 8  # format row, blank line, Type, Name, ID, Rotation/Position, axis row


def _rows(bodies=(("tip", "1"),), n=4, units="Meters"):
    """A Motive export as rows of cells: the format row, a blank line, the five header rows (the
    label in the second cell) and ``n`` frames. Frame ``i`` is at ``i / 120`` s; body ``b``'s
    quaternion is ``[x, y, z, w] = [0, 0.6, 0, 0.8]`` and its position ``(i + b, 2, -3) / 100``
    in ``units``. Body ``b``'s seven columns start at column ``3 + 7 b`` (1-based)."""
    format_row = ["Format Version", "1.23", "Take Name", "t", "Rotation Type", "Quaternion"]
    format_row += ["Length Units", units]
    header = [["", "Type"], ["", "Name"], ["", "ID"], ["", ""], ["Frame", "Time (Seconds)"]]
    for name, body_id in bodies:
        for quantity, axis in _AXES:
            for row, cell in zip(header, ["Rigid Body", name, body_id, quantity, axis]):
                row.append(cell)
    data = []
    for i in range(n):
        row = [str(i), f"{i / 120:.6f}"]
        for b in range(len(bodies)):
            row += ["0", "0.6", "0", "0.8", f"{(i + b) / 100}", "0.02", "-0.03"]
        data.append(row)
    return [format_row, []] + header + data


def _write(path, rows, encoding="utf-8"):
    path.write_bytes("".join(",".join(row) + "\r\n" for row in rows).encode(encoding))
    return path


def _expected_position(n, b=0, scale=1000.0):
    i = np.arange(n)
    return np.column_stack([(i + b) / 100, np.full(n, 0.02), np.full(n, -0.03)]) * scale


def test_the_synthetic_export_reads_as_built(tmp_path):
    take = read_motive_csv(_write(tmp_path / "take.csv", _rows()))
    np.testing.assert_array_equal(take.frame, np.arange(4))
    assert take.frame.dtype == np.int64
    np.testing.assert_allclose(take.time, np.arange(4) / 120, atol=1e-6)
    np.testing.assert_allclose(take.position, _expected_position(4), rtol=1e-15)
    np.testing.assert_array_equal(take.quaternion, np.tile([0.8, 0.0, 0.6, 0.0], (4, 1)))


@pytest.mark.parametrize(
    "column, text, message",
    [
        (0, "", r"column 1 \(Frame\): the frame number is empty"),
        (0, "inf", r"column 1 \(Frame\): got 'inf', allowed: a finite number"),
        (0, "nan", r"column 1 \(Frame\): got 'nan', allowed: a finite number"),
        (0, "1.5", r"column 1 \(Frame\): got '1.5', allowed: an integer frame number"),
        (0, "1e30", r"column 1 \(Frame\): frame number '1e30' is beyond int64's range"),
        (0, "one", r"column 1 \(Frame\): 'one' is not a number"),
        (1, "", r"column 2 \(Time\): the cell is empty, allowed: a finite number"),
        (1, "inf", r"column 2 \(Time\): got 'inf', allowed: a finite number"),
        (1, "-nan", r"column 2 \(Time\): got '-nan', allowed: a finite number"),
        (2, "inf", r"column 3 \(Rotation X\): got 'inf', allowed: a finite number"),
        (5, "NaN", r"column 6 \(Rotation W\): got 'NaN', allowed: a finite number"),
        (6, "nan", r"column 7 \(Position X\): got 'nan', allowed: a finite number"),
        (8, "x", r"column 9 \(Position Z\): 'x' is not a number"),
        # Finite in metres, beyond float64 in mm.
        (7, "1e308", r"column 8 \(Position Y\): 1e308 Meters is beyond float64's range in mm"),
    ],
)
def test_a_garbage_cell_is_named_by_line_and_column(tmp_path, column, text, message):
    rows = _rows()
    rows[9 - 1][column] = text  # the second frame, on line 9
    path = _write(tmp_path / "take.csv", rows)
    for missing in ("raise", "drop"):  # a bad cell is no untracked frame
        with pytest.raises(stiffarm.StiffarmError, match=f"line 9, {message}") as error:
            read_motive_csv(path, missing=missing)
        assert error.value.argument == "path" and str(path) in str(error.value)


def test_integral_frame_text_and_large_millimetres_are_read(tmp_path):
    rows = _rows(units="Millimeters")
    rows[9 - 1][0] = "1.0"
    rows[9 - 1][6] = "1e308"  # finite in mm: a (silly) value, not an overflow
    take = read_motive_csv(_write(tmp_path / "take.csv", rows))
    np.testing.assert_array_equal(take.frame, np.arange(4))
    assert take.position[1, 0] == 1e308


def test_two_rigid_bodies_of_one_name_are_refused_not_picked(tmp_path):
    path = _write(tmp_path / "take.csv", _rows(bodies=(("tip", "1"), ("base", "2"), ("tip", "3"))))
    pattern = r"2 rigid bodies are named 'tip' .*columns: 6 \(ID 1\), 20 \(ID 3\).*rename one"
    with pytest.raises(stiffarm.StiffarmError, match=pattern) as error:
        read_motive_csv(path, rigid_body="tip")
    assert error.value.argument == "path"
    # The other body is unambiguous and still read (it is the second of three).
    np.testing.assert_allclose(
        read_motive_csv(path, rigid_body="base").position, _expected_position(4, 1)
    )
    alone = _write(tmp_path / "alone.csv", _rows(bodies=(("tip", "1"), ("tip", "2"))))
    with pytest.raises(stiffarm.StiffarmError, match="2 rigid bodies are named 'tip'"):
        read_motive_csv(alone)


@pytest.mark.parametrize("missing", ["raise", "drop"])
def test_a_take_with_no_tracked_frame_is_an_error(tmp_path, missing):
    rows = _rows(n=3)
    for row in rows[_FIRST_DATA_LINE - 1 :]:
        row[2:] = [""] * 7
    path = _write(tmp_path / "take.csv", rows)
    with pytest.raises(stiffarm.StiffarmError, match="not tracked in any of the file's 3 frames"):
        read_motive_csv(path, missing=missing)
    headers_only = _write(tmp_path / "empty.csv", _rows(n=0))
    with pytest.raises(stiffarm.StiffarmError, match=r"no frame rows after the axis .*line 7"):
        read_motive_csv(headers_only, missing=missing)


def test_dropping_keeps_the_tracked_frames(tmp_path):
    rows = _rows(n=4)
    rows[_FIRST_DATA_LINE - 1][2:] = [""] * 7  # frame 0 untracked
    take = read_motive_csv(_write(tmp_path / "take.csv", rows), missing="drop")
    np.testing.assert_array_equal(take.frame, [1, 2, 3])
    np.testing.assert_allclose(take.position, _expected_position(4)[1:])


@pytest.mark.parametrize(
    "row, label",
    [(4, "Name"), (6, "Rotation/Position"), (7, r"axis \(Frame, Time, X, Y, Z, ...\)")],
)
def test_a_short_header_row_is_named(tmp_path, row, label):
    rows = _rows()
    rows[row - 1] = rows[row - 1][:5]
    pattern = rf"line {row}: the {label} row has 5 cells but the Type row \(line 3\) .*column 9"
    with pytest.raises(stiffarm.StiffarmError, match=pattern) as error:
        read_motive_csv(_write(tmp_path / "take.csv", rows))
    assert error.value.argument == "path"


def test_a_rigid_body_column_without_a_name_is_named(tmp_path):
    rows = _rows()
    rows[4 - 1][4] = ""  # the Name row, column 5
    with pytest.raises(stiffarm.StiffarmError, match=r"line 4, column 5: a Rigid Body column"):
        read_motive_csv(_write(tmp_path / "take.csv", rows))


@pytest.mark.parametrize(
    "encoding, body",
    [
        ("utf-8", "Ärmchen_é"),
        ("utf-8-sig", "Ärmchen_é"),
        ("utf-16", "Ärmchen_é"),  # with a byte-order mark
        ("utf-16-le", "Ärmchen_é"),  # without one
        ("utf-16-be", "Ärmchen_é"),
        ("utf-32", "Ärmchen_é"),
        ("cp1252", "bras–droit_€"),  # en dash and euro: 0x96, 0x80 in Windows-1252
        ("latin-1", "Ärm\x81"),  # 0x81 is no Windows-1252 character
    ],
)
def test_the_encodings_motive_writes_are_read(tmp_path, encoding, body):
    path = _write(tmp_path / "take.csv", _rows(bodies=((body, "1"),)), encoding)
    take = read_motive_csv(path)
    assert take.rigid_body == body
    np.testing.assert_allclose(take.position, _expected_position(4))
    assert read_motive_csv(path, rigid_body=body).rigid_body == body


def test_a_broken_byte_order_marked_file_is_named(tmp_path):
    data = "".join(",".join(r) + "\n" for r in _rows()).encode("utf-16")
    (tmp_path / "odd.csv").write_bytes(data + b"\x00")  # an odd number of bytes
    with pytest.raises(stiffarm.StiffarmError, match="UTF-16 byte-order mark but byte"):
        read_motive_csv(tmp_path / "odd.csv")
    bad = b"\xef\xbb\xbfFormat Version,\xff\n"
    (tmp_path / "bad8.csv").write_bytes(bad)
    with pytest.raises(
        stiffarm.StiffarmError, match=f"UTF-8 byte-order mark but byte {bad.index(255)}"
    ):
        read_motive_csv(tmp_path / "bad8.csv")


class _BytesPath:
    def __fspath__(self):
        return b"take.csv"


@pytest.mark.parametrize(
    "path, message",
    [
        (0, "got int (an integer would be read as an open file descriptor; 0 is stdin)"),
        (np.int64(3), "got int64 (an integer would be read as an open file descriptor"),
        (None, "got NoneType"),
        (True, "got bool"),
        (2.5, "got float"),
        (b"take.csv", "got bytes (decode a bytes file name with os.fsdecode"),
        (_BytesPath(), "got _BytesPath (decode a bytes file name"),
        ("take\x00.csv", "cannot contain a NUL character"),
        ("Format Version,1.23\n\n,Type\n", "looks like the CSV's content, not a file path"),
    ],
)
def test_what_is_no_path_is_refused_before_opening(path, message):
    before = _stdin_status()
    with pytest.raises(stiffarm.StiffarmError, match=r"^path: .*" + re.escape(message)) as error:
        read_motive_csv(path)
    assert error.value.argument == "path"
    assert _stdin_status() == before  # standard input is neither read nor closed


def _stdin_status():
    try:
        return os.fstat(0)
    except OSError:  # a runner without standard input
        return None


def test_a_path_like_and_a_missing_file(tmp_path):
    path = _write(tmp_path / "take.csv", _rows())
    assert len(read_motive_csv(pathlib.PurePath(path)).frame) == 4  # type: ignore[arg-type]
    assert len(read_motive_csv(str(path)).frame) == 4
    with pytest.raises(FileNotFoundError):  # an I/O failure stays Python's OSError
        read_motive_csv(tmp_path / "absent.csv")


def test_rigid_body_must_be_a_name(tmp_path):
    path = _write(tmp_path / "take.csv", _rows())
    with pytest.raises(
        stiffarm.StiffarmError, match=r"rigid_body: expected a rigid body's name"
    ) as error:
        read_motive_csv(path, rigid_body=1)
    assert error.value.argument == "rigid_body"


def test_a_row_longer_than_its_header_is_refused(tmp_path):
    # An unquoted decimal comma ("1,5") split a cell: every later column shifted, and the
    # quaternion came back as [0, 0, 0, 0.6].
    path = tmp_path / "take.csv"
    head = [
        "Format Version,1.23,Rotation Type,Quaternion,Length Units,Meters",
        "",
        ",Type" + ",Rigid Body" * 7,
        ",Name" + ",tip" * 7,
        ",ID" + ",1" * 7,
        ",," + ",".join(["Rotation"] * 4 + ["Position"] * 3),
        "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z",
    ]
    path.write_text("\n".join([*head, "0,0.0,0,0,0,1,0,1,5,0.2,0.3", ""]))
    with pytest.raises(stiffarm.StiffarmError, match=r"line 8: 11 cells, more than the 9"):
        stiffarm.io.read_motive_csv(path)
