"""The trajectory generator as a Drake system (Fig. 1.6's and Fig. 4.17's outer loop).

:class:`TrajectoryGenerator` holds the reference being flown in abstract state and outputs its
``x_ref``, ``u_ref`` at the context time; on the update switch's request it re-plans from the
measured state through a :class:`~quad_drake.online.planners.FlightPlanner` (either planner, via
the :class:`~quad_drake.planning.solve.Planner` protocol), keeps the old reference when the
re-plan fails, hovers on an immediate threat, and can model the solve's computation time as
latency. :class:`MbpcController` is section 4.1's predictive controller: the same generator
re-solving every tick. Every re-plan is recorded as a :class:`Replan`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from quad_drake.flatness import FlatnessSingularityError
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.limits import LATENCY
from quad_drake.online.switch import KEEP, Decision
from quad_drake.online.world import World
from quad_drake.planning.problem import PlanFailedError, PlanningError
from quad_drake.systems.abstract_ports import declare_typed_input, eval_typed
from quad_drake.vehicle import G

ATTITUDE = [6, 7, 9, 10]
"""Roll, pitch and their rates in the 12-state (docs/conventions.md): what the inner loop
tracks of the reference (:meth:`TrajectoryGenerator.measured_start`)."""


@dataclass(frozen=True)
class Active:
    """The reference being flown: a plan started at ``start_time`` s in ``world`` (the
    :class:`~quad_drake.online.world.World` it was planned in), or a hover at ``hover``
    (12-state) while no safe plan exists."""

    plan: object | None
    start_time: float
    world: object = None
    hover: np.ndarray | None = None
    flown_from: float | None = None
    """When it took over (later than ``start_time`` after a modelled latency, or for a plan posed
    at the instant its start was measured); None: at ``start_time``."""
    _memo: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    @property
    def took_over(self) -> float:
        """The time this reference started being flown."""
        return self.start_time if self.flown_from is None else self.flown_from

    def __deepcopy__(self, memo):
        return self

    def memo(self, key, make):
        """``make()``, computed once per ``key`` for this reference: the tables the on-line
        systems derive from it (sampled values, dense-grid verdicts, its dense path). The
        reference is immutable and each table a function of it and ``key`` alone, so they are
        shared by every Context holding it (docs/architecture.md, State in the Context)."""
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]

    def states_inputs(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``x_ref`` (12) and ``u_ref`` (4) at mission time ``t``."""
        x, u = self.states_inputs_at([t])
        return x[0], u[0]

    def states_inputs_at(self, times) -> tuple[np.ndarray, np.ndarray]:
        """``x_ref`` (k, 12) and ``u_ref`` (k, 4) at the mission times ``times`` (k,)."""
        times = np.asarray(times, dtype=float)
        if self.hover is not None:
            return np.tile(self.hover, (len(times), 1)), np.tile([G, 0.0, 0.0, 0.0], (len(times), 1))
        return self.plan.reference.states_inputs(times - self.start_time)

    @property
    def ends_at(self) -> float:
        """The mission time the reference ends (a hover: when it began)."""
        return self.start_time if self.hover is not None else self.start_time + self.plan.reference.duration

    @cached_property
    def end_position(self) -> np.ndarray:
        """Where the reference ends (the hover point while hovering)."""
        if self.hover is not None:
            return self.hover[:3]
        return self.plan.reference.states_inputs([self.plan.reference.duration])[0][0, :3]


def hover_at(position, t: float, world, yaw: float = 0.0) -> Active:
    """A hover at ``position`` (3) with heading ``yaw`` from mission time ``t`` in ``world``: the
    reference equal to that position with the attitudes zero (thesis section 6.4)."""
    hover = np.zeros(12)
    hover[:3], hover[8] = position, yaw
    return Active(None, t, world, hover)


@dataclass(frozen=True)
class Replan:
    """One re-plan: when, why, what came of it and what it cost."""

    t_s: float
    reason: str
    detail: str
    outcome: str
    """``"new reference"``, ``"kept reference"``, ``"hover"`` or ``"overrun: kept reference"``."""
    success: bool
    solve_time_s: float
    evaluations: int
    message: str
    ready_s: float
    """When the new reference took over (``t_s`` plus the modelled latency)."""
    cost: float = float("nan")

    def to_dict(self) -> dict:
        return {key: getattr(self, key) for key in self.__dataclass_fields__}


@dataclass(frozen=True)
class GeneratorState:
    """Abstract state: the active reference, one waiting out its latency, and the history."""

    active: Active
    pending: tuple | None = None
    """``(ready_s, Active)`` of a plan whose computation is still "running"."""
    records: tuple = ()
    flown: tuple = ()
    """Every reference that was active, in order (the first plan first)."""

    def __deepcopy__(self, memo):
        return self


