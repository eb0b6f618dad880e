"""epw_msgs_py: the topic contract and rosbag2 (Jazzy, MCAP) bag I/O of the EPW SIL suite.

- :mod:`~epw_msgs_py.contract`: topic names, types, QoS (also in rosbag2 form), joint names,
  frames.
- :mod:`~epw_msgs_py.convert`: plain values <-> messages, validated; CDR (de)serialization.
- :mod:`~epw_bag.writer`: :class:`~epw_bag.writer.Rosbag2Writer`.
- :mod:`~epw_bag.reader`: :func:`~epw_bag.opener.open_bag`
  (strict or tolerant).
- :mod:`~epw_bag.tools`: info / reindex / recover (``scripts/bag_tool.py``).
- :mod:`~epw_msgs_py.msgdefs`: concatenated message definitions and RIHS01 type hashes.
- :mod:`~testdata`: sample values on every topic, a sample bag.
"""
