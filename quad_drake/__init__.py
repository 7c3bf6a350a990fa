"""quad_drake: Cowling's quadrotor-autonomy thesis as Drake systems.

The names people compose with are here: ``from quad_drake import FullModel, Mixer, LqrTracker``.
Each is imported on first use (``import quad_drake`` stays cheap); the table gives its home.
The layers are described in docs/architecture.md.
"""

from importlib import import_module

__version__ = "0.1.0"

_HOMES = {
    "quad_drake.vehicle": ("Vehicle", "VehicleParameters", "ControlLimits", "DRAGANFLYER_V", "XPRO", "G",
                           "get_vehicle"),
    "quad_drake.dynamics": ("ControlModel", "FullModel", "Mixer", "Linearization", "linearize",
                            "hover_linearization", "hover_context", "linearize_system", "check_equilibrium",
                            "NotAnEquilibriumError"),
    "quad_drake.dynamics.compiled": ("CompiledControlModel", "CompiledFullModel", "CompiledMixer"),
    "quad_drake.flatness": ("flat_to_state_input", "state_input_to_flat"),
    "quad_drake.systems.lqr": ("LqrTracker", "lqr_gain"),
    "quad_drake.systems.noise": ("randomize",),
    "quad_drake.systems.wind": ("WindConfig", "WindSource"),
    "quad_drake.systems.latency": ("measurement_delay", "BluetoothLink"),
    "quad_drake.systems.sensors": ("SensorConfig", "SensorModel"),
    "quad_drake.systems.reference_source": ("ReferenceSource",),
    "quad_drake.missions": ("load_mission", "mission_ids"),
    "quad_drake.planning.problem": ("PlanningProblem", "PlanningError"),
    "quad_drake.planning.result": ("PlanResult",),
    "quad_drake.planning.solve": ("Planner",),
    "quad_drake.planning.feasibility": ("dense_check",),
    "quad_drake.planning.output_space": ("OutputSpacePlanner", "PlannerOptions"),
    "quad_drake.planning.direct.planner": ("DirectMethodPlanner", "DirectOptions", "Boundary"),
    "quad_drake.online.world": ("World", "Environment", "world_at"),
    "quad_drake.online.switch": ("UpdateSwitch", "SwitchConfig"),
    "quad_drake.online.generator": ("TrajectoryGenerator", "MbpcController"),
    "quad_drake.online.planners": ("FlightPlanner",),
    "quad_drake.online.config": ("OnlineConfig",),
    "quad_drake.diagrams.lqr_tracking": ("LqrConfig", "build_lqr_diagram"),
    "quad_drake.diagrams.combined": ("build_combined_diagram",),
    "quad_drake.diagrams.mbpc": ("build_mbpc_diagram",),
    "quad_drake.simulation": ("simulate", "FlightLog", "FlightDivergedError"),
    "quad_drake.timing": ("flight_breakdown",),
    "quad_drake.flight": ("fly",),
}
_HOME_OF = {name: module for module, names in _HOMES.items() for name in names}

__all__ = sorted(_HOME_OF)


def __getattr__(name):
    module = _HOME_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'quad_drake' has no attribute {name!r}")
    value = getattr(import_module(module), name if name != "load_mission" else "load")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
