"""Steer a running chair from a terminal (``python -m epw_teleop``): :mod:`.node`."""
