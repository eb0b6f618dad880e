"""epw_msgs_py package."""
