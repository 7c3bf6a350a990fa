"""The combined controller's diagram (Fig. 4.17, section 4.3): an outer trajectory-generation
loop switched on by the update switch, around the LQR tracking loop of Fig. 1.5.

::

    Environment ──world──► UpdateSwitch ──decision──► TrajectoryGenerator ──x_ref, u_ref──► ZOH ─► LQR ─► plant
         ▲                  ▲      ▲ active ──────────────┘  ▲                                        │
         └─ position ─ plant│      └──────── x_meas (delayed) ┴───────────────────────────────────────┘

The generator updates every control period: it takes the switch's decision and, when asked,
re-plans from the delayed measured state in the world the environment knows then.
"""

from __future__ import annotations

from quad_drake.diagrams.lqr_tracking import (
    LqrConfig,
    LqrDiagram,
    build_tracking_diagram,
)
from quad_drake.online.config import OnlineConfig
from quad_drake.online.generator import TrajectoryGenerator
from quad_drake.online.switch import UpdateSwitch
from quad_drake.online.world import Environment


def add_environment(builder, plant, mission, config: LqrConfig, online: OnlineConfig):
    """The mission's :class:`Environment`, sensing by the true position."""
    environment = builder.AddNamedSystem(
        "environment", Environment(mission, config.control_period_s, online.sensing_range_m))
    builder.Connect(plant.GetOutputPort("position"), environment.GetInputPort("position"))
    return environment


def connect_outer_loop(builder, measured, world, generator, switch) -> dict:
    """Wire Fig. 4.17's outer loop: ``generator`` and ``switch`` read the ``measured`` state and
    the ``world`` (output ports), the switch judges the generator's active reference and the
    generator takes its decision. Returns the generator's ``{"x_ref": port, "u_ref": port}``."""
    for system in (generator, switch):
        builder.Connect(measured, system.GetInputPort("x"))
        builder.Connect(world, system.GetInputPort("world"))
    builder.Connect(generator.GetOutputPort("active"), switch.GetInputPort("active"))
    builder.Connect(generator.GetOutputPort("x_ref"), switch.GetInputPort("x_ref"))
    builder.Connect(switch.GetOutputPort("decision"), generator.GetInputPort("decision"))
    return {name: generator.GetOutputPort(name) for name in ("x_ref", "u_ref")}


def build_combined_diagram(config: LqrConfig, mission, planner, first, first_world,
                           online: OnlineConfig = OnlineConfig()) -> LqrDiagram:
    """Fig. 4.17 for ``mission``: ``planner`` (a :class:`~quad_drake.online.planners.FlightPlanner`)
    re-plans, ``first`` is the plan flown from t = 0, made in ``first_world``; ``config`` is the LQR loop's."""

    def references(builder, plant, measured):
        environment = add_environment(builder, plant, mission, config, online)
        generator = builder.AddNamedSystem("trajectory_generator", TrajectoryGenerator(
            planner, first, first_world, config.control_period_s, online.latency_s, online.switch.retry_s,
            measurement_age_s=config.measurement_age_s))
        switch = builder.AddNamedSystem("update_switch", UpdateSwitch(online.switch))
        ports = connect_outer_loop(builder, measured, environment.GetOutputPort("world"), generator, switch)
        return ports, {"environment": environment, "generator": generator, "switch": switch}

    return build_tracking_diagram(config, references, f"combined_{config.model}")
