#!/usr/bin/env python3
"""Record every contract topic into a rosbag2 MCAP bag: ``scripts/record.py [--ros-args -p
out:=DIR ...]`` (see :mod:`epw_msgs_py.runtime.recorder`); SIGINT / SIGTERM finish the bag."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from epw_msgs_py.runtime.recorder import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
