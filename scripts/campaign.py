#!/usr/bin/env python3
"""``epw-campaign`` from a checkout, no install needed (:mod:`epw_sil.cli.campaign`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_sil.cli.campaign import main

if __name__ == "__main__":  # Dask's spawned workers import this file as __mp_main__
    sys.exit(main())
