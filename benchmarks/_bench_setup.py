"""Imported first by every benchmark: the project's venv (``scripts/_epw_venv.py``), this
checkout first on ``sys.path``, and ``tests/`` after it (the tests' sample data,
:mod:`testdata`)."""

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_ROOT / "scripts"))
import _epw_venv  # noqa: E402, F401

sys.path.append(str(_ROOT / "tests"))
