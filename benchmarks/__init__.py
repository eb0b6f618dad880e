"""Benchmarks, run as scripts from a checkout (`benchmarks/bench_sil.py`); not installed."""

import sys
from pathlib import Path

# Imported as a package (tests): the benchmarks' own `import _bench_setup` must resolve too.
sys.path.append(str(Path(__file__).resolve().parent))
