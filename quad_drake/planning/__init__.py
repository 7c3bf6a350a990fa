"""Trajectory generation in the output space (chapter 3) and by the direct method (chapter 5)."""
