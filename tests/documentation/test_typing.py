"""The package ships types (py.typed, _core.pyi): `mypy --strict` accepts a typed user."""

import pathlib
import subprocess
import sys


def test_mypy_strict_on_a_usage_file():
    usage = pathlib.Path(__file__).with_name("typing_usage.py")
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", str(usage)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
