"""Which stiffarm the tests exercise.

`.ci/run` installs the abi3 wheel it built into a fresh virtual environment and runs the suite
from a directory where the source package cannot be imported, with
``STIFFARM_EXPECT_INSTALLED=1``: then the package under test must be the installed wheel, not the
source tree (a test run that silently imported ``python/stiffarm`` would prove nothing about the
wheel).
"""

import os
import pathlib
import sysconfig

import stiffarm
import stiffarm._core

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_the_extension_belongs_to_the_package_imported():
    package = pathlib.Path(stiffarm.__file__).resolve().parent
    assert pathlib.Path(stiffarm._core.__file__).resolve().parent == package
    # One abi3 extension serves every Python from 3.9 on.
    assert ".abi3." in pathlib.Path(stiffarm._core.__file__).name


def test_the_package_under_test_is_the_installed_wheel():
    if os.environ.get("STIFFARM_EXPECT_INSTALLED") != "1":
        return  # a developer's editable install: nothing to check
    package = pathlib.Path(stiffarm.__file__).resolve()
    assert ROOT not in package.parents, f"{package} is the source tree, not the wheel"
    site_packages = pathlib.Path(sysconfig.get_paths()["purelib"]).resolve()
    assert site_packages in package.parents
    assert not (pathlib.Path.cwd() / "stiffarm").exists()
