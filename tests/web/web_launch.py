"""Run the ``svbrdf`` command with the test-only methods registered (for server and worker processes).

Usage: ``python tests/web/web_launch.py serve --port 0 ...`` (same arguments as ``svbrdf``).
With ``SVBRDF_TEST_METHODS=0`` in the environment the test methods stay out
(tools/screenshots.py: the page as a user sees it).
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from server.methods import METHODS, Method, Option, PhotoNeeds  # noqa: E402

FAKE_OPTIONS = (
    Option("steps", {"type": "integer", "minimum": 0, "maximum": 1000}, 4, "progress reports before the result"),
    Option("delay", {"type": "number", "minimum": 0, "maximum": 60}, 0.0, "seconds between reports"),
    Option("fail", {"enum": [None, "value", "crash"]}, None, "fail with a ValueError or a RuntimeError"),
    Option("roughness", {"type": "number"}, 0.4, "roughness of the maps (the method refuses values outside [0, 1])"),
)
"""The fake method's options (roughness unbounded in the schema, so the method's own check is exercised)."""

TEST_METHODS = {
    "fake_pair": Method("fake_pair", "web_fake_method", inputs="photos", photos=PhotoNeeds(1, 1, "required"), kind="pixel",
                        description="test only: constant maps from a flash/no-flash pair", options=FAKE_OPTIONS),
    "fake_multi": Method("fake_multi", "web_fake_method", inputs="photos", photos=PhotoNeeds(1, 3, "optional"),
                         kind="pixel", description="test only: constant maps from one to three flash photos",
                         options=FAKE_OPTIONS),
    "fake_multiflash": Method("fake_multiflash", "web_fake_multiflash", inputs="photos",
                              photos=PhotoNeeds(2, 12, "optional"), kind="pixel",
                              description="test only: constant maps and a coverage picture from 2 to 12 flash photos",
                              options=FAKE_OPTIONS),
    "fake_flash": Method("fake_flash", "web_fake_method", inputs="photos", photos=PhotoNeeds(1, 1, "unused"), kind="pixel",
                         description="test only: constant maps from a flash photo", options=FAKE_OPTIONS),
}


def register():
    """Add the test methods to the registry (idempotent)."""
    for name, spec in TEST_METHODS.items():
        METHODS.setdefault(name, spec)


if __name__ == "__main__":
    if os.environ.get("SVBRDF_TEST_METHODS", "1") != "0":
        register()
    from server.cli import main

    sys.exit(main(sys.argv[1:]))
