"""epw_msgs_py: the message contract of the EPW SIL suite and its CDR codec.

- :mod:`~epw_msgs_py.contract`: topic names, types, QoS (also in rosbag2 form), units, joint
  names, frames, the drive protocol's version;
- :mod:`~epw_msgs_py.convert`: plain values <-> messages, validated;
- :mod:`~epw_msgs_py.codec`: the contract's messages as CDR bytes and back, and the exact
  length of any message;
- :mod:`~epw_msgs_py.msgdefs`: concatenated message definitions and RIHS01 type hashes;
- :mod:`~epw_msgs_py.auth`: the run key's command tags;
- :mod:`~epw_msgs_py.errors`: the contract's errors.

Bags are :mod:`epw_bag`'s.
"""
