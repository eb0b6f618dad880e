"""``python -m epw_replay BAG [options]``: replay a bag (see :mod:`epw_replay.node`)."""

import sys

from epw_replay.node import main

sys.exit(main())
