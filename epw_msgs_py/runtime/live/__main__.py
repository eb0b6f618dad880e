"""``python -m epw_msgs_py.runtime.live``: the live bridge (:mod:`.bridge`)."""

import sys

from epw_msgs_py.runtime.live.bridge import main

sys.exit(main())
