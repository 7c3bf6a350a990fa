"""Abstract ports that carry their Python type (docs/architecture.md, "Abstract ports").

pydrake holds every Python object in a ``Value[object]``, so Drake's own type check at
``DiagramBuilder.Connect`` lets any abstract output into any abstract input: a generator's
``active`` wired into a switch's ``world`` is found only deep inside a step, as an
``AttributeError`` from Drake's callback. An input declared by :func:`declare_typed_input`
records the class it takes. :func:`check_abstract_connections` then compares every connection of
a built diagram (and of the diagrams inside it) with a value its source allocates, and names
both ends; the library's builders call it after ``Build``, a hand-built diagram may. An input
connected across a diagram boundary (an exported port) is checked where it is read:
:func:`eval_typed` raises the same ``TypeError`` at its first evaluation.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Diagram, InputPort

_TYPES = "_abstract_input_types"
"""The attribute of a system holding ``{input port index: class}`` (fixed at construction)."""


def declare_typed_input(system, name: str, model) -> InputPort:
    """Declare the abstract input ``name`` of ``system`` taking instances of ``type(model)``
    (``model`` is also its model value)."""
    port = system.DeclareAbstractInputPort(name, AbstractValue.Make(model))
    if not hasattr(system, _TYPES):
        setattr(system, _TYPES, {})
    getattr(system, _TYPES)[int(port.get_index())] = type(model)
    return port


def expected_type(port: InputPort):
    """The class ``port`` takes, or None if it was not declared by :func:`declare_typed_input`."""
    return getattr(port.get_system(), _TYPES, {}).get(int(port.get_index()))


def eval_typed(port: InputPort, context):
    """``port``'s value in ``context``, checked against its declared class."""
    value = port.Eval(context)
    expected = expected_type(port)
    if expected is not None and not isinstance(value, expected):
        raise TypeError(f"{_describe(port)} takes {expected.__name__}, got {type(value).__name__}")
    return value


def check_abstract_connections(diagram: Diagram) -> None:
    """Raise a ``TypeError`` naming both ends of the first connection in ``diagram`` (or in a
    diagram inside it) whose source's value is not of the class its typed input takes."""
    for (system, index), (source, output_index) in diagram.connection_map().items():
        port = system.get_input_port(index)
        expected = expected_type(port)
        if expected is None:
            continue
        output = source.get_output_port(output_index)
        value = output.Allocate().get_value()
        if not isinstance(value, expected):
            raise TypeError(f"{_describe(port)} takes {expected.__name__}, but is connected to output "
                            f"'{output.get_name()}' of '{source.get_name()}', which gives {type(value).__name__}")
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            check_abstract_connections(system)


def _describe(port: InputPort) -> str:
    return f"input '{port.get_name()}' of '{port.get_system().get_name()}'"
