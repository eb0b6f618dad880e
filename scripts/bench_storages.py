#!/usr/bin/env python3
"""Analysis time per storage, from a checkout (:mod:`epw_sil.cli.bench_storages`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_sil.cli.bench_storages import main

sys.exit(main())
