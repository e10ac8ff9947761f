"""``python -m designer``: the same command line as ``designer``."""

import sys

from .cli import main

sys.exit(main())
