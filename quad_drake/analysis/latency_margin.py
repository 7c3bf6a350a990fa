"""The latency margin of the LQR hover loop (sections 4.2.3, 7.2.2, 8.7.2): the largest
measurement delay that keeps the linearised loop stable, bracketed by flights.

The loop is the one flown (:mod:`quad_drake.diagrams.lqr_tracking`): the state is sampled every
``T`` (the control period), the LQR (eq. 4.7) and, on the full model, the mixer act on the
sample, and their output is held until the next one. A measurement delay ``d = n T + tau``
(``0 <= tau < T``) is kept as discrete state, not a Padé guess: with the plant (``u``, and the
mixer's measured ``x``, to ``x``) linearised at hover by Drake (``A``, ``B``) and discretised
exactly,

    x[k+1] = Phi x[k] + Gamma0 v[k-n] + Gamma1 v[k-n-1],   v[j] = G x[j] = [-K; I] x[j]

with ``Phi = e^(A T)``, ``Gamma0 = int_0^(T-tau) e^(A s) ds B`` (the held sample of ``n`` periods
before, applied over the last ``T - tau`` of the period) and ``Gamma1 = e^(A (T-tau)) int_0^tau
e^(A s) ds B`` (the one before it, still applied over the first ``tau``) — the modified
z-transform of a delayed zero-order hold. The loop is stable while the spectral radius of the
companion matrix over ``[x[k], ..., x[k-n-1]]`` is below 1; :func:`latency_margin` scans the
delay in whole periods and bisects the first crossing. Flights of the nonlinear loop at the whole
periods on either side of the margin (a delay line holds whole periods only) confirm it: the one
below settles, the one above does not.

At hover the full model behind the mixer linearises to the control model exactly (the mixer
inverts eq. A.1–A.5 about the measured state, whose own Jacobian cancels), so the two models
share a margin; their flights differ (saturation, the nonlinear terms). The margin tends to the
continuous loop's delay margin (phase margin over crossover, per decoupled channel at hover)
less half a period, the zero-order hold's own lag.

With the estimator in the loop (``feedback="sensors"``, chapter 7's groundstation) the delay is
the estimate's: the EKF fuses each sample at its stamp and predicts through the downlink's
50 + 5 ms to its update instant ``k T + o`` (``o`` = 0.056 s, :class:`~quad_drake.systems.estimator.EkfConfig`),
and the controller receives that estimate ``d`` later (the groundstation's computation and the
command uplink, which no stamp records: :attr:`~quad_drake.diagrams.lqr_tracking.LqrConfig.estimate_delay_s`).
At hover the EKF is the steady-state Kalman filter of its hover model (Drake's
``DiscreteTimeSteadyStateKalmanFilter``, :func:`~quad_drake.systems.estimator.hover_kalman_gain`;
one motion-capture frame and one IMU packet fused per period, at the same stamp, as flown), the
gyros read through the flown RC filter and notch (:class:`GyroChain`), and the loop over ``[x[k],
x[k-1], x_f[k-2], u[k-1], u[k-2], r[k-1], r[k-2], y[k-1], y[k-2], e[k-2], ..., e[k-2-j]]`` (true
state, filtered estimate, commands, the gyro chain's RC and notch outputs, the predicted
estimates on their way) is again a companion matrix. A controller sampling at ``k T`` reads the estimate of update ``k - 2 - j``,
``j`` the whole periods the delay passes beyond the estimate's age ``2 T - o`` (44 ms): the loop
changes only there, and the margin is ``2 T - o + (j* - 1) T`` for the first unstable ``j*``.
With ideal gyros (:meth:`GyroChain.ideal`) the separation principle holds (the EKF's model is
the plant's linearisation): the loop's spectrum is the truth-fed loop's at the estimate's whole
age ``2 T - o + j T`` together with the filter error's, so the loop is stable while that age is
below the truth-fed margin — the prediction removes the link's delay, and what is left is the
estimate's age. The flown gyro chain, which the EKF does not model, breaks it and costs a period.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer
from scipy.linalg import expm

from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.control_model import ControlModel
from quad_drake.dynamics.full_model import FullModel
from quad_drake.dynamics.mixer import Mixer
from quad_drake.dynamics.operating_point import HOVER_INPUT, hover_state, linearize_system
from quad_drake.dynamics.linear import hover_linearization
from quad_drake.names import FEEDBACKS, MODELS, WEIGHT_SETS
from quad_drake.simulation import FlightDivergedError, flight_log, flight_simulator
from quad_drake.systems.estimator import EkfConfig, hover_kalman_gain, hover_model
from quad_drake.systems.lqr import lqr_gain
from quad_drake.systems.notch import NotchConfig, TrackingNotch
from quad_drake.systems.position_sensors import Mocap
from quad_drake.systems.sensors import SensorConfig, SensorSteps
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle

MAX_DELAY_S = 3.0
"""Longest delay scanned (s); a loop stable beyond it is reported with ``margin_s`` None."""
DISTURBANCE = 0.05
"""The bracketing flights start this far (its largest entry, m or rad) along the mode that
crosses the unit circle at the margin, so a slow mode the weights barely control (the thesis
weights' x, y and yaw, eq. 4.8–4.10) does not hide whether that one decays."""
DIVERGED_OFFSET = 20.0
"""A bracketing flight whose offset from hover exceeds this many times :data:`DISTURBANCE` has diverged."""
MODE_SHARE = 0.1
"""A bracketing flight is judged on the states its mode moves by at least this share of its largest entry."""
HOVER_AT = (0.0, 0.0, -2.0)


@dataclass(frozen=True)
class PlantLinearization:
    """``x' = A x + B v``, ``v = (u, x_meas)`` (16), at hover, from Drake's ``Linearize``."""

    A: np.ndarray
    B: np.ndarray


def plant_linearization(model: str, vehicle: Vehicle = DRAGANFLYER_V) -> PlantLinearization:
    """The plant as the LQR sees it, linearised at hover by Drake: the control model (eq. 2.31),
    or the full model (Appendix A) behind the mixer, whose measured-state input is ``x_meas``."""
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; known: {', '.join(MODELS)}")
    builder = DiagramBuilder()
    split = builder.AddSystem(Demultiplexer([4, 12]))
    builder.ExportInput(split.get_input_port(), "v")
    if model == "full":
        plant = builder.AddNamedSystem("plant", FullModel(vehicle))
        mixer = builder.AddNamedSystem("mixer", Mixer(vehicle))
        builder.Connect(split.get_output_port(0), mixer.GetInputPort("u"))
        builder.Connect(split.get_output_port(1), mixer.GetInputPort("x"))
        builder.Connect(mixer.GetOutputPort("voltages"), plant.GetInputPort("voltages"))
    else:
        plant = builder.AddNamedSystem("plant", ControlModel(vehicle))
        builder.Connect(split.get_output_port(0), plant.GetInputPort("u"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(3))).get_output_port(), plant.GetInputPort("wind"))
    builder.ExportOutput(plant.GetOutputPort("x"), "x")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    x = hover_state(HOVER_AT)
    plant.set_state(plant.GetMyMutableContextFromRoot(context), x)
    diagram.get_input_port(0).FixValue(context, np.concatenate([HOVER_INPUT, x]))
    linear = linearize_system(diagram, context)
    return PlantLinearization(np.array(linear.A()), np.array(linear.B()))


