#!/usr/bin/env python3
"""``epw-fault-drill`` from a checkout, no install needed (:mod:`epw_sil.cli.fault_drill`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_sil.cli.fault_drill import main

sys.exit(main())
