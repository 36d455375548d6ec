"""``python -m mesg.cli``."""

import sys

from mesg.cli import main

sys.exit(main())
