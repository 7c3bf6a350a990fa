"""A notch filter that tracks the rotor frequency (sections 7.2.1, 7.3, 8.7.2; docs/decisions.md, EM filtering).

The rotor currents put electromagnetic noise on the gyros and the accelerometer at the rotor
frequency, which varies with rotor speed, so "a simple, low-pass filter [is] inadequate" (8.7.2).
The groundstation knows the rotor speed: it commands the voltages, and ``Omega = c v``
(:func:`~quad_drake.dynamics.powerplant.rotor_speed`). Sampled every T, the noise is a sinusoid
of normalised frequency ``w0 = Omega T`` (mod 2 pi: the 20 Hz sampler aliases the 24-34 Hz
rotor frequency to 4-14 Hz), and the second-order notch

    H(z) = g (1 - 2 cos(w0) z^-1 + z^-2) / (1 - 2 r cos(w0) z^-1 + r^2 z^-2)

has its zeros on the unit circle at ``exp(+/- j w0)``: it removes that sinusoid exactly, with unit
gain at DC (``g``) and a -3 dB width of about ``(1 - r) / (pi T)`` Hz. ``w0`` is recomputed at
every sample from the mean commanded voltage (the EM model's frequency,
:mod:`~quad_drake.systems.sensors`). When the rotor frequency aliases to within ``min_offset_hz``
of DC (a multiple of the sample rate), the noise is indistinguishable from the rigid-body
signal (the thesis's "a rotor speed which introduces noise at the same frequency as the
vehicle's dynamics", 7.2.1) and the filter passes the signal unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from quad_drake.dynamics.powerplant import rotor_speed
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.limits import NOISE, SENSOR_RATE
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle


@dataclass(frozen=True)
class NotchConfig:
    """Numbers of :class:`TrackingNotch`."""

    rate_hz: float = 20.0
    """Sample rate (Hz): the sensors' (section 7.2.1)."""
    pole_radius: float = 0.85
    """r: the notch's width, about (1 - r) / (pi T) = 0.95 Hz at 20 Hz."""
    min_offset_hz: float = 0.5
    """Aliased frequencies nearer DC than this (Hz) are passed, not notched."""
    sample_offset_s: float = 1e-4
    """Sample instants ``k T + offset`` (s): just after the sensors' own samples at ``k T``."""
    vehicle: Vehicle = DRAGANFLYER_V
    """Whose powerplant maps voltage to rotor speed."""

    def __post_init__(self):
        SENSOR_RATE.require(self.rate_hz, "NotchConfig.rate_hz")
        if not 0 < self.pole_radius < 1:
            raise ValueError(f"NotchConfig.pole_radius must be in (0, 1), got {self.pole_radius!r}")
        NOISE.require(self.min_offset_hz, "NotchConfig.min_offset_hz")
        if not 0 <= self.sample_offset_s < 1.0 / self.rate_hz:
            raise ValueError(f"NotchConfig.sample_offset_s must be in [0, period), got {self.sample_offset_s!r}")


def notch_coefficients(w0: float, r: float):
    """``(b, a)`` of the unit-DC-gain notch at normalised frequency ``w0`` (rad/sample)."""
    c = math.cos(w0)
    a = np.array([1.0, -2.0 * r * c, r * r])
    b = np.array([1.0, -2.0 * c, 1.0])
    return b * a.sum() / b.sum(), a


class TrackingNotch(WithoutContinuousState, LeafSystem):
    """The rotor-tracking notch on ``size`` channels (module doc).

    Inputs ``signal`` (size; e.g. gyro and accelerometer readings) and ``voltages`` (4, the
    commanded rotor voltages, V). Output ``filtered`` (size), state, changing at the samples
    ``k T + offset``. The filter starts in steady state at its first input.
    """

    def __init__(self, size: int, config: NotchConfig = NotchConfig()):
        super().__init__()
        self.config, self.size = config, int(size)
        self._signal = self.DeclareVectorInputPort("signal", self.size)
        self._voltages = self.DeclareVectorInputPort("voltages", 4)
        self._output = self.DeclareDiscreteState(self.size)
        self._memory = self.DeclareDiscreteState(4 * self.size + 1)  # x[k-1], x[k-2], y[k-1], y[k-2], started
        self.DeclareStateOutputPort("filtered", self._output)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, config.sample_offset_s, self._sample)

    def frequency(self, voltages) -> float:
        """The EM frequency w0 (rad/sample) of the mean rotor speed at ``voltages``."""
        omega = np.mean([rotor_speed(self.config.vehicle, float(v)) for v in voltages])
        return omega / self.config.rate_hz

    def coefficients(self, voltages):
        """``(b, a)`` of the notch at ``voltages`` (:func:`notch_coefficients`), or None where the
        EM frequency aliases too near DC and the signal is passed (module doc)."""
        w0 = self.frequency(voltages)
        aliased_hz = abs(math.remainder(w0, 2 * math.pi)) * self.config.rate_hz / (2 * math.pi)
        return None if aliased_hz < self.config.min_offset_hz else notch_coefficients(w0, self.config.pole_radius)

    def _sample(self, context, discrete_state):
        x = self._signal.Eval(context)
        memory = context.get_discrete_state(self._memory).value()
        n = self.size
        if memory[-1] == 0:
            x1 = x2 = y1 = y2 = x
        else:
            x1, x2, y1, y2 = (memory[i * n : (i + 1) * n] for i in range(4))
        coefficients = self.coefficients(self._voltages.Eval(context))
        if coefficients is None:
            y = x
        else:
            b, a = coefficients
            y = b[0] * x + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2
        discrete_state.set_value(self._output, y)
        discrete_state.set_value(self._memory, np.concatenate([x, x1, y, y1, [1.0]]))
