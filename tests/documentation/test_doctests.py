"""Every docstring example of the installed package runs (the equivalent of
``--doctest-modules`` on the installed package rather than on the source tree, whose
extension module is not built in place)."""

import doctest
import importlib
import pkgutil

import pytest
import stiffarm

MODULES = sorted(
    name
    for _, name, _ in pkgutil.walk_packages(stiffarm.__path__, "stiffarm.")
    if not name.endswith("__main__")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_there_are_examples_to_run():
    examples = sum(
        len(test.examples)
        for name in MODULES
        for test in doctest.DocTestFinder().find(importlib.import_module(name))
    )
    assert examples >= 3
