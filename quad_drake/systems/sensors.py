"""Onboard instrumentation of chapter 7 (section 7.2.1; docs/decisions.md) as one sampled Drake system.

The X-Pro's rate gyros (behind an RC low-pass), an ADXL330 accelerometer (behind an adjustable
anti-alias filter) and an ultrasonic ranger, all read by 12-bit PICs at the 20 Hz set by the
ranger; the rotor currents add electromagnetic (EM) noise at the rotor frequency.

Everything is discrete state updated by one periodic event (plus an initialization event for the
sample at t = 0), so the model adds no continuous states and no small steps to a simulation.
The analogue first-order filters act on continuous signals; they are applied in exact discrete
form, per channel:

* rigid-body signal (slowly varying): the filter discretised with a hold (``filter_hold``):
  ``"zoh"`` (default) assumes the input held at ``u(t_{k-1})`` over ``[t_{k-1}, t_k)``, i.e.
  ``y_k = a y_{k-1} + (1 - a) u_{k-1}`` with ``a = exp(-2 pi f_c T)``; ``"foh"`` assumes the input
  linear between samples (exact for ramps, no half-period lag);
* white sensor noise: the filter output is an Ornstein-Uhlenbeck process, sampled exactly:
  ``n_k = a n_{k-1} + sqrt(1 - a^2) sigma w_k`` (``sigma`` is the std at the filter output);
* EM sinusoid at ``omega`` (mean rotor speed, rad/s): the filter's exact steady-state response,
  gain ``1/sqrt(1 + (f/f_c)^2)`` and lag ``atan(f/f_c)`` with ``f = omega / 2 pi``, evaluated at the
  sample instant. Its phase is accumulated sample by sample (``phase_k = phase_{k-1} + omega_k T``),
  so a 20 Hz sampler aliases it exactly as the real one would (40 Hz reads as a constant, 41 Hz
  as a 1 Hz wave).

Then each channel is clipped to its range and quantised to 12 bits (noise first, then clipping,
then quantisation). The filters start in steady state at the first sample (the vehicle is assumed
to have been at rest before t = 0).

Randomness: sample k's draws come from ``np.random.default_rng([seed, k, 1])`` and the
once-per-instance draws (accelerometer scale errors, EM phases) from ``default_rng([seed, 0, 3])``,
so a seed fixes every output however often or in whatever order simulations are run. The
non-zero last entry is a stream tag: NumPy's ``SeedSequence`` ignores trailing zeros (``[s, 0]``
seeds like ``[s]``), so a tag last keeps these streams apart from ``WindSource``'s ``[seed, k]``
and ``BluetoothLink``'s ``[seed, k, 2]`` when one seed is shared.

Drake semantics worth knowing: the outputs are state, so they have no direct feedthrough; a
system that samples them at the same instant ``t_k`` reads the reading of ``t_{k-1}`` (Drake
discrete updates at one instant all read the previous state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from quad_drake.dynamics.kinematics import body_rates_zxy, dcm_zxy
from quad_drake.vehicle import G


@dataclass(frozen=True)
class SensorConfig:
    """Numbers of the chapter-7 sensor set (section 7.2.1, Table 7.1). Units in each field's doc."""

    sample_rate_hz: float = 20.0
    """Sample rate of every channel (Hz): "an update rate of 20 Hz which is limited by the
    ultrasonic sensor" (7.2.1)."""
    adc_bits: int = 12
    """A/D resolution of every analogue channel (bits): "PIC microcontrollers with 12bit resolution"
    (7.2.1)."""

    gyro_cutoff_hz: float = 5.0
    """Cutoff of the gyros' first-order RC low-pass (Hz). Not printed (7.2.1 says only "a low-pass
    filter"): chosen at half the 10 Hz Nyquist frequency; it passes the rigid-body dynamics
    (gain 0.98, lag 11 deg at 1 Hz) and attenuates the rotor-frequency EM noise (gain 0.15-0.2 at
    24-34 Hz, the Draganflyer's rotor speeds), while a single pole is a weak anti-alias filter."""
    gyro_range: float = math.radians(300.0)
    """Gyro full scale +/- (rad/s). Not printed: +/-300 deg/s, the range of the ADXRS300-class
    MEMS rate gyros of that era; the 12-bit step is then 0.146 deg/s."""
    gyro_noise_std: float = math.radians(0.1) * math.sqrt(math.pi / 2 * 5.0)
    """Gyro noise std at the filter output (rad/s). Not printed: 0.1 deg/s/sqrt(Hz) (ADXRS300-class
    density) over the 5 Hz filter's noise bandwidth (pi/2) f_c, i.e. 0.28 deg/s."""

    accel_range_g: float = 3.0
    """Accelerometer full scale +/- (g): "capable of measuring up to 3 g" (7.2.1, Table 7.1)."""
    accel_scale_error: float = 0.10
    """Sensitivity accuracy (fraction): "sensitivity accuracy of 10 %" (7.2.1). Each axis's scale
    factor is ``1 + U(-e, e)``, drawn once from the seed."""
    accel_noise_density_g: tuple[float, float, float] = (280e-6, 280e-6, 350e-6)
    """Noise density per body axis (g/sqrt(Hz)): ADXL330 280 ug/sqrt(Hz) on x, y and 350 on z
    (Table 7.1). The std at the filter output is density * g * sqrt((pi/2) f_aa)."""
    accel_cutoff_hz: float = 5.0
    """Cutoff of the accelerometer's first-order anti-alias filter (Hz): "a simple anti-aliasing
    filter with a adjustable cutoff frequency" (7.2.1); set like the gyros'."""

    altitude_min: float = 0.03
    """Shortest range of the ultrasonic ranger (m): "3 cm up to 5 m" (7.2.1)."""
    altitude_max: float = 5.0
    """Longest range of the ranger (m), also the top of its 12-bit scale (0 to 5 m) (7.2.1)."""
    altitude_accuracy: float = 0.01
    """Ranger error bound (m): "accuracy: +/-1 cm" (7.2.1), modelled as uniform in [-a, a]
    (a calibration bound, not a standard deviation), independent per sample."""
    altitude_max_tilt: float = math.radians(45.0)
    """Largest tilt at which the ranger sees the ground (rad): "roll or pitch angles of up to
    45 degrees" (7.2.1), read as the angle between body z and the vertical."""
    tilt_compensation: bool = False
    """False: output the slant range along body z, as the ranger does (``h / cos(tilt)``).
    True: output ``slant * cos(tilt)``, the height (tilt from the true state)."""
    ground_z: float = 0.0
    """Earth z of the flat ground below the vehicle (m, z down)."""

    em_gyro_amplitude: float = 0.05
    """Amplitude of the rotor-frequency EM sinusoid on each gyro channel before its filter
    (rad/s). Not printed ("significant noise", 7.3): 2.9 deg/s."""
    em_accel_amplitude: float = 0.5
    """Amplitude of the EM sinusoid on each accelerometer channel before its filter (m/s^2).
    Not printed: about 0.05 g."""

    filter_hold: str = "zoh"
    """Input hold of the rigid-body filter discretisation: "zoh" or "foh" (see module doc)."""

    def __post_init__(self):
        positive = ("sample_rate_hz", "gyro_cutoff_hz", "gyro_range", "accel_range_g", "accel_cutoff_hz")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"SensorConfig.{name} must be > 0, got {getattr(self, name)!r}")
        nonnegative = ("gyro_noise_std", "accel_scale_error", "altitude_accuracy", "em_gyro_amplitude",
                       "em_accel_amplitude")  # fmt: skip
        for name in nonnegative:
            if not getattr(self, name) >= 0:
                raise ValueError(f"SensorConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if len(self.accel_noise_density_g) != 3 or min(self.accel_noise_density_g) < 0:
            raise ValueError("SensorConfig.accel_noise_density_g must be 3 numbers >= 0")
        if not 0 <= self.altitude_min < self.altitude_max:
            raise ValueError("SensorConfig needs 0 <= altitude_min < altitude_max")
        if not (isinstance(self.adc_bits, int) and self.adc_bits >= 1):
            raise ValueError(f"SensorConfig.adc_bits must be a positive integer, got {self.adc_bits!r}")
        if self.filter_hold not in ("zoh", "foh"):
            raise ValueError(f"SensorConfig.filter_hold must be 'zoh' or 'foh', got {self.filter_hold!r}")

    @property
    def sample_period_s(self) -> float:
        """Sample period T (s)."""
        return 1.0 / self.sample_rate_hz


def quantise(value, low, high, bits):
    """Clip ``value`` to ``[low, high]`` and round to the nearest of the ``2**bits`` A/D codes.

    Code c reads ``low + c * step`` with ``step = (high - low) / 2**bits``, c in ``0 .. 2**bits - 1``:
    zero is representable on a symmetric range and the top reading is ``high - step``.
    """
    step = (high - low) / 2**bits
    code = np.clip(np.round((np.clip(value, low, high) - low) / step), 0, 2**bits - 1)
    return low + code * step


class SensorModel(LeafSystem):
    """Gyros, accelerometer and ultrasonic ranger of section 7.2.1, sampled at 20 Hz.

    Inputs: ``x`` (12, the state of docs/conventions.md), ``specific_force`` (3, body axes, m/s^2: an ideal
    accelerometer's reading), ``rotor_speeds`` (4, rad/s; their mean sets the EM frequency).
    Outputs (piecewise constant, changing only at the sample instants ``k T``):
    ``gyro`` (3, body rates p, q, r, rad/s), ``accel`` (3, body axes, m/s^2), ``altitude``
    (1, m, ranger reading; the last valid reading while invalid, 0 before any) and
    ``altitude_valid`` (1, 1.0 or 0.0: 0.0 out of range or tilted beyond 45 deg).
    See the module doc for the filter discretisation and the seeding.
    """

    def __init__(self, config: SensorConfig = SensorConfig(), seed: int = 0):
        super().__init__()
        self.config = c = config
        self.seed = int(seed)
        T = c.sample_period_s
        once = np.random.default_rng([self.seed, 0, 3])
        self.accel_scale = 1.0 + once.uniform(-c.accel_scale_error, c.accel_scale_error, 3)
        """Per-axis accelerometer scale factors (-), drawn once from the seed."""
        self.em_phase = once.uniform(0.0, 2 * np.pi, 6)
        """EM phase offset of each channel (gyro p, q, r, accel x, y, z) (rad)."""

        # Six analogue channels: gyro p, q, r then accel x, y, z.
        self._cutoff = np.repeat([c.gyro_cutoff_hz, c.accel_cutoff_hz], 3)
        self._a = np.exp(-2 * np.pi * self._cutoff * T)
        if c.filter_hold == "zoh":
            self._b_prev, self._b_now = 1.0 - self._a, np.zeros(6)
        else:
            beta = 1.0 - (1.0 - self._a) / (2 * np.pi * self._cutoff * T)
            self._b_prev, self._b_now = 1.0 - self._a - beta, beta
        accel_std = np.asarray(c.accel_noise_density_g) * G * np.sqrt(np.pi / 2 * c.accel_cutoff_hz)
        self._std = np.concatenate([np.full(3, c.gyro_noise_std), accel_std])
        self._em_amplitude = np.repeat([c.em_gyro_amplitude, c.em_accel_amplitude], 3)
        self._high = np.repeat([c.gyro_range, c.accel_range_g * G], 3)

        self._x = self.DeclareVectorInputPort("x", 12)
        self._specific_force = self.DeclareVectorInputPort("specific_force", 3)
        self._rotor_speeds = self.DeclareVectorInputPort("rotor_speeds", 4)
        self._readings = self.DeclareDiscreteState(6)
        self._altitude = self.DeclareDiscreteState(2)  # [reading held, valid flag]
        # Filter memory: previous ideal input (6), filtered signal (6), filtered noise (6), EM phase.
        self._memory = self.DeclareDiscreteState(19)
        self.DeclareVectorOutputPort("gyro", 3, self._output(self._readings, 0, 3),
                                     prerequisites_of_calc={self.xd_ticket()})  # fmt: skip
        self.DeclareVectorOutputPort("accel", 3, self._output(self._readings, 3, 6),
                                     prerequisites_of_calc={self.xd_ticket()})  # fmt: skip
        self.DeclareVectorOutputPort("altitude", 1, self._output(self._altitude, 0, 1),
                                     prerequisites_of_calc={self.xd_ticket()})  # fmt: skip
        self.DeclareVectorOutputPort("altitude_valid", 1, self._output(self._altitude, 1, 2),
                                     prerequisites_of_calc={self.xd_ticket()})  # fmt: skip
        self.DeclareInitializationDiscreteUpdateEvent(self._first_sample)
        self.DeclarePeriodicDiscreteUpdateEvent(T, T, self._next_sample)

    # -- outputs ---------------------------------------------------------------------------------
    @staticmethod
    def _output(group, start, stop):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(group).value()[start:stop])

        return calc

    # -- the sampler -----------------------------------------------------------------------------
    def _ideal(self, context):
        """Ideal analogue inputs of the six channels: true body rates and scaled specific force."""
        x = self._x.Eval(context)
        rates = body_rates_zxy(float(x[6]), float(x[8]), float(x[9]), float(x[10]), float(x[11]))
        force = self.accel_scale * self._specific_force.Eval(context)
        return np.concatenate([rates, force]), x

    def _em(self, omega, phase):
        """Filtered EM sinusoid at the sample instant: exact steady-state gain and lag."""
        ratio = omega / (2 * np.pi) / self._cutoff
        return self._em_amplitude / np.sqrt(1 + ratio**2) * np.sin(phase + self.em_phase - np.arctan(ratio))

    def _first_sample(self, context, discrete_state):
        """Sample 0 (initialization event): filters in steady state at the current input."""
        u, x = self._ideal(context)
        normals, uniform = self._draws(context)
        self._write(context, discrete_state, u, u, self._std * normals, 0.0, x, uniform, held=0.0)

    def _next_sample(self, context, discrete_state):
        """Sample k >= 1 (periodic event): advance the exact discrete filters by one period."""
        memory = context.get_discrete_state(self._memory).value()
        u_prev, y_prev, n_prev, phase_prev = memory[0:6], memory[6:12], memory[12:18], memory[18]
        u, x = self._ideal(context)
        normals, uniform = self._draws(context)
        y = self._a * y_prev + self._b_prev * u_prev + self._b_now * u
        n = self._a * n_prev + np.sqrt(1 - self._a**2) * self._std * normals
        phase = math.fmod(phase_prev + self._omega(context) * self.config.sample_period_s, 2 * np.pi)
        held = context.get_discrete_state(self._altitude).value()[0]
        self._write(context, discrete_state, u, y, n, phase, x, uniform, held)

    def _omega(self, context):
        return float(np.mean(np.abs(self._rotor_speeds.Eval(context))))

    def _draws(self, context):
        """Sample k's standard normals (6) and uniform altitude error in [-1, 1]."""
        k = int(round(context.get_time() * self.config.sample_rate_hz))
        rng = np.random.default_rng([self.seed, k, 1])
        return rng.standard_normal(6), rng.uniform(-1.0, 1.0)

    def _write(self, context, discrete_state, u, y, n, phase, x, uniform, held):
        """Store sample k: filtered signal + noise + EM, clipped and quantised; the ranger."""
        c = self.config
        readings = quantise(y + n + self._em(self._omega(context), phase), -self._high, self._high, c.adc_bits)
        altitude, valid = self._range(x, uniform * c.altitude_accuracy)
        discrete_state.set_value(self._readings, readings)
        discrete_state.set_value(self._altitude, [altitude if valid else held, float(valid)])
        discrete_state.set_value(self._memory, np.concatenate([u, y, n, [phase]]))

    def _range(self, x, error):
        """Ranger reading (m) and validity: slant range along body z to flat ground (7.2.1)."""
        c = self.config
        cos_tilt = dcm_zxy(float(x[6]), float(x[7]), float(x[8]))[2, 2]
        height = c.ground_z - x[2]
        if cos_tilt < math.cos(c.altitude_max_tilt) - 1e-12:
            return 0.0, False
        slant = height / cos_tilt
        if not c.altitude_min <= slant <= c.altitude_max:
            return 0.0, False
        reading = (slant * cos_tilt if c.tilt_compensation else slant) + error
        return float(quantise(reading, 0.0, c.altitude_max, c.adc_bits)), True