def check_latency(latency_s) -> None:
    """Refuse a latency that is not None, a time within :data:`~quad_drake.limits.LATENCY` or
    ``"measured"``."""
    if latency_s is None or latency_s == "measured":
        return
    if isinstance(latency_s, bool) or not isinstance(latency_s, (int, float)) or LATENCY.problem(latency_s):
        raise ValueError(f"latency must be None, a time {LATENCY} or 'measured', got {latency_s!r}")


class TrajectoryGenerator(WithoutContinuousState, LeafSystem):
    """Outer loop of Fig. 4.17. Inputs ``x`` (12, the measured state), ``world`` and, for the
    combined controller, ``decision`` (the :class:`~quad_drake.online.switch.UpdateSwitch`'s);
    outputs ``x_ref`` (12), ``u_ref`` (4) and ``active`` (the :class:`Active` reference).

    ``planner`` re-plans; ``first`` is the plan flown from t = 0, made in ``first_world`` (or an
    :class:`Active`, e.g. a hover, to start with). Every ``period_s`` the
    generator takes the switch's decision. ``latency_s``: None flies a new plan at once; a number
    (s) or ``"measured"`` (the solve's own wall time: not reproducible) delays it, while the old
    reference is flown. ``retry_s``: after a failure the same reason re-plans only after this long.
    ``sample_period_s`` (default ``period_s``): how often the controller samples the references.
    ``measurement_age_s``: how old the measured state ``x`` is when an update reads it (the
    loop's measurement delay plus one control period: the value read at an instant is the one
    held since the period before); a re-plan from it is posed at the instant it was measured
    (:meth:`_solve`).
    """

    def __init__(self, planner, first, first_world, period_s: float = 0.05, latency_s: float | str | None = None,
                 retry_s: float = 0.5, offset_s: float = 0.0, sample_period_s: float | None = None,
                 measurement_age_s: float = 0.0):
        super().__init__()
        if not period_s > 0:
            raise ValueError(f"generator period must be > 0 s, got {period_s!r}")
        check_latency(latency_s)
        if not measurement_age_s >= 0:
            raise ValueError(f"measurement age must be >= 0 s, got {measurement_age_s!r}")
        self.planner, self.period_s, self.latency_s, self.retry_s = planner, float(period_s), latency_s, retry_s
        self.measurement_age_s = float(measurement_age_s)
        self.sample_period_s = self.period_s if sample_period_s is None else float(sample_period_s)
        self._x = self.DeclareVectorInputPort("x", 12)
        self._world = declare_typed_input(self, "world", World((), None, 0.0))
        self._decision = self._declare_decision_input()
        start = first if isinstance(first, Active) else Active(first, float(first.start_time), first_world)
        self._state = self.DeclareAbstractState(AbstractValue.Make(GeneratorState(start, flown=(start,))))
        self._ref = self.DeclareCacheEntry(
            "x_ref and u_ref of the active reference",
            ValueProducer(allocate=AbstractValue.Make(BasicVector(16)).Clone, calc=self._calc_ref),
            prerequisites_of_calc={self.time_ticket(), self.abstract_state_ticket(self._state)},
        )
        needs = {self._ref.ticket()}
        self.DeclareVectorOutputPort("x_ref", 12, lambda c, o: o.SetFromVector(self._ref.Eval(c).value()[:12]),
                                     prerequisites_of_calc=needs)
        self.DeclareVectorOutputPort("u_ref", 4, lambda c, o: o.SetFromVector(self._ref.Eval(c).value()[12:]),
                                     prerequisites_of_calc=needs)
        self.DeclareAbstractOutputPort(
            "active", lambda: AbstractValue.Make(start),
            lambda c, o: o.set_value(c.get_abstract_state(self._state).get_value().active),
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period_s, offset_s, self._update)

    def _declare_decision_input(self):
        return declare_typed_input(self, "decision", KEEP)

    def _calc_ref(self, context, value):
        active = context.get_abstract_state(self._state).get_value().active
        value.get_mutable_value().SetFromVector(self._reference_at(active, context.get_time()))

    def _reference_at(self, active: Active, t: float) -> np.ndarray:
        """``x_ref`` and ``u_ref`` (16) of ``active`` at ``t``. A reference is evaluated once, at
        the instants the controller samples it (every ``sample_period_s`` from when it took
        over to its end), in one vectorised call (a plan's time inversion and flat map cost about
        as much for one instant as for a hundred); other instants are evaluated directly."""
        values = active.memo(("samples", self.sample_period_s), lambda: self._samples(active))
        if active.hover is not None:
            return values[0]
        k = round((t - active.took_over) / self.sample_period_s)
        if 0 <= k < len(values) and abs(active.took_over + k * self.sample_period_s - t) <= 1e-9:
            return values[k]
        x, u = active.states_inputs(t)
        return np.concatenate([x, u])

    def _samples(self, active: Active) -> np.ndarray:
        """(k, 16): ``x_ref`` and ``u_ref`` of ``active`` at its sample instants."""
        ticks = 1 if active.hover is not None else max(
            int(np.ceil((active.ends_at - active.took_over) / self.sample_period_s)) + 2, 1)
        x, u = active.states_inputs_at(active.took_over + self.sample_period_s * np.arange(ticks))
        return np.hstack([x, u])

    def history(self, context) -> GeneratorState:
        """The generator's state in this system's ``context`` (after a flight: its records)."""
        return context.get_abstract_state(self._state).get_value()

    def decision(self, context, t: float, old: GeneratorState) -> Decision:
        """What to do at ``t``: the switch's decision, throttled after a failure."""
        decision = eval_typed(self._decision, context)
        if decision.reason is None or decision.threat:
            return decision
        last = old.records[-1] if old.records else None
        if last is not None and not last.success and last.reason == decision.reason and t - last.t_s < self.retry_s - 1e-9:
            return KEEP
        return decision

    def _update(self, context, state):
        t = context.get_time()
        old = context.get_abstract_state(self._state).get_value()
        if old.pending is not None and t >= old.pending[0] - 1e-9:
            # A new reference takes over; the switch judges it from the next period on (its
            # inputs still show the old one).
            ready = replace(old.pending[1], flown_from=t)
            new = GeneratorState(ready, None, old.records, old.flown + (ready,))
        else:
            new = old
            decision = self.decision(context, t, old)
            if decision.reason is not None and old.pending is None:
                new = self._replan(context, t, old, decision)
        if new is not old:
            state.get_mutable_abstract_state(self._state).set_value(new)

    def _solve(self, context, t, active, world, decision):
        """``(result or None, wall time, message)`` of a re-plan (:meth:`_pose`, arriving when
        the mission's time says)."""
        return self._pose(context, t, active, world, decision)

    def _pose(self, context, t, active, world, decision, arrival: float | None = None):
        """``(result or None, wall time, message)`` of a re-plan arriving at ``arrival`` (None:
        the mission's end): from the measured state after a drift or a hover (or always,
        :attr:`from_measured`; :meth:`measured_start`), else from the reference's own state at ``t``."""
        measured, posed = None, t
        if self.from_measured or decision.reason == "drift" or active.plan is None:
            posed = max(t - self.measurement_age_s, 0.0)
            measured = self.measured_start(np.array(self._x.Eval(context)), active, posed)
        started = time.perf_counter()
        try:
            more = {} if arrival is None else {"arrival": arrival}  # a swarm's StepPlanner has none
            result = self.planner.replan(world, posed, active.plan, measured=measured,
                                         warm=decision.reason != "infeasible", **more)
        except (PlanningError, PlanFailedError, FlatnessSingularityError) as err:
            return None, time.perf_counter() - started, f"not posed: {err}"
        return result, time.perf_counter() - started, result.message

    from_measured = False
    """Every re-plan starts from the measured state (MBPC closes the loop this way)."""

    @staticmethod
    def measured_start(x, active: Active, measured_at: float) -> np.ndarray:
        """The start of a re-plan from the measured state ``x`` (12), posed at ``measured_at``,
        the instant it was measured (``measurement_age_s`` before the update, not before the
        flight began: the delay line starts filled with the start): its position, velocity and
        heading, with the roll, pitch and their rates of the reference being flown (of ``x``
        while hovering: a hover's attitude is level).

        Both choices keep a re-plan from inheriting what the inner loop is doing. Posed at the
        update instant, a plan from a state ``age`` old runs ``age`` behind the vehicle; and
        the measured attitude is the reference's plus the LQR's correction of the tracking
        error, which the plan (continuous in attitude and rate, roll and pitch accelerations
        limited to 0.5 rad/s², one polynomial over the horizon) turns into an excursion in the
        correction's direction: in iii-a's 1 m/s wind, MBPC's plans then flew 9 m backwards
        and the combined controller's drift re-plan at 0.7 s flew 37 m where the first plan
        flies 16 (docs/decisions.md, "On-line control")."""
        if active.plan is None:
            return x
        reference, _ = active.states_inputs(measured_at)
        start = x.copy()
        start[ATTITUDE] = reference[ATTITUDE]
        return start

    def _accept(self, result, wall_s) -> tuple[bool, str]:
        """Whether a re-plan's result may be flown, and the outcome's name if not."""
        return result is not None and result.feasible, "kept reference"

    def _replan(self, context, t, old: GeneratorState, decision: Decision) -> GeneratorState:
        world = eval_typed(self._world, context)
        result, wall, message = self._solve(context, t, old.active, world, decision)
        accepted, refused = self._accept(result, wall)
        latency = 0.0 if self.latency_s is None else (wall if self.latency_s == "measured" else float(self.latency_s))
        ready = t + latency
        active, pending = old.active, None
        if accepted and decision.threat and latency > 0:
            # It starts where the vehicle would have been, flying on into the threat: hover
            # instead, and plan again from the hover (reason "holding").
            accepted, outcome = False, "hover"
            active = self._hover(context, old.active)
        elif accepted:  # it starts when its start was measured and is flown from now
            fresh = Active(result, float(result.start_time), world, flown_from=t if latency == 0 else None)
            if latency > 0:
                pending = (ready, fresh)
                outcome = "new reference (after latency)"
            else:
                active, outcome = fresh, "new reference"
        elif decision.threat or old.active.hover is not None:
            active, outcome = self._hover(context, old.active), "hover"
        else:
            outcome = refused
        record = Replan(
            t_s=t, reason=decision.reason, detail=decision.detail, outcome=outcome, success=accepted,
            solve_time_s=wall, evaluations=int(result.evaluations) if result is not None else 0,
            message=message, ready_s=ready if accepted else t,
            cost=float(result.cost) if result is not None else float("nan"),
        )  # fmt: skip
        flown = old.flown if active is old.active else old.flown + (active,)
        return GeneratorState(active, pending, old.records + (record,), flown)

    def _hover(self, context, active: Active) -> Active:
        if active.hover is not None:
            return active
        x = np.array(self._x.Eval(context))
        return hover_at(x[:3], context.get_time(), eval_typed(self._world, context), yaw=x[8])


