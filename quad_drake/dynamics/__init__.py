"""Plants and their analysis: control model (eq. 2.31), full model (App. A), mixer, linearisation,
the hover operating point."""

from quad_drake.dynamics.control_model import ControlModel, ControlModel_
from quad_drake.dynamics.full_model import FullModel, FullModel_
from quad_drake.dynamics.linear import Linearization, hover_linearization, linearize
from quad_drake.dynamics.mixer import Mixer, Mixer_
from quad_drake.dynamics.operating_point import (
    NotAnEquilibriumError,
    check_equilibrium,
    hover_context,
    linearize_system,
)

__all__ = [
    "ControlModel", "ControlModel_", "FullModel", "FullModel_", "Mixer", "Mixer_",
    "Linearization", "hover_linearization", "linearize",
    "NotAnEquilibriumError", "check_equilibrium", "hover_context", "linearize_system",
]  # fmt: skip
