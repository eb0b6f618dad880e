#!/usr/bin/env python3
"""``epw-teleop`` from a checkout, no install needed (:mod:`epw_teleop.node`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_teleop.node import main

sys.exit(main())
