"""Grasp analysis and planning (numerical core; no files)."""
