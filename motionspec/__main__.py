"""``python -m motionspec``: the same command line as ``motionspec``."""

import sys

from motionspec.cli import main

sys.exit(main())
