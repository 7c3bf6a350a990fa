"""Abstract ports carry their Python type (issue 20 item 4): a wrong connection of the on-line
systems is refused when the diagram is built, and a wrong value when it is read."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from quad_drake.online.generator import Active
from quad_drake.online.switch import KEEP, UpdateSwitch
from quad_drake.online.world import World
from quad_drake.systems.abstract_ports import check_abstract_connections, expected_type

WORLD = World((), (1.0, 0.0, 0.0), 0.1)


def _switch_fed(world_value):
    builder = DiagramBuilder()
    switch = builder.AddNamedSystem("update_switch", UpdateSwitch())
    source = builder.AddNamedSystem("source", ConstantValueSource(AbstractValue.Make(world_value)))
    builder.Connect(source.get_output_port(), switch.GetInputPort("world"))
    return builder.Build(), switch


def test_the_switch_declares_what_it_takes():
    switch = UpdateSwitch()
    assert expected_type(switch.GetInputPort("world")) is World
    assert expected_type(switch.GetInputPort("active")) is Active
    assert expected_type(switch.GetInputPort("x")) is None  # a vector port: Drake checks its size


def test_a_wrong_abstract_connection_is_refused_at_build():
    # Drake's own Connect accepts it: every Python value is a Value[object]
    diagram, _ = _switch_fed(Active(None, 0.0))
    with pytest.raises(TypeError, match=r"input 'world' of 'update_switch' takes World, but is connected "
                                        r"to output '.*' of 'source', which gives Active"):
        check_abstract_connections(diagram)


def test_a_right_connection_passes_and_a_wrong_value_is_named_when_read():
    diagram, switch = _switch_fed(WORLD)
    check_abstract_connections(diagram)
    context = switch.CreateDefaultContext()
    switch.GetInputPort("x").FixValue(context, [0.0] * 12)
    switch.GetInputPort("x_ref").FixValue(context, [0.0] * 12)
    switch.GetInputPort("world").FixValue(context, AbstractValue.Make(KEEP))
    switch.GetInputPort("active").FixValue(context, AbstractValue.Make(Active(None, 0.0, hover=np.zeros(12))))
    with pytest.raises(TypeError, match="input 'world' of 'update_switch' takes World, got Decision"):
        switch.GetOutputPort("decision").Eval(context)
    switch.GetInputPort("world").FixValue(context, AbstractValue.Make(WORLD))
    assert switch.GetOutputPort("decision").Eval(context).reason == "holding"


def test_the_check_reaches_into_nested_diagrams():
    outer = DiagramBuilder()
    inner, _ = _switch_fed(Active(None, 0.0))
    outer.AddSystem(inner)
    with pytest.raises(TypeError, match="takes World"):
        check_abstract_connections(outer.Build())
