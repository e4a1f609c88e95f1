"""The examples in the package's docstrings run and print what they show."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import hydroarm

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(hydroarm.__path__, prefix="hydroarm.")
    if m.name != "hydroarm.__main__"
)


@pytest.mark.parametrize("name", ["hydroarm", *MODULES])
def test_docstring_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} failed"


def test_there_are_examples_to_run() -> None:
    finder = doctest.DocTestFinder()
    examples = sum(
        len(test.examples)
        for name in ["hydroarm", *MODULES]
        for test in finder.find(importlib.import_module(name))
    )
    assert examples >= 8
