"""``python -m epw_live``: the live bridge (:mod:`.bridge`)."""

import sys

from epw_live.bridge import main

sys.exit(main())
