"""Every bound on what a user may ask, in one place (docs/decisions.md, "Inputs are data"):
mission-file fields, CLI options and the Python API's options check against these, and
``docs/mission-files.md`` and each ``--help`` state them. Each is wide enough for anything the
thesis or a researcher flies, and narrow enough that no accepted input runs for hours or
exhausts memory."""

from quad_drake.schema import Range, closed, positive, symmetric

# -- time and space ------------------------------------------------------------------------------
DURATION = closed(1.0, 600.0, "s")
"""A flight lasts 1 s to 10 min: the thesis's longest is 60 s (rendezvous); the planners' grids
and the simulation grow with it, so a longer one is refused rather than run for hours."""
TIME = closed(0.0, 600.0, "s")
"""Event, step and arrival times (within a flight)."""
POSITION = symmetric(1000.0, "m")
SPEED = symmetric(20.0, "m/s")
ANGLE = symmetric(180.0, "deg")
RATE = symmetric(720.0, "deg/s")
HEADING = symmetric(360.0, "deg")
SIZE = closed(0.001, 100.0, "m")
"""Obstacle radii, half-widths and depths; the rendezvous separation: from 1 mm (below it a
building's weights ``(a/R)^N`` of eq. 3.41 overflow: ``half_width = [100, 1e-300]`` did)."""
TOLERANCE = positive(10.0, "m")
DIVERGENCE_LIMIT = 1e4
"""A state or estimate component beyond this (m, m/s, rad) means the flight, or its estimate, diverged."""
DELAY = closed(0.0, 1.0, "s")
"""Measurement-to-control delay (the thesis's is 0.1 s)."""

# -- wind ----------------------------------------------------------------------------------------
WIND = symmetric(30.0, "m/s")
"""Wind and gust means: up to a gale (the thesis's strongest is 2 m/s, the X-Pro's rating 11)."""
GUST_VARIANCE = closed(0.0, 25.0, "(m/s)^2")
GUST_PERIOD = Range(0.001, 10.0, unit="s")

# -- sensing (chapter 7) ------------------------------------------------------------------------
SENSOR_RATE = positive(10_000.0, "Hz")
"""Sample rate of a position sensor, estimator or filter: above 0, at most 10 kHz (a motion-capture
system runs at 100-500 Hz, the thesis's instrumentation at 20 Hz; faster would only cost time)."""
NOISE = Range(0.0, None, unit="(std)")
"""A noise standard deviation or error bound: >= 0."""
DROPOUT = Range(0.0, 1.0, hi_open=True)
"""Probability that a sample is lost: in [0, 1) (1 would be a sensor that sees nothing)."""

GROUND_CLAMP = Range(0.25, 10.0, lo_open=True, unit="rotor radii")
"""The ground-effect clamp height h_min / R: above 1/4, where Cheeseman–Bennett's factor diverges."""

PLANT_MASS = closed(0.2, 5.0, "kg")
"""A flight's true vehicle mass when it differs from the model's (section 4.2.4, Fig. 4.16): the
thesis's vehicles weigh 0.444 kg and 2.3 kg; this is about half the lighter to twice the heavier.
A zero or negative mass is no vehicle (a flight of -0.4 kg was once 'ok')."""

CONTROL_PERIOD = closed(1e-3, 1.0, "s")
"""The controller's sampling period: 1 Hz to 1 kHz (the thesis's is 20 Hz, section 7.2.1); a zero
period ends the process inside Drake (a zero-period ZeroOrderHold)."""
MARGIN_PERIOD = closed(0.01, 0.5, "s")
"""Control period of a latency-margin study: below 10 ms its companion matrix over the delay
line (12 states per period of delay) outgrows a quick eigenvalue solve."""

