"""The wind a mission or a flight asks for, as data (no Drake): constant plus Gaussian gusts
(section 3.1.1; docs/conventions.md). :class:`~quad_drake.systems.wind.WindConfig` flies it;
mission files declare it through the same fields (``quad_drake.schema``)."""

from __future__ import annotations

from dataclasses import dataclass

from quad_drake.limits import GUST_PERIOD, GUST_VARIANCE, WIND
from quad_drake.schema import setting

Vec3 = tuple[float, float, float]
ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class WindSpec:
    """Wind as kinematic drift: ``constant + gust``, ``gust ~ N(mean, variance)`` per earth axis."""

    constant: Vec3 = setting(ZERO3, kind="vector", length=3, range=WIND,
                             doc="steady wind velocity, earth axes (a positive z blows downward)")
    gust_variance: Vec3 = setting(ZERO3, kind="vector", length=3, range=GUST_VARIANCE,
                                  doc='variance of each gust sample (the thesis\'s "variance of 0.01 m/s")')
    gust_mean: Vec3 = setting(ZERO3, kind="vector", length=3, range=WIND,
                              doc="mean of the gusts (non-zero only in the X-Pro hover demo, section 4.2.3)")
    gust_period_s: float = setting(0.05, kind="number", range=GUST_PERIOD,
                                   doc="each gust sample is held this long (20 Hz, chapter 7's sample rate)")

    def __post_init__(self):
        for name, bounds in (("constant", WIND), ("gust_variance", GUST_VARIANCE), ("gust_mean", WIND)):
            value = tuple(getattr(self, name))
            if len(value) != 3:
                raise ValueError(f"wind {name} must be 3 numbers, got {value!r}")
            for v in value:
                bounds.require(float(v), f"wind {name}:")
        GUST_PERIOD.require(float(self.gust_period_s), "wind gust_period_s:")

    @property
    def gusty(self) -> bool:
        """Whether any gust component is non-zero."""
        return any(self.gust_variance) or any(self.gust_mean)
