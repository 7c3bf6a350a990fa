"""Names every layer shares, defined once: the state order, plant models and forms, measurement links,
LQR weight sets, planning methods and the rendezvous law's options (docs/conventions.md,
docs/decisions.md)."""

STATE_NAMES = ("x", "y", "z", "xd", "yd", "zd", "phi", "theta", "psi", "phid", "thetad", "psid")
"""State names in the order of eq. 2.12 (docs/conventions.md)."""
INPUT_NAMES = ("u1", "u2", "u3", "u4")
"""Control-input order of eq. 2.26: thrust/mass (m/s^2), phi_dd, theta_dd, psi_dd (rad/s^2)."""
MODELS = ("control", "full")
"""Plants: the control model (eq. 2.31) and the full model (Appendix A)."""
FORMS = ("compiled", "python")
"""Forms of the loop's equations: evaluated by compiled code, Drake's C++ and compiled kernels of
the equations (the default), or the readable Python ``LeafSystem``s (docs/decisions.md, Compiled forms)."""
LINKS = ("fixed", "bluetooth")
"""Measurement links: a fixed delay, or chapter 7's Bluetooth downlink."""
FEEDBACKS = ("truth", "sensors")
"""What a flight's controller sees: the true state through the measurement link, or chapter 7's
estimate from what the sensors measure (docs/decisions.md, Flying on estimates)."""
POSITION_SENSORS = ("mocap", "walls")
"""Position sensors of a sensors-fed flight: motion capture, or side rangers to the room's walls."""
WEIGHT_SETS = ("thesis", "identity")
"""LQR weight sets: eq. 4.8–4.10, and Q = I12, R = I4 (section 4.2.3)."""
DEFAULT_WEIGHTS = "identity"
"""The one default LQR weight set: ``lqr_gain``, ``LqrConfig`` and mission files (docs/decisions.md, LQR)."""
PLAN_METHODS = ("output-space", "direct")
"""Planners: the output-space method (chapter 3) and Taranenko's direct method (chapter 5)."""
CENTRES = ("exact", "thesis")
"""Rendezvous centres: the minimum enclosing ball, and sections 6.2.2 and 6.3's procedure."""
CONSTRAINTS = ("ando", "unconstrained")
"""Rendezvous moves: within r/2 of the midpoint with each current neighbour (Ando et al. 1999), or
straight to the centre (Table 6.6)."""
