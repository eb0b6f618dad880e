"""Imported first by every ``scripts/*.py``: run the script under the project's venv.

A Python that has the project's dependencies runs the script as it is.  Any other (the system
``python3`` of the shebang, say) re-executes it with the venv of ``scripts/_venv.sh``, which
creates it on first use (``EPW_VENV``, ``EPW_NO_ROS_WHEELS`` as there).  Then this checkout goes
first on ``sys.path``, so a script runs the code beside it whatever the venv was installed from.
"""

import importlib.util
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NEEDS = ("rclpy", "numpy", "mcap", "yaml")
_GUARD = "EPW_VENV_REEXEC"  # set for the re-executed script: a venv that lacks them is an error

_missing = [m for m in NEEDS if importlib.util.find_spec(m) is None]
if _missing:
    if os.environ.pop(_GUARD, None):
        sys.exit(f"{sys.argv[0]}: error: {sys.executable} lacks {', '.join(_missing)}; "
                 "remove the venv and run the script again to re-create it")
    os.environ[_GUARD] = "1"
    os.execvp("bash", ["bash", "-c", 'source "$0" && exec "$EPW_PY" "$@"',
                       str(ROOT / "scripts" / "_venv.sh"), sys.argv[0], *sys.argv[1:]])
os.environ.pop(_GUARD, None)
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
