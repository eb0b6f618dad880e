#!/usr/bin/env python3
"""``epw-bag`` from a checkout, no install needed (:mod:`epw_bag.tools`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_bag.tools import main

sys.exit(main())
