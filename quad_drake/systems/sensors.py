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

Randomness: each sample's six standard normals and the ranger's uniform draw come from two
Drake ``RandomSource``s redrawn at the sample rate, and the once-per-realisation draws
(accelerometer scale errors, EM phases: nine uniforms, the ``calibration``) from a third drawn
once (:func:`~quad_drake.systems.noise.once_source`), so all of them are Context state and
``SetRandomContext`` with a seed fixes every output however often or in whatever order
simulations are run. :class:`SensorModel` is the Diagram of the sampler (:class:`SensorSampler`)
and its three sources (:func:`sensor_noise`).

Drake semantics worth knowing: the outputs are state, so they have no direct feedthrough; a
system that samples them at the same instant ``t_k`` reads the reading of ``t_{k-1}`` (Drake
discrete updates at one instant all read the previous state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from quad_drake.dynamics.kinematics import body_rates_zxy
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.systems.noise import noise_source, once_source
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
    factor is ``1 + U(-e, e)``, drawn once per realisation."""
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
    clipped = np.minimum(np.maximum(value, low), high)  # np.clip's arithmetic, without its overhead
    code = np.minimum(np.maximum(np.round((clipped - low) / step), 0), 2**bits - 1)
    return low + code * step


class SensorSteps:
    """The sampler's arithmetic, free of Drake: what :class:`SensorSampler` does at each sample
    instant (one row of :meth:`run`), and what :func:`readings_from_samples` does after a flight
    (all rows at once).

    A sample's inputs are the state ``x`` (12), the ideal ``specific_force`` (3), the
    ``rotor_speeds`` (4), six standard ``normals``, one ``uniform`` draw in [0, 1) and the nine
    uniform draws of the ``calibration`` (:meth:`calibration`).
    """

    def __init__(self, config: SensorConfig = SensorConfig()):
        self.config = c = config
        T = c.sample_period_s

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
        self._noise_gain = np.sqrt(1 - self._a**2) * self._std
        self._em_amplitude = np.repeat([c.em_gyro_amplitude, c.em_accel_amplitude], 3)
        self._high = np.repeat([c.gyro_range, c.accel_range_g * G], 3)
        self._tilt_limit = math.cos(c.altitude_max_tilt) - 1e-12

    @property
    def rigid_body_filter(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a, b_prev, b_now)`` (6 each: gyro p, q, r, accel x, y, z) of the analogue filters'
        discrete form on the rigid-body signal, ``y_k = a y_{k-1} + b_prev u_{k-1} + b_now u_k``
        (module doc, ``filter_hold``)."""
        return self._a.copy(), self._b_prev.copy(), self._b_now.copy()

    def calibration(self, draws) -> tuple[np.ndarray, np.ndarray]:
        """``(accel_scale (..., 3), em_phase (..., 6))`` of the calibration ``draws`` (..., 9),
        uniform in [0, 1): per-axis accelerometer scale factors ``1 + U(-e, e)`` and the EM
        phase offset of each channel (gyro p, q, r, accel x, y, z; rad)."""
        draws = np.asarray(draws, dtype=float)
        error = self.config.accel_scale_error
        return 1.0 + (2.0 * draws[..., :3] - 1.0) * error, 2 * np.pi * draws[..., 3:]

    def run(self, x, specific_force, rotor_speeds, normals, uniform, calibration, memory=None, held=0.0):
        """Samples from arrays with one row per sample (``uniform`` one column). ``memory`` is
        the previous sample's filter memory (19) and ``held`` its held altitude; ``memory=None``
        makes the first row sample 0, the filters in steady state at its input.

        Returns ``(readings (N, 6), altitude (N,), valid (N,), memory)``: everything but the
        filter recursion is evaluated on whole arrays, and a one-row call does the same
        arithmetic as a row of a long one.
        """
        c, period = self.config, self.config.sample_period_s
        scale, phase_offset = self.calibration(calibration)
        u = self._ideal(x, specific_force, scale)
        omega = _mean_speed(rotor_speeds)
        rows = len(u)
        y, n, phase = np.empty((rows, 6)), np.empty((rows, 6)), np.empty(rows)
        for k in range(rows):
            if k == 0 and memory is None:
                y[0], n[0], phase[0] = u[0], self._std * normals[0], 0.0
                continue
            if k == 0:
                u_prev, y_prev, n_prev, phase_prev = memory[0:6], memory[6:12], memory[12:18], memory[18]
            else:
                u_prev, y_prev, n_prev, phase_prev = u[k - 1], y[k - 1], n[k - 1], phase[k - 1]
            y[k] = self._a * y_prev + self._b_prev * u_prev + self._b_now * u[k]
            n[k] = self._a * n_prev + self._noise_gain * normals[k]
            phase[k] = math.fmod(phase_prev + omega[k] * period, 2 * np.pi)
        em = self._em(omega[:, None], phase[:, None] + phase_offset)
        readings = quantise(y + n + em, -self._high, self._high, c.adc_bits)
        altitude, valid = self._range(x, (2.0 * np.asarray(uniform)[:, 0] - 1.0) * c.altitude_accuracy)
        # An invalid reading holds the last valid one (``held`` before the first).
        last = np.maximum.accumulate(np.where(valid, np.arange(rows), -1))
        altitude = np.where(last >= 0, altitude[np.maximum(last, 0)], held)
        return readings, altitude, valid.astype(float), np.concatenate([u[-1], y[-1], n[-1], [phase[-1]]])

    def _ideal(self, x, specific_force, scale):
        """Ideal analogue inputs of the six channels (rows): true body rates, scaled specific force."""
        x = np.asarray(x, dtype=float)
        rates = body_rates_zxy(x[:, 6], x[:, 8], x[:, 9], x[:, 10], x[:, 11])
        return np.column_stack([*rates, scale * np.asarray(specific_force)])

    def _em(self, omega, phase):
        """Filtered EM sinusoid at the sample instants (``phase``: with each channel's offset):
        exact steady-state gain and lag."""
        ratio = omega / (2 * np.pi) / self._cutoff
        return self._em_amplitude / np.sqrt(1 + ratio**2) * np.sin(phase - np.arctan(ratio))

    def _range(self, x, error):
        """Ranger readings (m) and validity: slant range along body z to flat ground (7.2.1)."""
        c = self.config
        x = np.asarray(x, dtype=float)
        cos_tilt = np.cos(x[:, 7]) * np.cos(x[:, 6])  # the (3, 3) entry of R_zxy (eq. 2.22)
        height = c.ground_z - x[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            slant = height / cos_tilt
        valid = (cos_tilt >= self._tilt_limit) & (c.altitude_min <= slant) & (slant <= c.altitude_max)
        reading = (slant * cos_tilt if c.tilt_compensation else slant) + error
        return np.where(valid, quantise(np.where(valid, reading, 0.0), 0.0, c.altitude_max, c.adc_bits), 0.0), valid


def _mean_speed(rotor_speeds):
    """Mean absolute rotor speed per row (rad/s): the EM frequency."""
    speeds = np.abs(np.asarray(rotor_speeds, dtype=float))
    return (speeds[:, 0] + speeds[:, 1] + speeds[:, 2] + speeds[:, 3]) / 4.0


SENSOR_INPUTS = ("x", "specific_force", "rotor_speeds", "normals", "uniform", "calibration")
"""What a sample reads, in :class:`SensorSteps`'s argument order."""
SENSOR_OUTPUTS = ("gyro", "accel", "altitude", "altitude_valid")
"""The sensor readings, as ports of :class:`SensorModel` and signals of a flight log."""


def readings_from_samples(steps: SensorSteps, samples: dict) -> dict:
    """The readings a :class:`SensorModel` logger records, from its inputs logged at the sample
    instants (``samples[name]``: one row per instant ``k T``, k = 0, 1, …, for each of
    :data:`SENSOR_INPUTS`).

    Logged at ``k T`` (Drake publishes before the updates at ``k T``), sample ``k - 1``'s reading
    shows (zeros at 0, before any sample); this returns that series, one row per input row.
    The noise a sample uses is the draw made at its own instant (see :class:`SensorSampler`),
    which a logger records one instant later.
    """
    rows = len(samples["x"])
    out = {name: np.zeros((rows, 3 if name in ("gyro", "accel") else 1)) for name in SENSOR_OUTPUTS}
    if rows < 2:
        return out
    inputs = [samples[name][1:] if name in ("normals", "uniform", "calibration") else samples[name][:-1]
              for name in SENSOR_INPUTS]
    readings, altitude, valid, _ = steps.run(*inputs)
    out["gyro"][1:], out["accel"][1:] = readings[:, :3], readings[:, 3:]
    out["altitude"][1:, 0], out["altitude_valid"][1:, 0] = altitude, valid
    return out


def sensor_noise(builder, config: SensorConfig) -> dict:
    """Add the sensors' random sources to ``builder``; returns their output ports by sampler
    input: ``normals`` and ``uniform`` (redrawn every sample) and ``calibration`` (drawn once)."""
    period = config.sample_period_s
    normals = builder.AddNamedSystem("sensor_normal_noise", noise_source(RandomDistribution.kGaussian, 6, period))
    uniform = builder.AddNamedSystem("sensor_uniform_noise", noise_source(RandomDistribution.kUniform, 1, period))
    calibration = builder.AddNamedSystem("sensor_calibration", once_source(9))
    return {"normals": normals.get_output_port(0), "uniform": uniform.get_output_port(0),
            "calibration": calibration.get_output_port(0)}


class SensorModel(Diagram):
    """Gyros, accelerometer and ultrasonic ranger of section 7.2.1, sampled at 20 Hz: the
    :class:`SensorSampler` fed by its random sources (module doc). Ports as the sampler's,
    without its random inputs; :meth:`calibration` reads a realisation's scale errors and phases."""

    def __init__(self, config: SensorConfig = SensorConfig()):
        super().__init__()
        self.config = config
        builder = DiagramBuilder()
        self.sampler = builder.AddNamedSystem("sampler", SensorSampler(config))
        self._random = sensor_noise(builder, config)
        for name, port in self._random.items():
            builder.Connect(port, self.sampler.GetInputPort(name))
        for name in SENSOR_INPUTS[:3]:
            builder.ExportInput(self.sampler.GetInputPort(name), name)
        for name in SENSOR_OUTPUTS:
            builder.ExportOutput(self.sampler.GetOutputPort(name), name)
        builder.BuildInto(self)
        self.set_name("sensors")

    def calibration(self, root_context) -> tuple[np.ndarray, np.ndarray]:
        """``(accel_scale (3), em_phase (6))`` of the realisation in ``root_context``."""
        port = self._random["calibration"]
        draws = port.Eval(port.get_system().GetMyContextFromRoot(root_context))
        return self.sampler.steps.calibration(draws)


class SensorSampler(WithoutContinuousState, LeafSystem):
    """Gyros, accelerometer and ultrasonic ranger of section 7.2.1, sampled at 20 Hz
    (:class:`SensorSteps` at each sample instant).

    Inputs: ``x`` (12, the state of docs/conventions.md), ``specific_force`` (3, body axes, m/s^2: an ideal
    accelerometer's reading), ``rotor_speeds`` (4, rad/s; their mean sets the EM frequency).
    Outputs (piecewise constant, changing only at the sample instants ``k T``):
    ``gyro`` (3, body rates p, q, r, rad/s), ``accel`` (3, body axes, m/s^2), ``altitude``
    (1, m, ranger reading; the last valid reading while invalid, 0 before any) and
    ``altitude_valid`` (1, 1.0 or 0.0: 0.0 out of range or tilted beyond 45 deg).
    Random inputs: ``normals`` (6, standard normal), ``uniform`` (1, in [0, 1)) and
    ``calibration`` (9, in [0, 1); :meth:`SensorSteps.calibration`), read at each sample instant. From Drake ``RandomSource``s redrawn at the same instants, a sample uses the
    draw made at its own instant (Drake applies a source's unrestricted update before the
    discrete updates of that instant).

    Sample k is taken by a periodic event at ``k T`` from k = 0 (at the same instants as every
    other sampled system, so none of them is read before or after it by a rounding of the event
    time), and reads its inputs as they are after any initialization events.
    See the module doc for the filter discretisation and the randomness.
    """

    def __init__(self, config: SensorConfig = SensorConfig()):
        super().__init__()
        self.config = config
        self.steps = SensorSteps(config)
        self._inputs = [self.DeclareVectorInputPort(name, size)
                        for name, size in zip(SENSOR_INPUTS, (12, 3, 4, 6, 1, 9))]  # fmt: skip
        self._gyro = self.DeclareDiscreteState(3)
        self._accel = self.DeclareDiscreteState(3)
        self._altitude = self.DeclareDiscreteState(1)  # the reading held while invalid
        self._valid = self.DeclareDiscreteState(1)
        # Filter memory: previous ideal input (6), filtered signal (6), filtered noise (6), EM phase.
        self._memory = self.DeclareDiscreteState(19)
        self._taken = self.DeclareDiscreteState(1)  # samples taken so far
        for name, group in zip(SENSOR_OUTPUTS, (self._gyro, self._accel, self._altitude, self._valid)):
            self.DeclareStateOutputPort(name, group)
        self.DeclarePeriodicDiscreteUpdateEvent(config.sample_period_s, 0.0, self._sample)

    def _sample(self, context, discrete_state):
        """Sample k (periodic event at ``k T``): one row of :meth:`SensorSteps.run`."""
        taken = context.get_discrete_state(self._taken).value()[0]
        rows = [port.Eval(context)[None, :] for port in self._inputs]
        memory = None if taken == 0 else context.get_discrete_state(self._memory).value()
        held = context.get_discrete_state(self._altitude).value()[0]
        readings, altitude, valid, memory = self.steps.run(*rows, memory=memory, held=held)
        discrete_state.set_value(self._gyro, readings[0, :3])
        discrete_state.set_value(self._accel, readings[0, 3:])
        discrete_state.set_value(self._altitude, altitude)
        discrete_state.set_value(self._valid, valid)
        discrete_state.set_value(self._memory, memory)
        discrete_state.set_value(self._taken, [taken + 1])
