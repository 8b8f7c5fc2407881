"""``python -m tools.bench.multiflash``: :func:`tools.bench.multiflash.cli.main`."""

import sys

from tools.bench.multiflash.cli import main

sys.exit(main())
