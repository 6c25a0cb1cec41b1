"""The docstring examples in the package run, on the installed package (not the src tree)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

import dea_bench

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

# __main__ runs the command line on import; the rest are plain modules.
MODULES = sorted(
    info.name
    for info in pkgutil.walk_packages(dea_bench.__path__, prefix="dea_bench.")
    if not info.name.endswith("__main__")
)


def test_the_package_has_docstring_examples():
    examples = sum(
        len(test.examples) for name in MODULES for test in doctest.DocTestFinder().find(importlib.import_module(name))
    )
    assert examples >= 5


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_pass(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


DOCS = Path(__file__).resolve().parents[2] / "docs"


@pytest.mark.parametrize("page", ["python.md"])
def test_the_docs_examples_pass(page: str, monkeypatch) -> None:
    # The examples name the shipped files by their path from the repository's root.
    monkeypatch.chdir(DOCS.parent)
    result = doctest.testfile(str(DOCS / page), module_relative=False, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 10 and result.failed == 0
