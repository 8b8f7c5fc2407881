"""The developer tools under test (tools.bench, .contact_sheet, .oneshot_colour), imported from the source tree.

No install provides them: the repository root is on ``sys.path`` (pytest's ``pythonpath``, pyproject.toml),
and child processes of the benchmark inherit it.
"""

import importlib

import pytest


@pytest.fixture(scope="session")
def bench():
    """The :mod:`tools.bench` package."""
    return importlib.import_module("tools.bench")


@pytest.fixture(scope="session")
def contact_sheet():
    """The :mod:`tools.contact_sheet` module."""
    return importlib.import_module("tools.contact_sheet")


@pytest.fixture(scope="session")
def oneshot_colour():
    """The :mod:`tools.oneshot_colour` script as a module."""
    return importlib.import_module("tools.oneshot_colour")
