"""Every ``>>>`` example in the library's docstrings runs and prints what it shows.

The modules are found by scanning the packages, so a new example is tested without listing it.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("sysid", "plants", "reduction", "estimators")
MODULES = sorted(
    ".".join(p.relative_to(ROOT).with_suffix("").parts)
    for pkg in PACKAGES
    for p in (ROOT / pkg).rglob("*.py")
    if ">>>" in p.read_text(encoding="utf-8")
)


def test_the_scan_finds_the_examples():
    assert {"sysid.arx", "sysid.data", "reduction.singular_perturbation"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name.removesuffix(".__init__"))
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, verbose=False, report=True)
    assert result.attempted > 0 and result.failed == 0, result
