"""epw_bag."""
