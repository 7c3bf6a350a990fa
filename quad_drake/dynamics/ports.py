"""What every vehicle system declares: the state outputs of the plants, so a controller never cares
which plant it flies, and the vehicle's physical constants as a numeric parameter of the Context."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector_

from quad_drake.vehicle import Vehicle, VehicleParameters


def declare_state_outputs(system, wind_port, calc_x, calc_position) -> None:
    """Declare ``x`` (12, the state of docs/conventions.md with ground velocity) and ``position`` (3).

    ``x`` depends on the continuous state and the wind only, and ``position`` on the state only,
    so a position-dependent wind source or a controller closes no algebraic loop.
    """
    system.DeclareVectorOutputPort(
        "x", 12, calc_x,
        prerequisites_of_calc={system.xc_ticket(), system.input_port_ticket(wind_port.get_index())},
    )  # fmt: skip
    system.DeclareVectorOutputPort(
        "position", 3, calc_position, prerequisites_of_calc={system.xc_ticket()}
    )


def finite_input(port, context):
    """``port``'s value in ``context``; on floats, a ``ValueError`` naming the port when it is not
    finite: Drake's integrator never returns from a step with NaN derivatives."""
    value = port.Eval(context)
    if value.dtype == float and not math.isfinite(value.sum()) and not np.isfinite(value).all():  # sum: fast path
        system = port.get_system()
        raise ValueError(f"{system.get_name() or type(system).__name__}: input {port.get_name()!r} must be finite, "
                         f"got {value}")
    return value


def check_vehicle(vehicle) -> Vehicle:
    """``vehicle`` if it is a :class:`~quad_drake.vehicle.Vehicle` (validated when it was made), else
    a one-line ``ValueError``."""
    if not isinstance(vehicle, Vehicle):
        raise ValueError(f"vehicle must be a quad_drake.vehicle.Vehicle, got {type(vehicle).__name__}")
    return vehicle


class VehicleParameter:
    """The vehicle's physical constants (:class:`~quad_drake.vehicle.VehicleParameters`) as numeric
    parameter group 0 of a LeafSystem of scalar type ``T``; ``vehicle`` is its default."""

    def _declare_vehicle(self, T, vehicle) -> None:
        self.vehicle = check_vehicle(vehicle)
        """The vehicle of a default Context (its parameters may be set otherwise: :meth:`set_vehicle`)."""
        self.DeclareNumericParameter(BasicVector_[T](list(vehicle.parameters)))

    def set_vehicle(self, context, vehicle) -> None:
        """Make this system's ``context`` fly ``vehicle`` (its physical constants; name and limits
        are not part of a Context)."""
        context.get_mutable_numeric_parameter(0).SetFromVector(list(check_vehicle(vehicle).parameters))

    def vehicle_parameters(self, context) -> VehicleParameters:
        """The physical constants in ``context`` (of this system's scalar type)."""
        return VehicleParameters(*context.get_numeric_parameter(0).value())