def _integrals(A, B, t):
    """``(e^(A t), int_0^t e^(A s) ds B)`` from one matrix exponential."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = expm(block * t)
    return e[:n, :n], e[:n, n:]


def _loop_matrix(plant: PlantLinearization, K, period_s: float, delay_s: float) -> np.ndarray:
    """The companion matrix of the sampled loop with measurement delay ``delay_s``."""
    n_steps = int(math.floor(delay_s / period_s + 1e-9))
    tau = max(delay_s - n_steps * period_s, 0.0)
    phi, _ = _integrals(plant.A, plant.B, period_s)
    head, gamma0 = _integrals(plant.A, plant.B, period_s - tau)
    _, late = _integrals(plant.A, plant.B, tau)
    gamma1 = head @ late
    G = np.vstack([-np.asarray(K), np.eye(12)])
    blocks = n_steps + 2
    M = np.zeros((12 * blocks, 12 * blocks))
    M[:12, :12] = phi
    M[:12, 12 * n_steps:12 * (n_steps + 1)] += gamma0 @ G
    M[:12, 12 * (n_steps + 1):] += gamma1 @ G
    M[12:, :-12] = np.eye(12 * (blocks - 1))
    return M


def _radius(M) -> float:
    """The largest eigenvalue magnitude of ``M``."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def spectral_radius(plant: PlantLinearization, K, period_s: float, delay_s: float) -> float:
    """The largest eigenvalue magnitude of the sampled loop with measurement delay ``delay_s``."""
    return _radius(_loop_matrix(plant, K, period_s, delay_s))


