"""``python -m granjet.cli``: the granjet command (sweeps start their points this way)."""

import sys

from granjet.cli.main import main

sys.exit(main())
