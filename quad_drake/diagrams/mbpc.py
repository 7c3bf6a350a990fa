"""The model-based predictive controller's diagram (Fig. 1.6, section 4.1).

::

    Environment ──world──► MbpcController ──x_ref, u_ref──► ZOH ─► LQR ─► plant
         ▲                      ▲ x_meas (delayed)                        │
         └──── position ─ plant └─────────────────────────────────────────┘

The controller re-solves the trajectory optimisation every ``mbpc_period_s`` (10 Hz) from the
delayed measured state; the LQR loop flies the newest solution's ``x_ref``/``u_ref`` (the plan
starts at the measured state, so its feedback acts only on what happened since), and the last
feasible one when a solve fails or overruns (section 4.1.3).
"""

from __future__ import annotations

from quad_drake.diagrams.combined import add_environment
from quad_drake.diagrams.lqr_tracking import (
    LqrConfig,
    LqrDiagram,
    build_tracking_diagram,
)
from quad_drake.online.config import OnlineConfig
from quad_drake.online.generator import MbpcController


def build_mbpc_diagram(config: LqrConfig, mission, planner, first, first_world,
                           online: OnlineConfig = OnlineConfig()) -> LqrDiagram:
    """Fig. 1.6 for ``mission``: ``planner`` (a :class:`~quad_drake.online.planners.FlightPlanner`)
    re-solves, ``first`` is the plan at t = 0, made in ``first_world``; ``config`` is the LQR loop's."""

    def references(builder, plant, measured):
        environment = add_environment(builder, plant, mission, config, online)
        controller = builder.AddNamedSystem("mbpc", MbpcController(
            planner, first, first_world, mission.duration_s, online.mbpc_period_s, online.budget_evaluations,
            online.budget_s, online.min_horizon_s, online.latency_s, config.measurement_age_s))
        builder.Connect(measured, controller.GetInputPort("x"))
        builder.Connect(environment.GetOutputPort("world"), controller.GetInputPort("world"))
        ports = {name: controller.GetOutputPort(name) for name in ("x_ref", "u_ref")}
        return ports, {"environment": environment, "generator": controller}

    return build_tracking_diagram(config, references, f"mbpc_{config.model}")