@dataclass(frozen=True)
class GyroChain:
    """What stands between the body rates and the EKF's gyro reading, linear at hover: the RC
    filter's discrete form per axis, ``r_k = a r_{k-1} + b_prev w_{k-1} + b_now w_k``
    (:attr:`~quad_drake.systems.sensors.SensorSteps.rigid_body_filter`), then the rotor-tracking
    notch ``(b, a)`` at the hover rotor frequency (None: passed; :class:`~quad_drake.systems.notch.TrackingNotch`)."""

    a: np.ndarray
    b_prev: np.ndarray
    b_now: np.ndarray
    notch: tuple | None

    @classmethod
    def ideal(cls) -> "GyroChain":
        """Gyros reading the body rates at their stamp (the EKF's own measurement model)."""
        return cls(np.zeros(3), np.zeros(3), np.ones(3), None)


def gyro_chain(sensors: SensorConfig = SensorConfig(), vehicle: Vehicle = DRAGANFLYER_V, notch: bool = True) -> GyroChain:
    """The flown gyro chain (:func:`~quad_drake.diagrams.estimation.add_estimation`) at hover."""
    a, b_prev, b_now = (c[:3] for c in SensorSteps(sensors).rigid_body_filter)
    coefficients = None
    if notch:
        tracker = TrackingNotch(3, NotchConfig(rate_hz=sensors.sample_rate_hz, vehicle=vehicle))
        coefficients = tracker.coefficients(np.full(4, vehicle.hover_voltage))
    return GyroChain(a, b_prev, b_now, coefficients)


@dataclass(frozen=True)
class EstimatorLinearization:
    """The EKF at hover as the sensors-fed loop's analysis sees it (module doc): its discretised
    hover model ``F``, ``Gd``, measurement matrix ``C`` (gyros, ranger, motion capture),
    steady-state filter gain ``Lf`` (``x_f = x_p + Lf (y - C x_p)``), the prediction from a stamp
    over the update's offset beyond one period (``Phi_o``, ``Gamma_o``), the age ``2 T - o`` of
    the estimate a control instant reads, and the ``gyro`` chain the readings come through."""

    F: np.ndarray
    Gd: np.ndarray
    C: np.ndarray
    Lf: np.ndarray
    phi_offset: np.ndarray
    gamma_offset: np.ndarray
    age_s: float
    gyro: GyroChain


def estimator_linearization(period_s: float = 0.05, vehicle: Vehicle = DRAGANFLYER_V,
                            gyro: GyroChain | None = None) -> EstimatorLinearization:
    """The EKF of a sensors-fed loop with control period ``period_s`` at hover (module doc), its
    gyros read through ``gyro`` (default: :func:`gyro_chain`, the flown one). Raises ValueError
    unless the EKF updates once per control period, between one and two periods after its
    samples (the configuration flown)."""
    config = EkfConfig(command_period_s=period_s, vehicle=vehicle)
    T, offset = config.period_s, config.sample_offset_s
    if abs(T - period_s) > 1e-12 or not T < offset < 2 * T:
        raise ValueError(f"the estimator's margin needs the control period of the EKF's {T:g} s updates "
                         f"(got period {period_s:g} s)")
    position = Mocap()
    F, Gd, C, _, _ = hover_model(config, position)
    Lf = np.linalg.solve(F, hover_kalman_gain(config, position))
    lin = hover_linearization(vehicle)
    phi_offset, gamma_offset = _integrals(lin.A, lin.B, offset - T)
    gyro = gyro_chain(config.sensors, vehicle) if gyro is None else gyro
    return EstimatorLinearization(F, Gd, C, Lf, phi_offset, gamma_offset, round(2 * T - offset, 12), gyro)


