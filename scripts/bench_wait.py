#!/usr/bin/env python3
"""``epw-bench-wait`` from a checkout, no install needed (:mod:`epw_sil.cli.bench_wait`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_sil.cli.bench_wait import main

sys.exit(main())
