"""The multiple-vehicle rendezvous diagram (thesis Fig. 6.7, section 6.4): N vehicles, each the
combined controller of Fig. 4.17 around its own plant, sensing the others within range.

::

    ┌ vehicle_1 ─────────────────────────────────────────────────────────────────────┐
    │ MissionPlanner ─world─► RendezvousSwitch ─decision─► RendezvousGenerator        │
    │      ▲                        ▲        └───── active ◄──────┘ │ x_ref, u_ref     │
    │      │                        │   LQR loop of Fig. 1.5 (plant, wind, delay) ◄───┘ │
    └──────┼────────────────────────┼──────────────────────── position ──┐────────────┘
           └──── swarm_positions ───┴──── Multiplexer ◄── every vehicle's position

Each reader senses the others itself (:func:`~quad_drake.online.rendezvous.in_range`: their
positions relative to its own, gated at the visibility radius).

Every vehicle's loop is :func:`~quad_drake.diagrams.lqr_tracking.build_tracking_diagram`'s, with
its own wind when the wind is gusty (each random source of the swarm draws its own stream from the
one ``SetRandomContext`` generator); a steady wind is one source feeding every plant (the same
value, three systems fewer a vehicle: docs/decisions.md, Swarms that scale). The only coupling is
what each senses of the others' true positions. With ``feedback="sensors"`` each vehicle flies on
its own EKF's estimate from its own sensors, motion capture and Bluetooth link (chapter 7): its
switch, generator and mission planner judge its own state on the estimate, the others' true
positions as before.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from quad_drake.diagrams.combined import connect_outer_loop
from quad_drake.diagrams.lqr_tracking import (
    LqrConfig,
    LqrDiagram,
    build_tracking_diagram,
)
from quad_drake.online.generator import hover_at
from quad_drake.online.rendezvous import (
    ARRIVED_M,
    MissionPlanner,
    RendezvousGenerator,
    RendezvousSwitch,
    StepPlanner,
    in_range,
    step_world,
)
from quad_drake.online.switch import SwitchConfig
from quad_drake.planning.problem import PlanFailedError
from quad_drake.rendezvous.law import SEPARATION_M, CircumcenterLaw
from quad_drake.systems.abstract_ports import check_abstract_connections

DECISION_PERIOD_S = 0.1
"""Each vehicle's update switch and trajectory generator decide at 10 Hz (the thesis's MBPC
rate, section 4.1.5); its LQR loop samples at the control period."""


@dataclass
class SwarmDiagram:
    """A built swarm: the root ``diagram`` and each vehicle's :class:`LqrDiagram` (its generator,
    switch and mission planner in ``parts``)."""

    diagram: object
    vehicles: list[LqrDiagram]
    law: CircumcenterLaw
    starts: np.ndarray
    """(N, 3): the start positions (each vehicle at rest there at t = 0)."""
    steps: int
    config: LqrConfig

    @property
    def first_targets(self) -> np.ndarray:
        """(N, 3): the targets of step 0, planned before the flight."""
        return np.array([vehicle.parts["mission_planner"].first.goal for vehicle in self.vehicles])

    def set_initial_state(self, context, x0=None) -> None:
        """Every vehicle at rest at its start (``x0`` is ignored; it is in the signature of the
        single-vehicle diagrams so :func:`~quad_drake.simulation.flight_simulator` can start it)."""
        for vehicle, start in zip(self.vehicles, self.starts):
            state = np.zeros(12)
            state[:3] = start
            vehicle.set_initial_state(context, state)


def vehicle_config(config: LqrConfig) -> LqrConfig:
    """A vehicle's loop: ``config`` without sensor models unless it flies on them."""
    return config if config.feedback == "sensors" else replace(config, sensors=None)


def vehicle_logs(config: LqrConfig) -> tuple[str, ...]:
    """What each vehicle logs: its state, and on the sensors its estimate beside the truth it estimates."""
    return ("x", "x_hat", "x_hat_truth") if config.feedback == "sensors" else ("x",)


