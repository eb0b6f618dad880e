"""epw_msgs_py/runtime."""
