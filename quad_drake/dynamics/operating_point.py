"""The hover operating point of any vehicle system or composed diagram, and the equilibrium check
that keeps Drake's ``Linearize`` from ending the process.

At hover (level, at rest, eq. 2.42–2.43) the control model's inputs are ``u = (g, 0, 0, 0)`` and
each rotor of the full model runs at the hover voltage ``sqrt(m g / 4 k)`` (eq. A.1). Drake's
``Linearize`` throws at a point that is not an equilibrium and *aborts the process* on a system
with both continuous and discrete state; :func:`linearize_system` checks both first and raises a
Python error naming the residual.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import Linearize

from quad_drake.schema import number, numbers_of
from quad_drake.vehicle import G

EQUILIBRIUM_TOLERANCE = 1e-6
"""Largest derivative (or discrete-update change) at an equilibrium, Drake's ``Linearize`` default."""
HOVER_INPUT = np.array([G, 0.0, 0.0, 0.0])
"""Control inputs at hover (eq. 2.42: ``u1 = g``)."""


class NotAnEquilibriumError(ValueError):
    """A system is not at an equilibrium (or not linearisable) where it was asked to be."""


def hover_state(position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """The eq. 2.12 state of hovering at ``position`` (m, z down) with heading ``yaw`` (rad)."""
    x = np.zeros(12)
    x[:3] = numbers_of(position, "position", 3)
    x[8] = number(yaw, "yaw")
    return x


def hover_context(system, position=(0.0, 0.0, 0.0), yaw: float = 0.0, context=None):
    """A Context of ``system`` (a plant, the mixer or any Diagram holding them) at hover.

    Every plant in it (a subsystem with ``set_state``) hovers at ``position`` and ``yaw``; each
    input port of ``system`` is fixed by its name: ``u``, ``u_ref`` to :data:`HOVER_INPUT`,
    ``voltages`` to the hover voltages of the plant's vehicle parameters, ``x``, ``x_ref`` to the
    hover state, ``wind`` to still air; discrete states (delay lines, holds) are updated until they
    stop changing. Starts from ``context`` (e.g. with vehicle parameters set) or a default one.
    Raises :class:`NotAnEquilibriumError` naming the residual if the result is not an equilibrium
    (e.g. gusts blowing), so ``Linearize(system, hover_context(system))`` is one call.
    """
    context = system.CreateDefaultContext() if context is None else context
    x = hover_state(position, yaw)
    for sub in _subsystems(system):
        if hasattr(sub, "set_state"):
            sub.set_state(_context_of(system, sub, context), x)
    values = {"u": HOVER_INPUT, "u_ref": HOVER_INPUT, "x": x, "x_ref": x, "wind": np.zeros(3)}
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        name = port.get_name()
        if name == "voltages":
            values[name] = np.full(4, _hover_voltage(system, context))
        if name not in values:
            raise ValueError(f"hover_context: no hover value for input port {name!r}; fix it on the "
                             f"returned Context yourself (known: {', '.join([*values, 'voltages'])})")
        port.FixValue(context, values[name])
    for _ in range(1000 if context.num_discrete_state_groups() else 0):
        updated = _discrete_update(system, context)
        if updated is None:
            break
        change = _largest_change(updated, context)[0]
        context.SetDiscreteState(updated)
        if change <= EQUILIBRIUM_TOLERANCE:
            break
    check_equilibrium(system, context)
    return context


def check_equilibrium(system, context, tolerance: float = EQUILIBRIUM_TOLERANCE) -> None:
    """Raise :class:`NotAnEquilibriumError` naming the subsystem and state whose derivative (or
    discrete update's change) exceeds ``tolerance`` in ``context``."""
    worst = (0.0, "")
    for sub in _subsystems(system, leaves=True):
        sub_context = _context_of(system, sub, context)
        name = sub.GetSystemPathname() or type(sub).__name__
        if sub_context.num_continuous_states():
            derivatives = sub.EvalTimeDerivatives(sub_context).CopyToVector()
            k = int(np.argmax(np.abs(derivatives)))
            worst = max(worst, (abs(derivatives[k]), f"d/dt of state {k} of {name} is {derivatives[k]:.3g}"))
        updated = _discrete_update(sub, sub_context) if sub_context.num_discrete_state_groups() else None
        if updated is not None:
            change, k = _largest_change(updated, sub_context)
            worst = max(worst, (change, f"the discrete update of state {k} of {name} changes it by {change:.3g}"))
    if not worst[0] <= tolerance:  # also NaN
        raise NotAnEquilibriumError(f"not an equilibrium: {worst[1]} (tolerance {tolerance:g})")


def linearize_system(system, context, tolerance: float = EQUILIBRIUM_TOLERANCE, **kwargs):
    """Drake's ``Linearize(system, context, **kwargs)`` after :func:`check_equilibrium`, and after
    refusing a system with both continuous and discrete state (Drake aborts the process on one):
    a Python error instead of a dead interpreter."""
    if context.num_continuous_states() and context.num_discrete_state_groups():
        raise NotAnEquilibriumError(
            "Linearize needs a system with only continuous or only discrete state; this one has "
            f"{context.num_continuous_states()} continuous states and {context.num_discrete_state_groups()} "
            "discrete groups (a delay line, hold or random source): linearise the plant alone")
    check_equilibrium(system, context, tolerance)
    return Linearize(system, context, equilibrium_check_tolerance=tolerance, **kwargs)


def _subsystems(system, leaves: bool = False) -> list:
    """``system`` and, for a Diagram, its subsystems (recursively to the leaves with ``leaves``)."""
    if not isinstance(system, Diagram):
        return [system]
    out = [] if leaves else [system]
    for sub in system.GetSystems():
        out += _subsystems(sub, leaves) if leaves or isinstance(sub, Diagram) else [sub]
    return out


def _discrete_update(system, context):
    """The discrete state after ``system``'s periodic update in ``context`` (None without one; all
    of a Diagram's periodic updates must share one period, as in the library's diagrams)."""
    if system.GetUniquePeriodicDiscreteUpdateAttribute() is None:
        return None
    return system.EvalUniquePeriodicDiscreteUpdate(context)


def _largest_change(updated, context) -> tuple[float, int]:
    """``(|change|, index)`` of the discrete state component an update changes most (flattened)."""
    change = np.concatenate([updated.get_vector(k).CopyToVector() - context.get_discrete_state(k).CopyToVector()
                             for k in range(updated.num_groups())] or [np.zeros(0)])
    if not change.size:
        return 0.0, 0
    k = int(np.argmax(np.abs(change)))
    return float(abs(change[k])) if np.isfinite(change[k]) else float("inf"), k


def _context_of(root, system, context):
    return context if system is root else system.GetMyMutableContextFromRoot(context)


def _hover_voltage(system, context) -> float:
    """Each rotor's hover voltage for the (one) full model in ``system``, from its Context."""
    plants = [s for s in _subsystems(system) if hasattr(s, "vehicle_parameters") and s.HasInputPort("voltages")]
    if not plants:
        raise ValueError("hover_context: an input 'voltages' but no full model to take the hover voltage from")
    plant = plants[0]
    return float(plant.vehicle_parameters(_context_of(system, plant, context)).hover_voltage)