class MbpcController(TrajectoryGenerator):
    """Section 4.1's model-based predictive controller: every ``period_s`` (10 Hz) the plan is
    solved again from the (delayed) measured state to the current goal, the horizon shrinking to
    the arrival time (eq. 4.2), warm-started from the previous solution (section 4.1.3). A
    solve that fails, or exceeds the tick's budget, leaves the last feasible reference flown
    (tracked by the LQR inner loop); below ``min_horizon_s`` of time left the last reference is
    flown to the end, as the thesis does for T < 0.5 s. Its updates fall at whole multiples of
    ``period_s`` (the instants of the loop's delay line and controller, in floating point too:
    an offset of one period plus k periods is not always (k + 1) periods, which made the measured
    state 0.1 or 0.15 s old by rounding); the first at t = 0 keeps the first plan.

    ``budget_evaluations`` (deterministic) and ``budget_s`` (wall time: not reproducible across
    machines) bound a tick's solve; None means no bound.
    """

    from_measured = True

    def __init__(self, planner, first, first_world, duration_s: float, period_s: float = 0.1,
                 budget_evaluations: int | None = None, budget_s: float | None = None,
                 min_horizon_s: float = 0.5, latency_s=None, measurement_age_s: float = 0.0):
        self.duration_s = float(duration_s)
        self.budget_evaluations, self.budget_s, self.min_horizon_s = budget_evaluations, budget_s, min_horizon_s
        super().__init__(planner, first, first_world, period_s=period_s, latency_s=latency_s, retry_s=0.0,
                         measurement_age_s=measurement_age_s)

    def _declare_decision_input(self):
        return None

    def decision(self, context, t: float, old: GeneratorState) -> Decision:
        left = self.arrival(old.active) - t
        if t < 0.5 * self.period_s or left < self.min_horizon_s - 1e-9:
            return KEEP
        return Decision("periodic", f"{left:.1f} s horizon")

    def arrival(self, active: Active) -> float:
        """When the plan being flown arrives (mission time; the mission's end without one, or
        for a direct-method plan, whose re-plans keep the mission's arrival, eq. 5.49)."""
        if active.plan is None or getattr(self.planner, "method", None) == "direct":
            return self.duration_s
        return min(active.ends_at, self.duration_s)

    def _solve(self, context, t, active, world, decision):
        """A tick's solve, arriving when the plan being flown does (:meth:`arrival`): the first
        plan's, which is :attr:`OnlineConfig.arrival_reserve` of the mission early
        (:func:`~quad_drake.online.planners.mbpc_planner`), so the last feasible reference, flown
        when the late ticks fail, ends before the mission does (docs/decisions.md, "On-line control")."""
        return self._pose(context, t, active, world, decision, self.arrival(active))

    def _accept(self, result, wall_s):
        if result is None or not result.feasible:
            return False, "kept reference"
        if self.budget_evaluations is not None and result.evaluations > self.budget_evaluations:
            return False, f"overrun ({result.evaluations} evaluations): kept reference"
        if self.budget_s is not None and wall_s > self.budget_s:
            return False, f"overrun ({1e3 * wall_s:.0f} ms): kept reference"
        return True, ""
