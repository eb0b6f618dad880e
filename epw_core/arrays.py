"""The one type of a quantity that is a float or a numpy array of samples (the model's
functions take either: one state, or a run's samples at once in the analysis)."""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", float, "np.ndarray[Any, Any]")
