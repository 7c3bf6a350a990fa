"""Diagram builders, one per control architecture (Fig. 1.5; docs/architecture.md)."""
