"""Watch and steer a run live: the Foxglove WebSocket bridge and the browser dashboard.

``python -m epw_live`` (``epw-live``, ``scripts/live.py``) attaches to the SIL
or a replay on its ``ROS_DOMAIN_ID``.  Parts: :mod:`.registry` (which topics, their schemas),
:mod:`.decimate` (newest values, 30 Hz ticks, the real-time factor), :mod:`.frame` (the
dashboard's JSON from the newest payloads), :mod:`.web` (stdlib HTTP: static page, SSE
feed, commands), :mod:`.bridge` (the rclpy node and the entry point), :mod:`.layout` (the
Foxglove layout shipped as ``foxglove_layout.json``).  Only :mod:`.bridge` uses rclpy.
"""
