"""Vehicle parameter sets (thesis section 2.5, Appendices A and B; docs/conventions.md).

Two vehicles: the small Draganflyer V (Appendix A, the default) and the Draganflyer X-Pro
(Appendix B, used for the LQR hover demo of section 4.2.3). Values the thesis does not print are
chosen and justified in ``docs/decisions.md``; each field's doc gives its unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from quad_drake.limits import VEHICLE_CONSTANT
from quad_drake.schema import number, numbers_of

G = 9.81
"""Gravitational acceleration (m/s^2), docs/conventions.md, Units."""


@dataclass(frozen=True)
class ControlLimits:
    """Control-input limits used by controllers and planners (eq. 2.72–2.75; docs/conventions.md)."""

    u1_min: float = 0.5
    """Lower bound on thrust/mass (m/s^2): a small positive floor, never free fall."""
    u1_max: float = 12.18
    """Upper bound on thrust/mass (m/s^2), eq. 2.72."""
    angular_accel_max: float = 0.5
    """Bound on |u2|, |u3|, |u4| (rad/s^2), eq. 2.73–2.75."""
    tilt_max: float = math.radians(90.0)
    """Bound on |phi| and |theta| (rad), section 3.4."""
    speed_max: float = 5.0
    """Speed bound (m/s), section 3.4."""
    stability_disk: float = math.radians(60.0)
    """Radius r_s of the optional stability disk theta^2 + phi^2 <= r_s^2 (rad), eq. 4.13."""

    def __post_init__(self):
        for name in ("u1_min", "u1_max", "angular_accel_max", "tilt_max", "speed_max", "stability_disk"):
            number(getattr(self, name), name, VEHICLE_CONSTANT)
        if not self.u1_min < self.u1_max:
            raise ValueError(f"u1_min must be below u1_max, got {self.u1_min} and {self.u1_max}")


class VehicleParameters(NamedTuple):
    """A vehicle's physical constants as numbers of any scalar type (float, AutoDiffXd, symbolic):
    the numeric parameter of the plants and the mixer in a Drake Context, in this order
    (docs/decisions.md, "Vehicle parameters"). The equations of :mod:`quad_drake.dynamics` read
    these attributes, so they take either this or a :class:`Vehicle`."""

    mass: Any
    inertia_x: Any
    inertia_y: Any
    inertia_z: Any
    arm_length: Any
    thrust_per_volt_sq: Any
    speed_per_volt: Any
    max_rotor_thrust: Any
    air_density: Any
    blades: Any
    blade_chord: Any
    rotor_radius: Any
    blade_drag_coefficient: Any

    @property
    def inertia(self) -> tuple:
        """``(Ix, Iy, Iz)`` (kg m^2)."""
        return self.inertia_x, self.inertia_y, self.inertia_z

    @property
    def max_voltage(self):
        """Voltage at which one rotor gives ``max_rotor_thrust`` (V)."""
        return (self.max_rotor_thrust / self.thrust_per_volt_sq) ** 0.5

    @property
    def disk_area(self):
        """Rotor disk area A_d (m^2), eq. 2.46."""
        return math.pi * self.rotor_radius**2

    @property
    def induced_velocity_coefficient(self):
        """``1 / (2 rho A_d)``: the induced velocity is ``sqrt(T`` times this``)`` (eq. 2.46)."""
        return 1.0 / (2.0 * self.air_density * self.disk_area)

    @property
    def thrust_per_speed_sq(self):
        """``k / c^2``: a rotor's thrust per Omega^2 (N s^2), from ``tau = k v^2`` and ``Omega = c v``."""
        return self.thrust_per_volt_sq / self.speed_per_volt**2

    @property
    def profile_torque_coefficient(self):
        """``0.125 rho b c R_b^4 C_d`` of eq. 2.47: a rotor's profile-drag torque per Omega^2 (N m s^2)."""
        return (0.125 * self.air_density * self.blades * self.blade_chord * self.rotor_radius**4
                * self.blade_drag_coefficient)  # fmt: skip

    @property
    def u1_max_static(self):
        """Thrust/mass with every rotor at full thrust (m/s^2), eq. 2.64."""
        return 4.0 * self.max_rotor_thrust / self.mass

    @property
    def hover_voltage(self):
        """Voltage of each rotor in hover (V): ``m g / 4 = k v^2`` (eq. A.1)."""
        return (self.mass * G / 4.0 / self.thrust_per_volt_sq) ** 0.5


