"""Analysis: stability envelope, sweeps and metrics."""