def _sensors_loop_matrix(plant: PlantLinearization, K, estimator: EstimatorLinearization, period_s: float,
                         periods: int) -> np.ndarray:
    """The companion matrix of the sensors-fed loop whose controller reads the estimate of the
    update ``2 + periods`` before (module doc), by one step of the loop applied to each basis
    state: the true state now and one sample ago, the filtered estimate, the two latest
    commands, the gyro chain's memory (RC output and notch output, one and two samples ago) and
    the estimates on their way to the controller."""
    phi, gamma = _integrals(plant.A, plant.B, period_s)
    G = np.vstack([-np.asarray(K), np.eye(12)])
    e, g = estimator, estimator.gyro
    filter_step = np.eye(12) - e.Lf @ e.C
    sizes = [12, 12, 12, 4, 4, 3, 3, 3, 3] + [12] * (periods + 1)
    cuts = np.cumsum(sizes)[:-1]
    rates = slice(9, 12)  # at hover the gyros read the Euler rates

    def step(z):
        x, x_last, x_f, u_last, u_before, r1, r2, y1, y2, *queue = np.split(z, cuts)
        v = G @ queue[periods]
        r = g.a * r1 + g.b_prev * x_last[rates] + g.b_now * x[rates]
        if g.notch is None:
            y = r
        else:
            (b0, b1, b2), (_, a1, a2) = g.notch
            y = b0 * r + b1 * r1 + b2 * r2 - a1 * y1 - a2 * y2
        reading = e.C @ x_last  # the sample of the period before, fused now
        reading[:3] = y1
        x_f = filter_step @ (e.F @ x_f + e.Gd @ u_before) + e.Lf @ reading
        estimate = e.phi_offset @ (e.F @ x_f + e.Gd @ u_last) + e.gamma_offset @ v[:4]
        return np.concatenate([phi @ x + gamma @ v, x, x_f, v[:4], u_last, r, r1, y, y1, estimate, *queue[:-1]])

    return np.column_stack([step(column) for column in np.eye(sum(sizes))])


def estimate_periods(delay_s: float, age_s: float, period_s: float) -> int:
    """The whole periods ``j`` an estimate delayed by ``delay_s`` falls behind (module doc): the
    controller reads the update ``2 + j`` before."""
    return max(0, math.ceil((delay_s - age_s) / period_s - 1e-9))


def filter_error_radius(estimator: EstimatorLinearization) -> float:
    """The spectral radius of the steady-state filter's error, ``(I - Lf C) F``."""
    e = estimator
    return _radius((np.eye(12) - e.Lf @ e.C) @ e.F)