def build_swarm_diagram(config: LqrConfig, law: CircumcenterLaw, starts, steps: int, planner_options,
                        arrival_s: float, w: float, separation_m: float | None = SEPARATION_M,
                        switch: SwitchConfig = SwitchConfig()) -> SwarmDiagram:
    """Fig. 6.7 for vehicles at rest at ``starts`` (N, 3): ``steps`` steps of ``law``, each
    flown by the direct method (``planner_options``, eq. 5.49's ``w``, arriving ``arrival_s``
    into the step) under the combined controller; ``separation_m`` is the direct consequence
    distance (None: no collision avoidance). ``config`` is every vehicle's LQR loop (its seed
    the swarm's realisation). Raises :class:`PlanFailedError` when a first step cannot be planned."""
    starts = np.asarray(starts, dtype=float)
    n = len(starts)
    builder = DiagramBuilder()
    vehicles = []
    positions = builder.AddNamedSystem("swarm_positions", Multiplexer([3] * n))
    steady = config.wind.steady_value is not None
    if steady:
        wind = builder.AddNamedSystem("wind", ConstantVectorSource(config.wind.steady_value))
    for i in range(n):
        seen = in_range(starts, i, law.visibility_m)
        target = law.move(seen.own, seen.positions)
        world = step_world(target, 0, 0.0)
        planner = StepPlanner(config.vehicle, planner_options, law.step_s, arrival_s, w)
        first = _first(planner, world, starts[i], i)
        own = vehicle_config(config)

        def references(inner, plant, measured, i=i, world=world, planner=planner, first=first):
            inner.ExportOutput(plant.GetOutputPort("position"), "position")
            mission = inner.AddNamedSystem("mission_planner", MissionPlanner(law, world, steps, i, n))
            generator = inner.AddNamedSystem("trajectory_generator", RendezvousGenerator(
                planner, first, world, DECISION_PERIOD_S, None, switch.retry_s,
                sample_period_s=config.control_period_s))
            judge = inner.AddNamedSystem("update_switch",
                                         RendezvousSwitch(separation_m, i, n, law.visibility_m, switch))
            inner.ExportInput(mission.GetInputPort("swarm_positions"), "swarm_positions")
            inner.ConnectInput("swarm_positions", judge.GetInputPort("swarm_positions"))
            ports = connect_outer_loop(inner, measured, mission.GetOutputPort("world"), generator, judge)
            return ports, {"generator": generator, "switch": judge, "mission_planner": mission}

        vehicle = build_tracking_diagram(own, references, f"vehicle_{i + 1}", logs=vehicle_logs(own), wind_input=steady)
        builder.AddNamedSystem(f"vehicle_{i + 1}", vehicle.diagram)
        if steady:
            builder.Connect(wind.get_output_port(), vehicle.diagram.GetInputPort("wind"))
        builder.Connect(vehicle.diagram.GetOutputPort("position"), positions.get_input_port(i))
        vehicles.append(vehicle)
    for vehicle in vehicles:
        builder.Connect(positions.get_output_port(0), vehicle.diagram.GetInputPort("swarm_positions"))
    diagram = builder.Build()
    check_abstract_connections(diagram)
    diagram.set_name(f"swarm_{n}_{config.model}")
    return SwarmDiagram(diagram, vehicles, law, starts, int(steps), config)


def _first(planner: StepPlanner, world, start, index: int):
    """Step 0's plan from rest at ``start``, or a hover when its target is where it is."""
    if np.linalg.norm(np.array(world.goal) - start) <= ARRIVED_M:
        return hover_at(world.goal, 0.0, world)
    result = planner.plan(world, start)
    if not result.feasible:
        raise PlanFailedError(f"vehicle {index + 1}: no feasible first step to {world.goal}: {result.message}")
    return result
