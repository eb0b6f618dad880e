"""epw_msgs_py/storage."""
