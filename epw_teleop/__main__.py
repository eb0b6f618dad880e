"""``python -m epw_teleop [options]``: keyboard teleop (see :mod:`epw_teleop.node`)."""

import sys

from epw_teleop.node import main

sys.exit(main())
