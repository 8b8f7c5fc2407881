"""``python -m server.texsynth EXEMPLAR -o OUT.png``."""

import sys

from server.texsynth.command import main

sys.exit(main())
