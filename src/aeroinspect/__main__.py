"""``python -m aeroinspect``: the CLI."""

import sys

from aeroinspect.cli import main

sys.exit(main())
