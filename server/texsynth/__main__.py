"""``python -m server.texsynth EXEMPLAR -o OUT.png``."""

import sys

from server.texsynth._cli import main

sys.exit(main())
