"""The recorder node (``python -m epw_recorder``, ``epw-record``): every topic of a graph into a
rosbag2 MCAP bag (:mod:`.node`)."""
