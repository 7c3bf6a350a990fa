"""Plans made to be flown, in the world known at the time: the planners behind the trajectory
generator (thesis sections 4.1, 4.3, 5.5).

:class:`FlightPlanner` builds one :class:`~quad_drake.planning.solve.Planner` per world (either
planner, through the protocol only) and keeps the current world's, so MBPC's ticks in an
unchanged world re-solve the same program, and a change of the world (a new obstacle, a moved
goal) builds the problem again from the world. That is a memo of built programs, not state: each
re-plan poses its whole problem (start, time left, the options' nodes) and takes its warm start
from its arguments, so a reused planner and a fresh one give the same bits, in any Context and
any order (docs/architecture.md, State in the Context).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from quad_drake.names import PLAN_METHODS
from quad_drake.online.config import OnlineConfig
from quad_drake.online.rti import RtiPlanner
from quad_drake.planning.constraints import clear_goal
from quad_drake.planning.direct.planner import (
    Boundary,
    DirectMethodPlanner,
    DirectOptions,
)
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanFailedError, PlanningProblem
from quad_drake.planning.solve import Planner
from quad_drake.schema import fmt_vector

FLIGHT_PLAN = PlannerOptions(order=7, terminal_rest=True, obstacle_margin=0.25)
"""Plans made to be flown arrive hovering (order 7: 5th order leaves no freedom once
start and end states are fixed) and keep 25 cm from obstacles, since the tracking loop lags its
reference by about the 0.1 s delay (the thesis's "factor of safety", section 4.2.3)."""
SHAFT_FLIGHT_PLAN = replace(FLIGHT_PLAN, order=9)
"""Plans made to be flown into a mineshaft: order 9 (at order 7 mission iii's plan climbs 7 m
before the shaft and mission vi misses its goal after the shaft moves; docs/decisions.md)."""
FLIGHT_GOAL_FRACTION = 0.4
"""Plans made to be flown aim at this fraction of the goal box (the flight is judged on all of
it): a minimum-distance plan ends on the box's edge, where any tracking error falls outside."""

FLIGHT_DIRECT_PLAN = DirectOptions(obstacle_margin=0.25)
"""Direct-method plans made to be flown (chapter 5): eq. 5.49's ``w`` and ``T`` from the mission
(``w = 1`` and ``T = duration_s`` for an output-space mission file), rest-to-rest to the goal
itself, 25 cm from obstacles for the same reason as :data:`FLIGHT_PLAN`."""


def flight_options(mission) -> PlannerOptions:
    """The output-space options of ``mission``'s flight plans: :data:`SHAFT_FLIGHT_PLAN` when it
    has a mineshaft, else :data:`FLIGHT_PLAN`."""
    return FLIGHT_PLAN if mission.mineshaft is None else SHAFT_FLIGHT_PLAN


class UnsupportedMissionError(ValueError):
    """The mission needs a capability that this command does not provide."""


def flight_problem(mission, method: str, world=None) -> PlanningProblem:
    """The planning problem of flying ``mission`` in ``world`` (an
    :class:`~quad_drake.online.world.World`; None: what is known at t = 0), from its nominal start.

    An output-space plan aims at :data:`FLIGHT_GOAL_FRACTION` of the goal box, moved half a box
    off any obstacle's surface; a direct-method plan ends exactly at the goal, moved half a box
    off a surface by :class:`FlightPlanner` (a target on the ground, iii-retarget).
    """
    problem = PlanningProblem.from_mission(mission)
    if world is not None:
        problem = replace(problem, goal=np.array(world.goal),
                          constraints=world.constraints(problem.vehicle.limits))
    if method == "output-space":
        problem = replace(problem, tolerance=problem.tolerance * FLIGHT_GOAL_FRACTION,
                          goal=reachable_goal(problem.goal, problem.obstacles, problem.tolerance / 2))
    return problem


def reachable_goal(goal, obstacles, margin: float) -> np.ndarray:
    """``goal`` moved ``margin`` off any obstacle's surface (:func:`clear_goal`); a
    :class:`PlanFailedError` when it is still inside one (no plan can end there)."""
    goal = clear_goal(goal, obstacles, margin)
    for obstacle in obstacles:
        if float(obstacle.clearance(goal[None, :])[0]) < 0.0:
            raise PlanFailedError(f"the goal {fmt_vector(goal)} lies inside {obstacle.name}")
    return goal


class FlightPlanner:
    """Plans and re-plans one mission's flight, in whatever world is known.

    ``method`` is ``"output-space"`` (chapter 3) or ``"direct"`` (chapter 5; None: the mission
    file's); ``options`` are that planner's (default :func:`flight_options` /
    :data:`FLIGHT_DIRECT_PLAN`; options of the other planner are ignored). ``replan_options``
    are used in flight (default: ``options`` bounded as an MBPC tick's, :func:`tick_options`,
    so a re-plan that fails gives up in about the time one that succeeds takes: with the
    first plan's 500 major iterations, resumption, fallback guesses and 8 refinements, a
    failing SNOPT fallback of iii-a's combined flight took 0.9–1.5 s). ``rti``
    re-plans output-space flights by real-time iteration
    (:class:`~quad_drake.online.rti.RtiPlanner`; the direct method's re-plans are SNOPT's), whose
    failures SNOPT solves again if ``snopt_fallback``. ``reserve_s``: the first plan arrives this
    long before the mission's end (output-space only; MBPC's, :func:`mbpc_planner`);
    re-plans are posed against the mission's own end and arrive when their ``arrival`` says.
    """

    def __init__(self, mission, method: str | None = None, options=None, replan_options=None,
                 rti: bool = OnlineConfig.rti, snopt_fallback: bool = True, reserve_s: float = 0.0):
        method = mission.planner.method if method is None else method
        if method not in PLAN_METHODS:
            raise UnsupportedMissionError(f"unknown planning method {method!r}; known: {', '.join(PLAN_METHODS)}")
        self.rti, self.snopt_fallback = bool(rti) and method == "output-space", bool(snopt_fallback)
        if method == "direct":
            options = options if isinstance(options, DirectOptions) else FLIGHT_DIRECT_PLAN
        else:
            options = options if isinstance(options, PlannerOptions) else flight_options(mission)
        self.mission, self.method, self.options = mission, method, options
        if not 0.0 <= reserve_s < mission.duration_s:
            raise ValueError(f"arrival reserve must be in [0, {mission.duration_s:g}) s, got {reserve_s!r}")
        self.reserve_s = float(reserve_s) if method == "output-space" else 0.0
        self.replan_options = (tick_options(options, OnlineConfig.tick_iterations) if replan_options is None
                               else replan_options)
        self._planners: dict = {}

    def planner(self, world=None, in_flight: bool = False) -> Planner:
        """The planner of ``world`` (built once per world, by value: the memo of the module
        docstring), with the in-flight options."""
        key = (world, in_flight)
        if key not in self._planners:
            problem = flight_problem(self.mission, self.method, world)
            if not in_flight and self.reserve_s > 0:
                problem = replace(problem, duration=problem.duration - self.reserve_s)
            make = DirectMethodPlanner if self.method == "direct" else OutputSpacePlanner
            options = self.replan_options if in_flight else self.options
            # an older world is never planned again
            self._planners = {k: v for k, v in self._planners.items() if k[0] == key[0]}
            if self.method == "direct":  # hover inside the goal box, half a box off any surface
                end = Boundary.rest(reachable_goal(problem.goal, problem.obstacles, problem.tolerance / 2),
                                    problem.goal_yaw)
                self._planners[key] = DirectMethodPlanner(problem, options, end=end)
            else:
                self._planners[key] = make(problem, options)
            if self.rti and in_flight:
                self._planners[key] = RtiPlanner(self._planners[key], fallback=self.snopt_fallback)
        return self._planners[key]

    def plan(self, world=None):
        """The flight's first plan, from the mission's start (section 4.3's step 1).

        Output-space plans are multi-started through 1 m above each shaft's mouth as well; the
        cheapest feasible plan wins."""
        planner = self.planner(world)
        result = planner.solve()
        if self.method == "output-space":
            problem = planner.problem
            for shaft in (o for o in problem.obstacles if hasattr(o, "bottom_z")):
                above = np.array(shaft.top) - (0.0, 0.0, 1.0)
                other = OutputSpacePlanner(problem, self.options).solve(planner.guess_through([above]))
                if other.success and (not result.success or other.cost < result.cost):
                    result = other
        return result

    def replan(self, world, t_now: float, previous=None, measured=None, warm: bool = True,
               arrival: float | None = None):
        """A plan at ``t_now`` s to the goal of ``world``, arriving when the mission's time says
        (eq. 4.2), warm-started from ``previous`` (the plan being flown, a :class:`PlanResult`)
        unless ``warm`` is false (the old plan runs through a new obstacle: the direct planner's
        own guess in the new world is the better start; the output-space planner pushes the old
        path clear of it and starts there).

        It starts from the ``measured`` 12-state when one is given (MBPC, a drifted vehicle),
        else from ``previous``'s own state at ``t_now``: continuous to the jerk, so the LQR sees
        no step when the new reference takes over (docs/decisions.md, "On-line control").
        ``arrival`` (mission time; output-space only) moves the arrival instant (MBPC's
        ticks arrive when its first plan does, :class:`~quad_drake.online.generator.MbpcController`)."""
        if measured is not None:
            start = np.asarray(measured, dtype=float)
        elif previous is None:
            raise ValueError("a re-plan needs a measured state or the plan being flown")
        else:
            local = [float(t_now) - previous.start_time]
            reference = previous.reference
            start = (Boundary.from_flat(reference.flat(local)[:, :, 0]) if self.method == "direct"
                     else reference.states_inputs(local)[0][0])
        # The output-space planner pushes the old path out of new obstacles itself (pushed_clear).
        guess = previous if warm or self.method == "output-space" else None
        planner = self.planner(world, in_flight=True)
        if arrival is None or self.method == "direct":
            return planner.replan(start, t_now, guess)
        return planner.replan(start, t_now, guess, arrival)


def tick_options(options, iterations: int):
    """Output-space ``options`` for one MBPC tick: at most ``iterations`` SNOPT major iterations,
    one node refinement, no resumption or fallback guesses (a failed tick flies the last plan).
    Direct-method options are returned unchanged."""
    if not isinstance(options, PlannerOptions):
        return options
    return replace(options, major_iterations=iterations, max_refinements=1, retries=False)


def mbpc_planner(mission, method: str | None = None, options=None, tick_iterations: int | None = None,
                 rti: bool = OnlineConfig.rti, reserve: float | None = None) -> FlightPlanner:
    """The planner of an MBPC flight: the first plan with ``options`` (SNOPT's), each tick by
    real-time iteration without a SNOPT fallback (``rti``; a failed tick flies the last feasible
    reference) or by SNOPT with :func:`tick_options` (None: :attr:`OnlineConfig.tick_iterations`
    major iterations). The first plan arrives ``reserve`` (a fraction of the mission's duration;
    None: :attr:`OnlineConfig.arrival_reserve`) before the mission's end, and its ticks arrive
    then too (:class:`~quad_drake.online.generator.MbpcController`; docs/decisions.md, "On-line control")."""
    reserve = OnlineConfig.arrival_reserve if reserve is None else float(reserve)
    if not 0.0 <= reserve < 1.0:
        raise ValueError(f"arrival reserve must be a fraction in [0, 1), got {reserve!r}")
    planner = FlightPlanner(mission, method, options, rti=rti, snopt_fallback=False,
                            reserve_s=reserve * mission.duration_s)
    iterations = OnlineConfig.tick_iterations if tick_iterations is None else tick_iterations
    planner.replan_options = tick_options(planner.options, iterations)
    return planner


def first_plan(mission, options: PlannerOptions | DirectOptions | None = None, method: str | None = None):
    """The first plan of flying ``mission`` (:meth:`FlightPlanner.plan`), from its nominal start
    with the obstacles known at t = 0: what ``quad-drake fly`` tracks and ``quad-drake plan``
    writes. ``method`` is ``"output-space"`` (chapter 3) or ``"direct"`` (Taranenko's direct
    method, chapter 5); None means the mission file's ``[planner] method``. Raises
    :class:`PlanFailedError` only when the goal lies inside an obstacle."""
    return FlightPlanner(mission, method, options).plan()


def plan_reference(mission, options: PlannerOptions | DirectOptions | None = None, method: str | None = None):
    """The mission's reference: its :func:`first_plan`, which must be usable. Raises
    :class:`PlanFailedError` when no feasible plan is found. A direct-method plan feasible on the
    dense grid is flown even if the solver stopped before proving it optimal (the summary's
    ``plan.success`` then says false).
    """
    method = mission.planner.method if method is None else method
    result = first_plan(mission, options, method)
    usable = result.feasible if method == "direct" else result.success
    if not usable:
        kind = "direct-method " if method == "direct" else ""
        raise PlanFailedError(f"mission {mission.id}: no feasible {kind}plan: {result.message}")
    return result
