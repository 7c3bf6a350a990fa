"""Plants and their analysis: control model (eq. 2.31), full model (App. A), mixer, linearisation."""

from quad_drake.dynamics.control_model import ControlModel, ControlModel_
from quad_drake.dynamics.full_model import FullModel, FullModel_
from quad_drake.dynamics.linear import Linearization, hover_linearization, linearize
from quad_drake.dynamics.mixer import Mixer, Mixer_

__all__ = [
    "ControlModel", "ControlModel_", "FullModel", "FullModel_", "Mixer", "Mixer_",
    "Linearization", "hover_linearization", "linearize",
]  # fmt: skip
