"""Baselines the project measures itself against (Drake's own DirectCollocation)."""
