"""epw_trajectory package."""
