"""Rolling-contact kinematics (numerical core; no files)."""