@dataclass(frozen=True)
class Vehicle:
    """A quadrotor's physical parameters.

    Rotor layout (body axes x forward, y right, z down), following eq. 2.2–2.5:
    rotor 1 front (+x), 2 back (-x), 3 right (+y), 4 left (-y), each at distance ``arm_length``.
    Rotors 1 and 2 spin so that their reaction torque is -z; rotors 3 and 4 give +z, so the yaw
    moment is ``Q3 + Q4 - Q1 - Q2`` (eq. 2.5; eq. 2.49 and 2.51 use the opposite convention: docs/conventions.md).
    """

    name: str
    """Registry name, e.g. ``"draganflyer-v"``."""
    mass: float
    """Mass m (kg)."""
    inertia: tuple[float, float, float]
    """Principal moments of inertia (Ix, Iy, Iz) (kg m^2)."""
    arm_length: float
    """Distance l from the centre of mass to each rotor axis (m)."""
    thrust_per_volt_sq: float
    """Powerplant thrust law tau = k v^2, k in N/V^2 (eq. A.1: k = 1/37)."""
    speed_per_volt: float
    """Powerplant speed law Omega = c v (rad/s per V); a linear fit of Fig. A.2 (not printed). For
    the Draganflyer V, ``max_voltage`` gives the printed 216 rad/s (eq. 2.63)."""
    max_rotor_thrust: float
    """Largest thrust of one rotor (N), eq. 2.62; sets the voltage limit."""
    air_density: float = 1.225
    """Air density rho (kg/m^3), ISA sea level."""
    blades: int = 2
    """Blades per rotor b (-)."""
    blade_chord: float = 0.025
    """Blade chord c (m)."""
    rotor_radius: float = 0.14
    """Rotor radius R_b (m)."""
    blade_drag_coefficient: float = 0.02
    """Blade profile-drag coefficient C_d (-), eq. 2.45."""
    limits: ControlLimits = field(default_factory=ControlLimits)
    """Control-input limits for controllers and planners."""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        number(self.mass, "mass", VEHICLE_CONSTANT)
        object.__setattr__(self, "inertia", numbers_of(self.inertia, "inertia", 3, VEHICLE_CONSTANT))
        for name in VehicleParameters._fields[4:]:
            number(getattr(self, name), name, VEHICLE_CONSTANT)
        if not isinstance(self.limits, ControlLimits):
            raise ValueError(f"limits must be a ControlLimits, got {type(self.limits).__name__}")

    @property
    def parameters(self) -> VehicleParameters:
        """The physical constants as floats, in the order of a Context's vehicle parameter."""
        return VehicleParameters(self.mass, *self.inertia, *(getattr(self, name) for name in VehicleParameters._fields[4:]))


def _derived(name: str) -> property:
    """A :class:`Vehicle` property computed as :class:`VehicleParameters` computes it."""
    return property(lambda vehicle: getattr(vehicle.parameters, name), doc=getattr(VehicleParameters, name).__doc__)


for _name in ("max_voltage", "disk_area", "induced_velocity_coefficient", "thrust_per_speed_sq",
              "profile_torque_coefficient", "u1_max_static", "hover_voltage"):
    setattr(Vehicle, _name, _derived(_name))


DRAGANFLYER_V = Vehicle(
    name="draganflyer-v",
    mass=4.0 * 1.364 / 12.28,
    inertia=(8.33e-3, 7.14e-3, 1.24e-3),
    arm_length=0.19,
    thrust_per_volt_sq=1.0 / 37.0,
    speed_per_volt=216.0 / math.sqrt(37.0 * 1.364),
    max_rotor_thrust=1.364,
)
"""The small quadrotor of Appendix A (default vehicle)."""

XPRO = Vehicle(
    name="x-pro",
    mass=2.3,
    inertia=(0.045, 0.045, 0.088),
    arm_length=0.38,
    thrust_per_volt_sq=1.0 / 11.2,
    speed_per_volt=262.0 / 11.1,
    max_rotor_thrust=11.1**2 / 11.2,
    blade_chord=0.04,
    rotor_radius=0.254,
    limits=ControlLimits(u1_max=0.95 * 4.0 * (11.1**2 / 11.2) / 2.3),
)
"""The Draganflyer X-Pro of Appendix B (section 4.2.3 hover demo); published-spec estimates."""

VEHICLES: dict[str, Vehicle] = {v.name: v for v in (DRAGANFLYER_V, XPRO)}


def get_vehicle(name: str) -> Vehicle:
    """Return the vehicle called ``name``; raises ``KeyError`` listing the known names."""
    try:
        return VEHICLES[name]
    except KeyError:
        raise KeyError(f"unknown vehicle {name!r}; known: {', '.join(VEHICLES)}") from None
