"""Continuous closed loops (no delay, no sampling) for linear analysis in the tests."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from quad_drake.dynamics import ControlModel, FullModel, Mixer
from quad_drake.systems.lqr import LqrTracker, lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, G


def closed_loop_diagram(weights, vehicle=DRAGANFLYER_V, full=False):
    """Plant + tracker with constant hover references and no delay; exports wind in, x out."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(FullModel(vehicle=vehicle) if full else ControlModel(vehicle=vehicle))
    tracker = builder.AddSystem(LqrTracker(K=lqr_gain(vehicle, weights)))
    x_ref = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    u_ref = builder.AddSystem(ConstantVectorSource([G, 0.0, 0.0, 0.0]))
    builder.Connect(plant.GetOutputPort("x"), tracker.GetInputPort("x"))
    builder.Connect(x_ref.get_output_port(), tracker.GetInputPort("x_ref"))
    builder.Connect(u_ref.get_output_port(), tracker.GetInputPort("u_ref"))
    if full:
        mixer = builder.AddSystem(Mixer(vehicle=vehicle))
        builder.Connect(tracker.GetOutputPort("u"), mixer.GetInputPort("u"))
        builder.Connect(plant.GetOutputPort("x"), mixer.GetInputPort("x"))
        builder.Connect(mixer.GetOutputPort("voltages"), plant.GetInputPort("voltages"))
    else:
        builder.Connect(tracker.GetOutputPort("u"), plant.GetInputPort("u"))
    builder.ExportInput(plant.GetInputPort("wind"), "wind")
    builder.ExportOutput(plant.GetOutputPort("x"), "x")
    return builder.Build(), plant