class HoverLoop:
    """The hover loop of one case as a function of the delay: its spectral radius and least
    stable mode (truth-fed: :func:`spectral_radius`; sensors-fed: the module doc's loop)."""

    def __init__(self, weights: str, model: str, feedback: str, period_s: float, vehicle: Vehicle = DRAGANFLYER_V):
        if weights not in WEIGHT_SETS:
            raise ValueError(f"unknown weights {weights!r}; known: {', '.join(WEIGHT_SETS)}")
        if feedback not in FEEDBACKS:
            raise ValueError(f"unknown feedback {feedback!r}; known: {', '.join(FEEDBACKS)}")
        self.feedback, self.period_s = feedback, period_s
        self.plant, self.K = plant_linearization(model, vehicle), lqr_gain(vehicle, weights)
        self.estimator = estimator_linearization(period_s, vehicle) if feedback == "sensors" else None

    def matrix(self, delay_s: float) -> np.ndarray:
        if self.estimator is None:
            return _loop_matrix(self.plant, self.K, self.period_s, delay_s)
        periods = estimate_periods(delay_s, self.estimator.age_s, self.period_s)
        return _sensors_loop_matrix(self.plant, self.K, self.estimator, self.period_s, periods)

    def radius(self, delay_s: float) -> float:
        return _radius(self.matrix(delay_s))

    def mode(self, delay_s: float) -> np.ndarray:
        """The state part (12, largest entry 1) of the least stable mode at ``delay_s``."""
        values, vectors = np.linalg.eig(self.matrix(delay_s))
        mode = np.real(vectors[:12, np.argmax(np.abs(values))])
        return mode / mode[np.argmax(np.abs(mode))]

    def margin(self, tolerance_s: float = 1e-4) -> tuple[float | None, float]:
        """``(margin_s, spectral radius at no delay)``: truth-fed, the whole periods scanned and the
        first crossing bisected; sensors-fed, the loop changes only at ``age + j T``, so the
        margin is the last such point before the first unstable ``j``."""
        at_zero = self.radius(0.0)
        if at_zero >= 1.0:
            return 0.0, at_zero
        step = self.period_s
        if self.estimator is not None:
            age = self.estimator.age_s
            for j in range(1, int(MAX_DELAY_S / step) + 1):
                if age + j * step > MAX_DELAY_S + 1e-12:
                    break
                if self.radius(age + j * step) >= 1.0:
                    return round(age + (j - 1) * step, 12), at_zero
            return None, at_zero
        low = 0.0
        while low + step <= MAX_DELAY_S + 1e-12:
            if self.radius(low + step) >= 1.0:
                high = low + step
                while high - low > tolerance_s:
                    middle = 0.5 * (low + high)
                    low, high = (middle, high) if self.radius(middle) < 1.0 else (low, middle)
                return low, at_zero
            low += step
        return None, at_zero


@dataclass(frozen=True)
class MarginCase:
    """One case of the margin: its loop, its margin and the flights that bracket it."""

    weights: str
    model: str
    period_s: float
    margin_s: float | None
    """Largest stable delay (s); None: stable over the whole scan (:data:`MAX_DELAY_S`)."""
    radius_at_zero: float
    feedback: str = "truth"
    """What the controller is fed: the true state, or the EKF's estimate (the delay is then the estimate's)."""
    below_s: float | None = None
    below_settled: bool | None = None
    above_s: float | None = None
    above_settled: bool | None = None

    def to_json(self) -> dict:
        return asdict(self)

    @property
    def label(self) -> str:
        """The loop in a few words, e.g. ``identity, control, on sensors``."""
        return f"{self.weights}, {self.model}, on {self.feedback}"

    @property
    def bracketed(self) -> bool:
        """The flights agree with the margin: settled just below it, not just above."""
        return self.below_settled is True and self.above_settled is False


def latency_margin(weights: str, model: str, period_s: float = 0.05, vehicle: Vehicle = DRAGANFLYER_V,
                   tolerance_s: float = 1e-4, feedback: str = "truth") -> tuple[float | None, float]:
    """``(margin_s, spectral radius at no delay)`` of the hover loop with ``weights`` on ``model``,
    fed the truth or the estimate (module doc)."""
    return HoverLoop(weights, model, feedback, period_s, vehicle).margin(tolerance_s)


