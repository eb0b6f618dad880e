"""epw_plant package."""
