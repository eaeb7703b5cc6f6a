"""`python -m stiffarm reproduce` end to end: one run's folder and printed output."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from stiffarm._reproduce import FIGURES, STEPS


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    # One finished run of the command: the one `.ci/run`'s quick-start command 1 made when
    # $STIFFARM_REPRODUCED names its --out folder (its printed output saved there as
    # stdout.txt), otherwise a run of its own.
    given = os.environ.get("STIFFARM_REPRODUCED")
    if given:
        out = pathlib.Path(given)
        log = out / "stdout.txt"
        assert log.is_file(), f"STIFFARM_REPRODUCED={given} holds no stdout.txt of the run"
        stdout = log.read_text()
        # Printed last, only by a run that exited 0.
        assert stdout.rstrip().endswith(f"Figures and summary.md written to {given}"), stdout
        return out, stdout
    out = tmp_path_factory.mktemp("figures")
    done = subprocess.run(
        [sys.executable, "-m", "stiffarm", "reproduce", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**__import__("os").environ, "MPLBACKEND": "Agg"},
    )
    assert done.returncode == 0, done.stderr
    return out, done.stdout


@pytest.mark.slow
def test_every_figure_is_a_real_image(reproduced):
    import matplotlib.image as mpimg

    out, _ = reproduced
    for name in FIGURES:
        image = mpimg.imread(out / name)
        height, width = image.shape[:2]
        assert width >= 500 and height >= 350, name
        assert np.std(image[..., :3]) > 0.05, f"{name} looks blank"


@pytest.mark.slow
def test_summary_holds_the_computed_values(reproduced):
    out, stdout = reproduced
    summary = (out / "summary.md").read_text()
    assert "| 40 random trials converge to < 0.05 mm | 40/40 | 40/40 |" in summary
    assert "| 20 trials to the goal [0.9, 0.3, 4.5] converge | 20/20 | 20/20 |" in summary
    assert "0.7705 mm" in summary and "2.2918 mm" in summary
    for name in FIGURES:
        assert name in summary
    # Progress lines and the table on stdout.
    # The last of its STEPS progress lines is the summary's.
    assert f"[{STEPS}/{STEPS}] summary table" in stdout and "| quantity |" in stdout


@pytest.mark.slow
def test_summary_reports_the_fig3_bend_towards_minus_x(reproduced):
    # Spring 1 on +x, so the Fig. 3 ring ("lower stiffnesses in the -x direction")
    # bends to azimuth ~190 deg; the summary states the azimuth it computed.
    import re

    out, _ = reproduced
    row = next(
        line
        for line in (out / "summary.md").read_text().splitlines()
        if line.startswith("| Fig. 3: bends")
    )
    azimuth = float(re.search(r"azimuth (\d+) deg", row).group(1))
    assert 185 <= azimuth <= 195


def test_demo_bends_towards_minus_x():
    from stiffarm.__main__ import demo

    text = demo(5)
    rows = [line.split() for line in text.splitlines() if line.strip()[:1].isdigit()]
    assert float(rows[-1][1]) < 0 and abs(float(rows[-1][2])) < abs(float(rows[-1][1]))


def test_the_command_line_explains_bad_arguments(tmp_path):
    # Raw tracebacks for a file as --out, a read-only folder, --steps -1.
    run = lambda *args: subprocess.run(
        [sys.executable, "-m", "stiffarm", *args],  # noqa: E731
        capture_output=True,
        text=True,
        timeout=120,
    )
    afile = tmp_path / "afile"
    afile.write_text("")
    done = run("reproduce", "--out", str(afile))
    assert done.returncode == 2 and "not a folder" in done.stderr and "Traceback" not in done.stderr
    done = run("demo", "--steps", "-1")
    assert done.returncode == 2 and "allowed: 2 to 10000" in done.stderr
    if os.geteuid() != 0:  # root writes anywhere: only an unprivileged user sees read-only
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        done = run("reproduce", "--out", str(locked))
        assert done.returncode == 1 and "cannot write" in done.stderr


def test_figures_are_written_whole_or_not_at_all(tmp_path, monkeypatch):
    # A failing write (a full disk, say) leaves no truncated PNG behind.
    from matplotlib.figure import Figure
    from stiffarm import _reproduce

    def fail(self, *args, **kwargs):
        pathlib.Path(args[0]).write_bytes(b"\\x89PNG partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", fail)
    figure = Figure()
    figure.add_subplot()
    with pytest.raises(OSError):
        _reproduce._save(figure, tmp_path, "figure.png")
    assert list(tmp_path.iterdir()) == []
