"""epw_controller package."""
