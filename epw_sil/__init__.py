"""epw_sil."""
