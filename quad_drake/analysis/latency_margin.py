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
from quad_drake.names import MODELS, WEIGHT_SETS
from quad_drake.simulation import FlightDivergedError, flight_log, flight_simulator
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle

MAX_DELAY_S = 3.0
"""Longest delay scanned (s); a loop stable beyond it is reported with ``margin_s`` None."""
DISTURBANCE = 0.05
"""The bracketing flights start this far (its largest entry, m or rad) along the mode that
crosses the unit circle at the margin, so a slow mode the weights barely control (the thesis
weights' x, y and yaw, eq. 4.8–4.10) does not hide whether that one decays."""
DIVERGED_OFFSET = 20.0
"""A bracketing flight whose offset from hover exceeds this many times :data:`DISTURBANCE` has diverged."""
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


def spectral_radius(plant: PlantLinearization, K, period_s: float, delay_s: float) -> float:
    """The largest eigenvalue magnitude of the sampled loop with measurement delay ``delay_s``."""
    return float(np.max(np.abs(np.linalg.eigvals(_loop_matrix(plant, K, period_s, delay_s)))))


def critical_mode(plant: PlantLinearization, K, period_s: float, delay_s: float) -> np.ndarray:
    """The state part (12, largest entry 1) of the loop's least stable mode at ``delay_s``: just
    past the margin, the mode that crossed the unit circle."""
    values, vectors = np.linalg.eig(_loop_matrix(plant, K, period_s, delay_s))
    mode = np.real(vectors[:12, np.argmax(np.abs(values))])
    return mode / mode[np.argmax(np.abs(mode))]


@dataclass(frozen=True)
class MarginCase:
    """One case of the margin: its loop, its margin and the flights that bracket it."""

    weights: str
    model: str
    period_s: float
    margin_s: float | None
    """Largest stable delay (s); None: stable over the whole scan (:data:`MAX_DELAY_S`)."""
    radius_at_zero: float
    below_s: float | None = None
    below_settled: bool | None = None
    above_s: float | None = None
    above_settled: bool | None = None

    def to_json(self) -> dict:
        return asdict(self)

    @property
    def bracketed(self) -> bool:
        """The flights agree with the margin: settled just below it, not just above."""
        return self.below_settled is True and self.above_settled is False


def latency_margin(weights: str, model: str, period_s: float = 0.05, vehicle: Vehicle = DRAGANFLYER_V,
                   tolerance_s: float = 1e-4) -> tuple[float | None, float]:
    """``(margin_s, spectral radius at no delay)`` of the hover loop with ``weights`` on ``model``."""
    if weights not in WEIGHT_SETS:
        raise ValueError(f"unknown weights {weights!r}; known: {', '.join(WEIGHT_SETS)}")
    plant, K = plant_linearization(model, vehicle), lqr_gain(vehicle, weights)
    radius = lambda d: spectral_radius(plant, K, period_s, d)  # noqa: E731
    at_zero = radius(0.0)
    if at_zero >= 1.0:
        return 0.0, at_zero
    step = period_s  # whole periods, then the first crossing bisected
    low = 0.0
    while low + step <= MAX_DELAY_S + 1e-12:
        if radius(low + step) >= 1.0:
            high = low + step
            while high - low > tolerance_s:
                middle = 0.5 * (low + high)
                low, high = (middle, high) if radius(middle) < 1.0 else (low, middle)
            return low, at_zero
        low += step
    return None, at_zero


def settles(weights: str, model: str, period_s: float, delay_s: float, mode, duration_s: float = 30.0) -> bool:
    """Whether the nonlinear hover loop with measurement delay ``delay_s`` (a whole number of
    periods), started :data:`DISTURBANCE` along ``mode`` (12), returns: its largest offset in the
    last 5 s below that of the first 5 s. A flight whose offset grows past
    :data:`DIVERGED_OFFSET` times the start's is stopped there (an oscillation growing without
    bound makes the error-controlled integrator crawl): it does not return."""
    setpoint = hover_state(HOVER_AT)
    config = LqrConfig(weights=weights, model=model, control_period_s=period_s, delay_s=delay_s,
                       setpoints=((0.0, tuple(setpoint)),), sensors=None)
    built = build_lqr_diagram(config)
    simulator = flight_simulator(built, setpoint + DISTURBANCE * np.asarray(mode), 1e-4)
    plant = built.plant

    def monitor(context):
        x = plant.GetOutputPort("x").Eval(plant.GetMyContextFromRoot(context))
        diverged = not np.all(np.abs(x - setpoint) < DIVERGED_OFFSET * DISTURBANCE)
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
    offset = np.abs(log["x"] - setpoint).max(axis=1)
    first, last = offset[log.t < 5.0], offset[log.t >= duration_s - 5.0]
    return bool(np.all(np.isfinite(last)) and last.max() < first.max())


def margin_case(weights: str, model: str, period_s: float = 0.05, flights: bool = True) -> MarginCase:
    """The margin of one loop and, with ``flights``, the flights at the whole periods around it."""
    margin, at_zero = latency_margin(weights, model, period_s)
    case = MarginCase(weights, model, period_s, margin, at_zero)
    if not flights or margin is None:
        return case
    mode = critical_mode(plant_linearization(model), lqr_gain(weights=weights), period_s, margin + 1e-3)
    below = math.floor(margin / period_s + 1e-9) * period_s
    above = below + period_s
    return MarginCase(weights, model, period_s, margin, at_zero,
                      round(below, 9), settles(weights, model, period_s, below, mode),
                      round(above, 9), settles(weights, model, period_s, above, mode))


def margin_table(cases: list[MarginCase]) -> str:
    """The cases as a Markdown table."""
    lines = ["| weights | model | T (s) | spectral radius, no delay | margin (s) | flight below | flight above |",
             "|---|---|---|---|---|---|---|"]
    for c in cases:
        margin = "> %.1f" % MAX_DELAY_S if c.margin_s is None else f"{c.margin_s:.4f}"
        below = "—" if c.below_s is None else f"{c.below_s:.2f} s: {'settles' if c.below_settled else 'diverges'}"
        above = "—" if c.above_s is None else f"{c.above_s:.2f} s: {'settles' if c.above_settled else 'diverges'}"
        lines.append(f"| {c.weights} | {c.model} | {c.period_s:g} | {c.radius_at_zero:.4f} | {margin} | {below} | {above} |")
    return "\n".join(lines)


def radius_curve(case: MarginCase, points: int = 121) -> tuple[np.ndarray, np.ndarray]:
    """``(delays, spectral radii)`` of ``case``'s loop from no delay to twice its margin (or
    :data:`MAX_DELAY_S`)."""
    plant, K = plant_linearization(case.model), lqr_gain(weights=case.weights)
    end = MAX_DELAY_S if case.margin_s is None else 2 * max(case.margin_s, case.period_s)
    delays = np.linspace(0.0, end, points)
    return delays, np.array([spectral_radius(plant, K, case.period_s, d) for d in delays])


def latency_study(weights=WEIGHT_SETS, models=MODELS, period_s: float = 0.05, flights: bool = True,
                  progress=None) -> list[MarginCase]:
    """:func:`margin_case` for every weight set and model named; ``progress(done, total)``."""
    pairs = [(w, m) for w in weights for m in models]
    cases = []
    for w, m in pairs:
        cases.append(margin_case(w, m, period_s, flights))
        if progress is not None:
            progress(len(cases), len(pairs))
    return cases
