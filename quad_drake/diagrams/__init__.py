"""Diagram builders, one per control architecture (ARCHITECTURE.md)."""
