"""``python -m sb3_tocla.experiments``: the same as ``sb3-tocla-experiments``."""

import sys

from sb3_tocla.experiments.cli import main

sys.exit(main())
