"""``python -m epw_recorder [options]``: the recorder node (see :mod:`epw_recorder.node`)."""

import sys

from epw_recorder.node import main

sys.exit(main())
