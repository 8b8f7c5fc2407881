"""Run the ``svbrdf`` command with the test-only methods registered (for server and worker processes).

Usage: ``python tests/web/web_launch.py serve --port 0 ...`` (same arguments as ``svbrdf``).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from server.reconstruct import METHODS, Method  # noqa: E402

TEST_METHODS = {
    "fake_pair": Method("web_fake_method", True, "pixel", "test only: constant maps from a flash/no-flash pair"),
    "fake_flash": Method("web_fake_method", False, "pixel", "test only: constant maps from a flash photo"),
}


def register():
    """Add the test methods to the registry (idempotent)."""
    for name, spec in TEST_METHODS.items():
        METHODS.setdefault(name, spec)


if __name__ == "__main__":
    register()
    from server.cli import main

    sys.exit(main(sys.argv[1:]))
