#!/usr/bin/env python3
"""``epw-record`` from a checkout, no install needed (:mod:`epw_recorder.node`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_recorder.node import main

sys.exit(main())
