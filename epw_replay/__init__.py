"""Replay a bag onto a graph (``python -m epw_replay``, ``epw-replay``): :mod:`.node`, with
:mod:`.match_gate` pairing the replayed state with a live controller's commands by stamp."""
