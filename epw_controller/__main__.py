"""``python -m epw_controller [--ros-args ...]``: the controller node (see
:mod:`epw_controller.node`)."""

import sys

from epw_controller.node import main

sys.exit(main())
