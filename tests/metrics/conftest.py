"""The developer tools under test (tools.bench, .contact_sheet, .oneshot_colour) import from the source tree's root."""

import importlib
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
"""The repository root (tools/ is a folder of it, not an installed package)."""


def _tool(name):
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))  # child processes of the benchmark inherit it
    package = sys.modules.get("tools")
    if package is not None and getattr(package, "__file__", None) is None:
        # the installed wheel holds tools.rig only, so an earlier `import tools.rig` made `tools` a namespace
        # package without the source tree's other tools: import it again from the tree
        del sys.modules["tools"]
    return importlib.import_module(f"tools.{name}")


@pytest.fixture(scope="session")
def bench():
    """The :mod:`tools.bench` package."""
    return _tool("bench")


@pytest.fixture(scope="session")
def contact_sheet():
    """The :mod:`tools.contact_sheet` module."""
    return _tool("contact_sheet")


@pytest.fixture(scope="session")
def oneshot_colour():
    """The :mod:`tools.oneshot_colour` script as a module."""
    return _tool("oneshot_colour")
