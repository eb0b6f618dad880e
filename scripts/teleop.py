#!/usr/bin/env python3
"""``epw-teleop`` from a checkout, no install needed (:mod:`epw_msgs_py.runtime.teleop`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_msgs_py.runtime.teleop import main

sys.exit(main())
