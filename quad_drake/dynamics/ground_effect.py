"""In-ground-effect thrust (section 7.3, Fig. 7.3): the full model's optional rotor-level factor.

The thesis measures the thrust needed against height near the floor (Fig. 7.3) but models none
("without a detailed model of this effect …", section 7.3). We use Cheeseman and Bennett's
image-rotor result (ARC R&M 3021, 1955; Leishman, *Principles of Helicopter Aerodynamics*,
eq. 12.1) at constant power, rotor by rotor:

    T_IGE / T_OGE = 1 / (1 - (R / 4h)^2),

``R`` the rotor radius (the vehicle's ``rotor_radius``) and ``h`` that rotor's height above the
ground below it, clamped to ``h >= min_height_ratio · R`` (the formula diverges at ``h = R/4``;
docs/decisions.md, Ground effect). The ground is the plane ``z = ground_z`` (z down, so
``h = ground_z - z_rotor``) except inside a mineshaft's circle, whose floor is its bottom: the
terrain of missions iii and vi. The values are a numeric parameter of the plant's Context
(:data:`GROUND_EFFECT_FIELDS`), as the vehicle's constants are; a plant built without a
:class:`GroundEffect` has no factor at all.
"""

from __future__ import annotations

from dataclasses import dataclass

from quad_drake.dynamics.scalar import maximum, where_negative
from quad_drake.limits import GROUND_CLAMP, POSITION, SIZE
from quad_drake.schema import number, numbers_of

GROUND_EFFECT_FIELDS = ("ground_z", "shaft_x", "shaft_y", "shaft_radius", "shaft_floor_z", "min_height_ratio")
"""The Context parameter of a plant with ground effect, in this order (a shaft of radius 0 is none)."""


@dataclass(frozen=True)
class GroundEffect:
    """The ground under a full-model flight and the clamp of the Cheeseman–Bennett factor."""

    ground_z: float = 0.0
    """Earth z of the ground plane (m, z down): the missions' ground level."""
    shaft: tuple[float, float, float, float] | None = None
    """A mineshaft ``(x, y, radius, floor_z)`` (m): inside its circle the ground is its floor."""
    min_height_ratio: float = 0.5
    """The factor uses ``max(h, min_height_ratio · R)``: at most 4/3 for the default 0.5 (above
    0.25, where the formula diverges)."""

    def __post_init__(self):
        number(self.ground_z, "ground_z", POSITION)
        number(self.min_height_ratio, "min_height_ratio", GROUND_CLAMP)
        if self.shaft is not None:
            x, y, radius, floor_z = numbers_of(self.shaft, "shaft", 4)
            number(radius, "shaft radius", SIZE)
            number(floor_z, "shaft floor_z", POSITION)
            if floor_z <= self.ground_z:
                raise ValueError(f"shaft floor_z must lie below the ground (z down: above {self.ground_z}), "
                                 f"got {floor_z}")

    @property
    def parameters(self) -> list[float]:
        """The Context parameter (:data:`GROUND_EFFECT_FIELDS`)."""
        shaft = self.shaft or (0.0, 0.0, 0.0, self.ground_z)
        return [float(self.ground_z), *(float(v) for v in shaft), float(self.min_height_ratio)]


def thrust_factor(rotor_radius, height, min_height_ratio):
    """Cheeseman–Bennett ``T_IGE / T_OGE`` at rotor height ``height`` (m) above the ground, clamped."""
    ratio = rotor_radius / (4.0 * maximum(height, min_height_ratio * rotor_radius))
    return 1.0 / (1.0 - ratio * ratio)


def rotor_offsets(arm):
    """Body-axis ``(x, y)`` of rotors 1–4 (front, back, right, left: eq. 2.2–2.5)."""
    return ((arm, 0.0), (-arm, 0.0), (0.0, arm), (0.0, -arm))


def rotor_factors(vehicle, ground, position, dcm):
    """The four rotors' factors for the vehicle at earth ``position`` with attitude ``dcm``
    (earth → body, eq. 2.16); ``ground`` holds :data:`GROUND_EFFECT_FIELDS`."""
    ground_z, shaft_x, shaft_y, radius, floor_z, clamp = ground
    factors = []
    for bx, by in rotor_offsets(vehicle.arm_length):
        x = position[0] + dcm[0, 0] * bx + dcm[1, 0] * by  # earth position of the rotor: DCM^T (bx, by, 0)
        y = position[1] + dcm[0, 1] * bx + dcm[1, 1] * by
        z = position[2] + dcm[0, 2] * bx + dcm[1, 2] * by
        inside = (x - shaft_x) ** 2 + (y - shaft_y) ** 2 - radius * radius
        floor = where_negative(inside, floor_z, ground_z)
        factors.append(thrust_factor(vehicle.rotor_radius, floor - z, clamp))
    return factors
