"""The bag layer's error (a subclass of :class:`~epw_core.errors.EpwError`)."""

from __future__ import annotations

from epw_core.errors import EpwError


class BagError(EpwError):
    """A bag cannot be written or read (missing, empty, truncated, corrupt or misused)."""
