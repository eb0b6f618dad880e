#!/usr/bin/env python3
"""``epw-live`` from a checkout, no install needed (:mod:`epw_live`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_live.bridge import main

sys.exit(main())
