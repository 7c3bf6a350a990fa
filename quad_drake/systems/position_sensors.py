"""Position sensing for chapter 7 (sections 7.1, 7.4, 8.7.2; docs/decisions.md, Position sensing).

The Cranfield set-up measures no horizontal position (section 7.2.1); section 7.4 names two ways
to get it, both here as sampled Drake systems with a stated rate, noise, latency and dropout:

* :class:`Mocap`: an indoor motion-capture system of the kind of Valenti et al. (2006), the MIT
  RAVEN testbed's Vicon cameras on the ground: position and heading, delivered at the EKF's
  20 Hz in sync with the onboard sampling, 1 mm, 1 % of samples lost to occlusion (defaults
  sourced in docs/decisions.md).
* :class:`WallRangers`: side-mounted ultrasonic rangers measuring the distance to the walls of a
  room of known geometry (after Park et al. 2005), each the downward ranger of
  :class:`~quad_drake.systems.sensors.SensorConfig` turned sideways: 3 cm-5 m, +/-1 cm, 45 deg
  incidence limit, 20 Hz, 12 bits.

Each sensor is data (its numbers and its measurement model ``measure(x)``, which works on floats
and Drake AutoDiff scalars so an estimator can linearise it) and :class:`PositionSensor` is the
Drake Diagram that samples it: a :class:`PositionSampler` fed by Drake ``RandomSource``s
(every random draw lives in the Context). Its one output ``packet`` is
``[reading (m), valid (m, 1.0 or 0.0), stamp (s)]``: a dropped or out-of-range channel has
``valid = 0`` and reading 0; ``stamp`` is the instant the reading describes (-1 before any).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from quad_drake.dynamics.kinematics import dcm_zxy
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.limits import DROPOUT, NOISE, SENSOR_RATE
from quad_drake.systems.noise import noise_source
from quad_drake.systems.sensors import SensorConfig, quantise

NO_STAMP = -1.0
"""The stamp of a packet slot that holds no sample yet."""


def latency_steps(name: str, latency_s: float, period_s: float) -> int:
    """``latency_s`` as a whole number of sample periods; ValueError naming ``name`` otherwise."""
    NOISE.require(latency_s, name)
    steps = round(latency_s / period_s)
    if abs(steps * period_s - latency_s) > 1e-9:
        raise ValueError(f"{name} = {latency_s} s is not a whole number of sample periods ({period_s} s)")
    return steps


@dataclass(frozen=True)
class Room:
    """An empty axis-aligned room (earth axes, z down, m): ``low`` and ``high`` corners. The floor
    is at ``high[2]`` (z down), the ceiling at ``low[2]``."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def __post_init__(self):
        low, high = np.asarray(self.low, float), np.asarray(self.high, float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(np.isfinite([*low, *high])):
            raise ValueError(f"Room low and high must be 3 finite numbers each, got {self.low!r}, {self.high!r}")
        if not np.all(low < high):
            raise ValueError(f"Room low {tuple(low)} must be below high {tuple(high)} on every axis")

    def contains(self, point) -> bool:
        """Whether ``point`` (3, m) lies inside the room (walls included)."""
        p = np.asarray(point, float)[:3]
        return bool(np.all(np.asarray(self.low) <= p) and np.all(p <= np.asarray(self.high)))

    def require_contains(self, point, name: str) -> None:
        """Raise a one-line ValueError naming ``name`` unless the room contains ``point``."""
        if not self.contains(point):
            raise ValueError(f"the room {self.low}-{self.high} does not contain the {name} {tuple(map(float, point[:3]))}")

    def ray(self, origin, direction):
        """Distance (m) from ``origin`` along the unit ``direction`` to the first wall, and the cosine
        of the angle between the ray and that wall's normal. Floats or AutoDiff scalars; the wall
        is chosen on the values."""
        best = None
        for axis in range(3):
            d = direction[axis]
            if abs(_value(d)) < 1e-12:
                continue
            ahead = _value(d) > 0
            distance = ((self.high if ahead else self.low)[axis] - origin[axis]) / d
            if best is None or _value(distance) < _value(best[0]):
                best = (distance, d if ahead else -d)
        return best


DEFAULT_ROOM = Room((-2.0, -4.0, -6.0), (8.0, 4.0, 2.0))
"""The room of a wall-ranger flight, while missions declare none (docs/decisions.md, Flying on
estimates): 10 m by 8 m, its ceiling 6 m above the origin and its floor 2 m below; it holds the
starts and goals of missions i-*, ii-* and iv."""


def _value(a) -> float:
    """The float value of a float or a Drake AutoDiff scalar."""
    return float(a) if isinstance(a, (float, int)) else a.value()


@dataclass(frozen=True)
class Mocap:
    """Motion capture on the ground (section 7.1, Valenti et al. 2006): measures position and
    heading ``[x, y, z, psi]`` of the vehicle. Defaults and their sources: docs/decisions.md."""

    rate_hz: float = 20.0
    """Frames delivered to the groundstation (Hz): the RAVEN testbed's Vicon MX ran at 100 Hz,
    synchronised here to the instrumentation's 20 Hz clock, the EKF's update rate, which fuses
    one position per update (docs/decisions.md, Position sensing)."""
    position_std_m: float = 0.001
    """Position noise std per axis (m): millimetre level (Vicon quotes sub-millimetre)."""
    yaw_std_rad: float = math.radians(0.5)
    """Heading noise std (rad)."""
    latency_s: float = 0.0
    """Frame to estimator (s), a whole number of frames: a Vicon's ~10 ms is inside the 56 ms the
    EKF waits for the same instant's IMU packet, so it is there when the EKF fuses it."""
    dropout_probability: float = 0.01
    """Probability that a frame is lost (occlusion), whole frames, independent."""

    names = ("x", "y", "z", "psi")
    angle_channels = (3,)
    """Channels that are angles (an estimator wraps their innovations)."""

    def __post_init__(self):
        SENSOR_RATE.require(self.rate_hz, "Mocap.rate_hz")
        NOISE.require(self.position_std_m, "Mocap.position_std_m")
        NOISE.require(self.yaw_std_rad, "Mocap.yaw_std_rad")
        DROPOUT.require(self.dropout_probability, "Mocap.dropout_probability")
        latency_steps("Mocap.latency_s", self.latency_s, self.period_s)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def size(self) -> int:
        return 4

    @property
    def std(self) -> np.ndarray:
        """Noise std of each channel (for an estimator's R)."""
        return np.array([self.position_std_m] * 3 + [self.yaw_std_rad])

    def measure(self, x):
        """Noise-free reading of state ``x`` (12; floats or AutoDiff)."""
        return [x[0], x[1], x[2], x[8]]

    def sample(self, x, noise, dropout):
        """One frame: reading and validity from ``x``, standard normals ``noise`` (4) and one
        uniform ``dropout`` draw in [0, 1)."""
        reading = np.asarray(self.measure(x), float) + self.std * noise
        valid = np.full(4, float(dropout[0] >= self.dropout_probability))
        return reading * valid, valid


@dataclass(frozen=True)
class Ranger:
    """One side-mounted ultrasonic ranger: where it sits and where it looks (body axes)."""

    name: str
    mount: tuple[float, float, float]
    """Position on the airframe (m, body axes from the centre of mass)."""
    direction: tuple[float, float, float]
    """Unit vector it looks along (body axes)."""


SIDE_RANGERS = (
    Ranger("front", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    Ranger("back", (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),
    Ranger("right_fore", (0.15, 0.0, 0.0), (0.0, 1.0, 0.0)),
    Ranger("right_aft", (-0.15, 0.0, 0.0), (0.0, 1.0, 0.0)),
    Ranger("left", (0.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
)
"""The default layout: one ranger per side, two 0.3 m apart on the right so that the difference
of their ranges measures the heading (a single ranger per wall cannot: its range is even in the
yaw angle)."""


@dataclass(frozen=True)
class WallRangers:
    """Side-mounted ultrasonic rangers to the walls of a known ``room`` (section 7.4, Park et al.
    2005). Range, accuracy, incidence limit, rate and A/D come from ``sensors``, the downward
    ranger's numbers (section 7.2.1); a reading is the slant range along the ranger's axis."""

    room: Room
    rangers: tuple[Ranger, ...] = SIDE_RANGERS
    sensors: SensorConfig = field(default_factory=SensorConfig)
    dropout_probability: float = 0.0
    """Probability that an echo is missed, per ranger and sample (the thesis reports none; the
    range and incidence limits are the dropouts that matter)."""
    latency_s: float = 0.0
    """Reading to output (s): none beyond the sample, like :class:`SensorModel`'s ranger."""

    angle_channels = ()

    def __post_init__(self):
        SENSOR_RATE.require(self.sensors.sample_rate_hz, "WallRangers.sensors.sample_rate_hz")
        DROPOUT.require(self.dropout_probability, "WallRangers.dropout_probability")
        latency_steps("WallRangers.latency_s", self.latency_s, self.period_s)
        if not self.rangers:
            raise ValueError("WallRangers.rangers must name at least one ranger")
        for r in self.rangers:
            if abs(np.linalg.norm(r.direction) - 1.0) > 1e-9:
                raise ValueError(f"WallRangers ranger {r.name!r} direction must be a unit vector, got {r.direction}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.rangers)

    @property
    def rate_hz(self) -> float:
        return self.sensors.sample_rate_hz

    @property
    def period_s(self) -> float:
        return self.sensors.sample_period_s

    @property
    def size(self) -> int:
        return len(self.rangers)

    @property
    def std(self) -> np.ndarray:
        """Error std per ranger: uniform +/- accuracy and the 12-bit step, both as std (m)."""
        c = self.sensors
        step = c.altitude_max / 2**c.adc_bits
        return np.full(self.size, math.sqrt(c.altitude_accuracy**2 / 3 + step**2 / 12))

    def rays(self, x):
        """``(range, cos incidence)`` of each ranger from state ``x`` (floats or AutoDiff)."""
        R = dcm_zxy(x[6], x[7], x[8])  # earth to body; body vectors map to earth by R.T
        position = np.array([x[0], x[1], x[2]])
        out = []
        for r in self.rangers:
            origin = position + R.T @ np.asarray(r.mount)
            out.append(self.room.ray(origin, R.T @ np.asarray(r.direction)))
        return out

    def measure(self, x):
        """Noise-free slant ranges (m) of state ``x`` (12; floats or AutoDiff)."""
        return [distance for distance, _ in self.rays(x)]

    def sample(self, x, noise, dropout):
        """One sample: readings and validity from ``x``, uniform draws ``noise`` (one per ranger,
        the +/- accuracy error) and ``dropout`` (one per ranger, missed echoes)."""
        c = self.sensors
        distance, cosine = (np.array(v, float) for v in zip(*self.rays(np.asarray(x, float))))
        valid = ((cosine >= math.cos(c.altitude_max_tilt) - 1e-12) & (c.altitude_min <= distance)
                 & (distance <= c.altitude_max) & (np.asarray(dropout) >= self.dropout_probability))  # fmt: skip
        reading = quantise(distance + (2.0 * np.asarray(noise) - 1.0) * c.altitude_accuracy, 0.0, c.altitude_max, c.adc_bits)
        return np.where(valid, reading, 0.0), valid.astype(float)


class PositionSampler(WithoutContinuousState, LeafSystem):
    """Samples a position ``sensor`` (:class:`Mocap` or :class:`WallRangers`) at its rate.

    Inputs ``x`` (12, true state), ``noise`` (size: the sensor's draws) and ``dropout`` (1 for
    motion capture, size for rangers: uniform draws). Output ``packet`` (2 size + 1, see the module
    doc). Sample k is taken by a periodic event at ``k T`` and shows in ``packet`` from the event
    at ``k T + latency`` on (a first-in first-out buffer of packets in discrete state).
    """

    def __init__(self, sensor):
        super().__init__()
        self.sensor = sensor
        self.steps = latency_steps("latency_s", sensor.latency_s, sensor.period_s)
        m = sensor.size
        self.packet_size = 2 * m + 1
        self._x = self.DeclareVectorInputPort("x", 12)
        self._noise = self.DeclareVectorInputPort("noise", m)
        self._dropout = self.DeclareVectorInputPort("dropout", dropout_size(sensor))
        empty = np.concatenate([np.zeros(2 * m), [NO_STAMP]])
        self._buffer = self.DeclareDiscreteState(np.tile(empty, self.steps + 1))  # newest first
        self.DeclareVectorOutputPort("packet", self.packet_size, self._calc_packet,
                                     prerequisites_of_calc={self.xd_ticket()})  # fmt: skip
        self.DeclarePeriodicDiscreteUpdateEvent(sensor.period_s, 0.0, self._sample)

    def _sample(self, context, discrete_state):
        reading, valid = self.sensor.sample(self._x.Eval(context), self._noise.Eval(context), self._dropout.Eval(context))
        stamp = round(context.get_time() / self.sensor.period_s) * self.sensor.period_s
        buffer = context.get_discrete_state(self._buffer).value()
        packet = np.concatenate([reading, valid, [stamp]])
        discrete_state.set_value(self._buffer, np.concatenate([packet, buffer[: -self.packet_size]]))

    def _calc_packet(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._buffer).value()[-self.packet_size:])


def dropout_size(sensor) -> int:
    """Uniform dropout draws per sample: one per frame for motion capture, one per ranger."""
    return 1 if isinstance(sensor, Mocap) else sensor.size


def split_packet(packet, size: int):
    """``(reading, valid, stamp)`` of a position ``packet`` of a sensor with ``size`` channels."""
    packet = np.asarray(packet)
    return packet[:size], packet[size : 2 * size] > 0.5, float(packet[2 * size])


class PositionSensor(Diagram):
    """A position ``sensor`` sampled with its noise and dropouts (Drake ``RandomSource``s, drawn
    from the Context: ``SetRandomContext``): input ``x`` (12), output ``packet``. ``sensor`` is the
    data (its ``measure``, ``std``, ``size``, ``names`` serve an estimator)."""

    def __init__(self, sensor):
        super().__init__()
        self.sensor = sensor
        builder = DiagramBuilder()
        sampler = builder.AddNamedSystem("sampler", PositionSampler(sensor))
        mocap = isinstance(sensor, Mocap)
        kind = RandomDistribution.kGaussian if mocap else RandomDistribution.kUniform
        noise = builder.AddNamedSystem("noise", noise_source(kind, sensor.size, sensor.period_s))
        dropout = builder.AddNamedSystem("dropout", noise_source(RandomDistribution.kUniform, dropout_size(sensor),
                                                                 sensor.period_s))
        builder.Connect(noise.get_output_port(0), sampler.GetInputPort("noise"))
        builder.Connect(dropout.get_output_port(0), sampler.GetInputPort("dropout"))
        builder.ExportInput(sampler.GetInputPort("x"), "x")
        builder.ExportOutput(sampler.GetOutputPort("packet"), "packet")
        builder.BuildInto(self)
        self.set_name("mocap" if mocap else "wall_rangers")
