"""``python -m epw_plant [--ros-args ...]``: the plant node (see :mod:`epw_plant.node`)."""

import sys

from epw_plant.node import main

sys.exit(main())