# -- planner options ------------------------------------------------------------------------------
NODE_MARGIN = closed(0.0, 1.0)
"""A planner's node margin (natural units, or a fraction of a bound's range)."""
OBSTACLE_MARGIN = closed(0.0, 10.0, "m")
GRID_FACTOR = closed(1, 32)
"""Obstacle rows per node interval."""
REFINEMENTS = closed(0, 50)
ITERATIONS = closed(1, 100_000)
"""A solver's iteration limit."""
SPEED_SMOOTHING = Range(0.0, 10.0, lo_open=True, unit="m/s")
COST_WEIGHT = closed(0.0, 1e6)
"""A cost term's weight (P1-P3 of eq. 3.48 and 5.49, P_gamma of eq. 5.53)."""
REST_SPEED = Range(0.0, 5.0, lo_open=True, unit="m/s")
SPEED_FREE = closed(1, 10)
"""Free coefficients of the direct method's speed polynomial."""

# -- vehicles ------------------------------------------------------------------------------------
VEHICLE_CONSTANT = Range(0.0, 1e6, lo_open=True)
"""Every physical constant of a vehicle (mass, inertia, lengths, powerplant and rotor constants)
and every control limit is a positive finite number: a zero mass or inertia divides by zero in
eq. 2.57-2.58, and the integrator then never ends."""

# -- counts in a mission file --------------------------------------------------------------------
MAX_OBSTACLES = 50
MAX_EVENTS = 50
MAX_SETPOINT_STEPS = 100
MAX_VEHICLES = 1000
RENDEZVOUS_STEPS = closed(1, 1000)
MAX_VEHICLE_STEPS = 20_000
"""vehicles × steps of a rendezvous (the file's, or ``--steps``): the law's work grows with it
(1000 vehicles × 1 step took 45 s with its summary and figures), so the largest, 1000 vehicles
× 20 steps or 20 × 1000, runs in minutes, not the hours of 1000 × 1000 (docs/mission-files.md)."""
MAX_FLOWN_VEHICLES = 50
"""Most vehicles of a *flown* rendezvous (the thesis flies 5): each is a whole combined
controller around its own plant and senses all the others (a 1000-vehicle swarm needed 7.6 GB
before it was refused); ``--kinematic`` takes up to :data:`MAX_VEHICLES`."""
MAX_FLOWN_VEHICLE_SECONDS = 3000.0
"""vehicles × steps × step_s of a flown rendezvous: the time grows with it (0.02–0.07 s of
wall time a simulated vehicle-second), so the largest (5 vehicles × 600 s, 50 × 60 s) flies in
minutes, not hours (docs/mission-files.md)."""
VISIBILITY = positive(1000.0, "m")
STEP_TIME = positive(600.0, "s")
SUPERELLIPSE_EXPONENT = closed(4, 32)
"""N of a building (eq. 3.40; the thesis's is 12). From 4: mission vii with N = 2 or 3 flew for
8–10 times as long as with N = 4, 12 or 32 (its re-plans around the rounder columns kept failing
and were retried every 0.5 s to the end of the flight: docs/decisions.md)."""
SETPOINT_VALUE = symmetric(1000.0)
"""A set-point step's new value: m, m/s, deg or deg/s."""

# -- options -------------------------------------------------------------------------------------
SEED = closed(0, 2**32 - 1)
"""Seeds of numpy's ``default_rng`` (and so of every random source)."""
ORDER = closed(1, 20)
"""Polynomial order M of an output-space basis (the thesis's is 5; FLIGHT_PLAN's 9)."""
DIRECT_ORDER = closed(5, 20)
"""Polynomial order of the direct method's path (eq. 5.23 needs 5; the default is 7)."""
NODES = closed(4, 200)
"""Optimisation nodes a plan may be asked for (refinement may add more)."""
SAMPLES = closed(2, 100_000)
"""Points of a plan's written samples."""
GRID = closed(3, 401)
"""Points per angle axis of the stability envelope (Fig. 4.5 uses 61)."""
LATENCY = closed(0.0, 10.0, "s")
"""A re-plan's modelled computation time."""
SENSING_RANGE = positive(1000.0, "m")
WORKERS = closed(1, 256)
"""Worker processes of a sweep (``--workers``)."""
MAX_RUNS = 100_000
"""Most runs in one sweep: grid points × random draws × seeds (and each of ``random.runs``,
``seeds.count`` alone), checked before anything is drawn."""
ARRIVAL_WEIGHT = closed(0.0, 1.0)
"""w of eq. 5.49."""
