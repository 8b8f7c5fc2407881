"""The export modules' doctests (conventions stated once, proved by example)."""

import doctest
import importlib

import pytest

MODULES = ["_files", "_layout", "archive", "exr", "gltf", "manifest", "png", "previews"]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(f"server.export.{name}")
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