def settles(weights: str, model: str, period_s: float, delay_s: float, mode, duration_s: float = 30.0,
            feedback: str = "truth") -> bool:
    """Whether the nonlinear hover loop with measurement delay ``delay_s`` (a whole number of
    periods; sensors-fed: the estimate's delay, with the sensors' noise and the EKF), started
    :data:`DISTURBANCE` along ``mode`` (12), returns: its largest offset in the states the mode
    moves (:data:`MODE_SHARE` of its largest entry or more) over the last 5 s below that of the
    first 5 s (the others, e.g. the thesis weights' barely held x and y, may wander on the
    sensors' noise). A flight whose offset there grows past :data:`DIVERGED_OFFSET` times the
    start's is stopped (an oscillation growing without bound makes the error-controlled
    integrator crawl): it does not return."""
    setpoint = hover_state(HOVER_AT)
    hover = dict(weights=weights, model=model, control_period_s=period_s, setpoints=((0.0, tuple(setpoint)),))
    if feedback == "sensors":
        config = LqrConfig(**hover, feedback="sensors", estimate_delay_s=delay_s)
    else:
        config = LqrConfig(**hover, delay_s=delay_s, sensors=None)
    built = build_lqr_diagram(config)
    mode = np.asarray(mode, float)
    simulator = flight_simulator(built, setpoint + DISTURBANCE * mode, 1e-4)
    plant = built.plant
    moved = np.abs(mode) >= MODE_SHARE * np.abs(mode).max()

    def monitor(context):
        x = plant.GetOutputPort("x").Eval(plant.GetMyContextFromRoot(context))
        diverged = not np.all(np.abs(x - setpoint)[moved] < DIVERGED_OFFSET * DISTURBANCE)
        return EventStatus.ReachedTermination(plant, "diverged") if diverged else EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    try:
        status = simulator.AdvanceTo(duration_s)
        log = flight_log(built, simulator.get_context())
    except (RuntimeError, FlightDivergedError):
        return False
    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
        return False
    offset = np.abs(log["x"] - setpoint)[:, moved].max(axis=1)
    first, last = offset[log.t < 5.0], offset[log.t >= duration_s - 5.0]
    return bool(np.all(np.isfinite(last)) and last.max() < first.max())


def margin_case(weights: str, model: str, period_s: float = 0.05, flights: bool = True,
                feedback: str = "truth") -> MarginCase:
    """The margin of one loop and, with ``flights``, the flights at the whole periods around it."""
    loop = HoverLoop(weights, model, feedback, period_s)
    margin, at_zero = loop.margin()
    case = MarginCase(weights, model, period_s, margin, at_zero, feedback)
    if not flights or margin is None:
        return case
    mode = loop.mode(margin + 1e-3)
    below = math.floor(margin / period_s + 1e-9) * period_s
    above = below + period_s
    return MarginCase(weights, model, period_s, margin, at_zero, feedback,
                      round(below, 9), settles(weights, model, period_s, below, mode, feedback=feedback),
                      round(above, 9), settles(weights, model, period_s, above, mode, feedback=feedback))


def margin_table(cases: list[MarginCase]) -> str:
    """The cases as a Markdown table."""
    lines = ["| weights | model | fed | T (s) | spectral radius, no delay | margin (s) | flight below | flight above |",
             "|---|---|---|---|---|---|---|---|"]
    for c in cases:
        margin = "> %.1f" % MAX_DELAY_S if c.margin_s is None else f"{c.margin_s:.4f}"
        below = "—" if c.below_s is None else f"{c.below_s:.2f} s: {'settles' if c.below_settled else 'diverges'}"
        above = "—" if c.above_s is None else f"{c.above_s:.2f} s: {'settles' if c.above_settled else 'diverges'}"
        lines.append(f"| {c.weights} | {c.model} | {c.feedback} | {c.period_s:g} | {c.radius_at_zero:.4f} | {margin} | {below} | {above} |")
    return "\n".join(lines)


def radius_curve(case: MarginCase, points: int = 121) -> tuple[np.ndarray, np.ndarray]:
    """``(delays, spectral radii)`` of ``case``'s loop from no delay to twice its margin (or
    :data:`MAX_DELAY_S`)."""
    loop = HoverLoop(case.weights, case.model, case.feedback, case.period_s)
    end = MAX_DELAY_S if case.margin_s is None else 2 * max(case.margin_s, case.period_s)
    delays = np.linspace(0.0, end, points)
    return delays, np.array([loop.radius(d) for d in delays])


def latency_study(weights=WEIGHT_SETS, models=MODELS, period_s: float = 0.05, flights: bool = True,
                  progress=None, feedbacks=None) -> list[MarginCase]:
    """:func:`margin_case` for every weight set, model and feedback named (None: both when the
    loop runs at the EKF's period, else the truth); ``progress(done, total)``."""
    if feedbacks is None:
        feedbacks = FEEDBACKS if abs(period_s - EkfConfig().period_s) < 1e-12 else ("truth",)
    loops = [(w, m, f) for f in feedbacks for w in weights for m in models]
    cases = []
    for w, m, f in loops:
        cases.append(margin_case(w, m, period_s, flights, f))
        if progress is not None:
            progress(len(cases), len(loops))
    return cases
