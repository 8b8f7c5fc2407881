"""The material modules' doctests (conventions stated once, proved by example)."""

import doctest
import importlib

import pytest

MODULES = ["ambient", "blinn_phong", "convert", "geometry", "ggx", "heights", "microfacet", "model_a", "parameters",
           "render", "svbrdf", "uncertainty"]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    # import by path: ``server.material.render`` the attribute is the function, not the module
    module = importlib.import_module(f"server.material.{name}")
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
