"""``python -m epw_trajectory [--ros-args ...]``: the reference node (see
:mod:`epw_trajectory.node`)."""

import sys

from epw_trajectory.node import main

sys.exit(main())
