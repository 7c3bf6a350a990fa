"""quad_drake: Cowling's quadrotor-autonomy thesis as Drake systems.

Start with :mod:`quad_drake.vehicle` (parameter sets), :mod:`quad_drake.dynamics` (plants, mixer,
linear analysis), :mod:`quad_drake.systems` (LQR, wind, latency, sensors) and
:mod:`quad_drake.diagrams` (ready-made block diagrams).
"""

__version__ = "0.1.0"
