#!/usr/bin/env python3
"""``epw-replay`` from a checkout, no install needed (:mod:`epw_replay.node`)."""

import sys

import _epw_venv  # noqa: F401  (first: the project's venv, this checkout on sys.path)

from epw_replay.node import main

sys.exit(main())
