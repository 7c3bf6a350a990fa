"""LeafSystems around the plant: LQR tracker, wind, latency and sensors."""
