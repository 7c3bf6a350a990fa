"""Taranenko's direct method (chapter 5)."""
