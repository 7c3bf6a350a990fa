"""State estimation on the groundstation (sections 7.2.2-7.2.3, 8.7.2; docs/decisions.md, Estimation).

The vehicle's readings (:class:`~quad_drake.systems.sensors.SensorModel`: gyros, accelerometer,
downward ranger) are stamped by :class:`ImuPacker` and sent down the Bluetooth link
(:class:`~quad_drake.systems.latency.BluetoothLink`, 50 +/- 5 ms); a position sensor
(:mod:`~quad_drake.systems.position_sensors`) adds its own stamped packets. On the ground:

* :class:`ExtendedKalmanFilter`: the full 12-state estimate (eq. 2.12 order) on the control model
  of eq. 2.31, its Jacobians by Drake's AutoDiff through the model's own equations
  (:class:`EkfSteps`). Each measurement is fused at the instant it describes (its stamp), then
  the estimate is predicted through the link's delay to the present with the commands sent
  since (the groundstation knows them).
* :class:`ComplementaryFilter`: the simple baseline, roll and pitch from the gyros blended with
  the accelerometer's gravity direction, yaw integrated.
* :func:`hover_kalman_gain`, :func:`hover_observer`: Drake's ``DiscreteTimeSteadyStateKalmanFilter``
  and ``LuenbergerObserver`` on the hover linearisation (eq. 2.42-2.43 corrected), discretised
  at the sensor rate: the linear filter the EKF becomes at hover.

Under eq. 2.31 (no aerodynamic drag, section 3.1.1) an accelerometer reads ``[0, 0, -u1]`` in
body axes whatever the attitude: it carries no information on the state. The EKF therefore does
not fuse it (its readings are in the packet for the complementary filter, whose level-attitude
reference this makes biased in manoeuvres); roll and pitch are observable through the position
measurements and the model (``x'' = -u1 sin(theta) cos(phi)``, ``y'' = u1 sin(phi)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.framework import LeafSystem
from scipy.linalg import expm

from quad_drake.dynamics.control_model import control_model_derivatives
from quad_drake.dynamics.kinematics import body_rates_zxy, euler_rates_zxy
from quad_drake.dynamics.linear import hover_linearization
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.limits import DIVERGENCE_LIMIT, NOISE, SENSOR_RATE
from quad_drake.systems.position_sensors import NO_STAMP, Mocap, split_packet
from quad_drake.systems.sensors import SensorConfig
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle

IMU_PACKET = ("gyro_p", "gyro_q", "gyro_r", "accel_x", "accel_y", "accel_z", "altitude", "altitude_valid", "stamp")
"""The onboard packet sent down the link: the four :class:`SensorModel` outputs and the stamp."""
HOVER_U = (G, 0.0, 0.0, 0.0)
STATE_GROUPS = {"position": slice(0, 3), "velocity": slice(3, 6), "angles": slice(6, 9), "rates": slice(9, 12)}
"""The state groups errors are reported by (docs/conventions.md order)."""


def group_errors(error) -> dict:
    """``{group: {"rms", "worst"}}``: RMS and worst absolute value of ``error`` (N, 12, an estimate
    minus the truth) per :data:`STATE_GROUPS`."""
    error = np.asarray(error, float)
    return {group: {"rms": float(np.sqrt(np.mean(error[:, cut] ** 2))), "worst": float(np.abs(error[:, cut]).max())}
            for group, cut in STATE_GROUPS.items()}  # fmt: skip

SAME_INSTANT_S = 1e-9
"""Stamps closer than this (s) name one instant: an IMU packet's ``k T`` and a motion-capture
frame's ``k' T'`` are products of different periods and may differ by a rounding."""


class EstimateLostError(RuntimeError):
    """The estimate (or its covariance) became non-finite, or left every physical range
    (:data:`~quad_drake.limits.DIVERGENCE_LIMIT`): a flight on it has lost its feedback."""


class ImuPacker(WithoutContinuousState, LeafSystem):
    """Stamps the :class:`SensorModel` readings for the downlink (the PIC's sample counter).

    Inputs ``gyro`` (3), ``accel`` (3), ``altitude`` (1), ``altitude_valid`` (1); output ``packet``
    (9, :data:`IMU_PACKET`). The stamp is the instant ``k T`` of the sample the readings describe:
    the sensors' outputs change only at their events ``k T``, so at time t they hold sample
    ``floor(t / T)``.
    """

    def __init__(self, sensors: SensorConfig = SensorConfig()):
        super().__init__()
        self.period_s = sensors.sample_period_s
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in
                        (("gyro", 3), ("accel", 3), ("altitude", 1), ("altitude_valid", 1))]  # fmt: skip
        self.DeclareVectorOutputPort("packet", len(IMU_PACKET), self._calc_packet)

    def _calc_packet(self, context, output):
        stamp = math.floor(context.get_time() / self.period_s + 1e-9) * self.period_s
        output.SetFromVector(np.concatenate([port.Eval(context) for port in self._inputs] + [[stamp]]))


def rk4_step(x, u, dt):
    """One fourth-order Runge-Kutta step of eq. 2.31 (no wind: the estimated velocity is the
    ground velocity) over ``dt`` with ``u`` held. Floats or AutoDiff scalars."""
    x = np.asarray(x)
    f = lambda s: np.array(control_model_derivatives(s, u, (0.0, 0.0, 0.0)))  # noqa: E731
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def value_and_jacobian(function, x):
    """``(function(x), d function / dx)`` by Drake's forward AutoDiff."""
    y = np.array(function(InitializeAutoDiff(np.asarray(x, float)).ravel()), dtype=object)
    return ExtractValue(y).ravel(), ExtractGradient(y).reshape(len(y), len(x))


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of :class:`ExtendedKalmanFilter` (docs/decisions.md, Estimation). Noise densities
    are continuous-time; measurement stds are per sample."""

    sensors: SensorConfig = field(default_factory=SensorConfig)
    """The onboard sensors the packets come from (rate, ground level, ranger tilt compensation)."""
    rate_hz: float = 20.0
    """Filter update rate (Hz): the instrumentation's 20 Hz (section 7.2.1)."""
    sample_offset_s: float = 0.056
    """Update instants ``k T + offset`` (s): just after the link's latest delivery (50 + 5 ms) of
    the sample taken at ``k T``, so each update finds exactly one new packet."""
    command_period_s: float = 0.05
    """The controller's period (s): a command read at t took effect at ``floor(t / T_c) T_c``."""
    acceleration_noise: float = 0.2
    """Process noise on each translational acceleration ((m/s^2)/sqrt(Hz)): wind gusts and the
    full model's departures from eq. 2.31 (docs/decisions.md: 0.1-0.5 compared)."""
    angular_noise: float = 1.0
    """Process noise on each Euler-angle acceleration ((rad/s^2)/sqrt(Hz))."""
    gyro_std: float = 0.01
    """Gyro std per sample (rad/s): 0.28 deg/s noise, EM residue, the RC filter's lag."""
    altitude_std: float = 0.006
    """Ranger std (m): +/- 1 cm uniform (0.58 cm std) and the 12-bit step."""
    initial_std: tuple[float, ...] = (0.1,) * 3 + (0.1,) * 3 + (0.05,) * 3 + (0.05,) * 3
    """Initial std of each state (SI)."""
    vehicle: Vehicle = DRAGANFLYER_V

    def __post_init__(self):
        SENSOR_RATE.require(self.rate_hz, "EkfConfig.rate_hz")
        for name in ("sample_offset_s", "command_period_s", "acceleration_noise", "angular_noise",
                     "gyro_std", "altitude_std"):  # fmt: skip
            NOISE.require(getattr(self, name), f"EkfConfig.{name}")
        if not self.sample_offset_s < self.period_s * 2:
            raise ValueError(f"EkfConfig.sample_offset_s must be < two periods, got {self.sample_offset_s!r}")
        if len(self.initial_std) != 12 or min(self.initial_std) <= 0:
            raise ValueError("EkfConfig.initial_std must be 12 numbers > 0")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def process_noise_density(self) -> np.ndarray:
        """Diagonal of the continuous process noise Q_c (12): on velocities and Euler rates."""
        a, w = self.acceleration_noise**2, self.angular_noise**2
        return np.array([0.0] * 3 + [a] * 3 + [0.0] * 3 + [w] * 3)


class EkfSteps:
    """The EKF's arithmetic, free of Drake systems: prediction through eq. 2.31 and updates by
    the measurement models, with Jacobians by AutoDiff. ``position`` is the position sensor's data
    (:class:`~quad_drake.systems.position_sensors.Mocap` or ``WallRangers``)."""

    def __init__(self, config: EkfConfig, position):
        self.config, self.position = config, position
        c = config.sensors
        self._ground, self._compensate = c.ground_z, c.tilt_compensation
        self.imu_std = np.array([config.gyro_std] * 3 + [config.altitude_std])

    def predict(self, x, P, u, dt):
        """State and covariance after ``dt`` with ``u`` held: ``P = F P F' + Q_c dt``."""
        x, F = value_and_jacobian(lambda s: rk4_step(s, u, dt), x)
        return x, F @ P @ F.T + np.diag(self.config.process_noise_density * dt)

    def imu_model(self, x):
        """Gyros (body rates, eq. 2.27-2.29) and the downward ranger (slant range, section 7.2.1)."""
        p, q, r = body_rates_zxy(x[6], x[8], x[9], x[10], x[11])
        cos = math.cos if isinstance(x[6], float) else np.cos
        cos_tilt = cos(x[7]) * cos(x[6])  # the (3, 3) entry of R_zxy, as the ranger model's
        height = self._ground - x[2]
        return [p, q, r, height if self._compensate else height / cos_tilt]

    def update(self, x, P, blocks):
        """One joint update by ``blocks``: ``(model, reading, valid, std, angle_channels)`` each.
        Returns ``(x, P, innovations, gain)``; invalid channels are left out (innovation 0) and the
        gain's columns follow the valid channels in block order."""
        rows, readings, stds, wrap, innovations = [], [], [], [], []
        for model, reading, valid, std, angles in blocks:
            h, H = value_and_jacobian(model, x)
            innovation = np.asarray(reading, float) - h
            for i in angles:
                innovation[i] = math.remainder(innovation[i], 2 * math.pi)
            innovations.append(np.where(valid, innovation, 0.0))
            rows.append(H[valid]), readings.append(innovation[valid]), stds.append(np.asarray(std)[valid])
        H, y, R = np.vstack(rows), np.concatenate(readings), np.diag(np.concatenate(stds) ** 2)
        if not len(y):
            return x, P, np.concatenate(innovations), np.zeros((12, 0))
        K = np.linalg.solve(H @ P @ H.T + R, H @ P).T
        I_KH = np.eye(12) - K @ H
        return x + K @ y, I_KH @ P @ I_KH.T + K @ R @ K.T, np.concatenate(innovations), K

    def imu_block(self, packet):
        """The update block of an IMU packet (gyros always, the ranger when valid)."""
        valid = np.array([True] * 3 + [packet[7] > 0.5])
        return self.imu_model, np.r_[packet[0:3], packet[6]], valid, self.imu_std, ()

    def position_block(self, reading, valid):
        p = self.position
        return p.measure, reading, valid, p.std, p.angle_channels


class ExtendedKalmanFilter(WithoutContinuousState, LeafSystem):
    """Extended Kalman filter on eq. 2.31 at the groundstation (module doc).

    Inputs: ``imu_packet`` (9, :data:`IMU_PACKET`, from the downlink), ``position_packet``
    (``2 m + 1``, from a :class:`~quad_drake.systems.position_sensors.PositionSensor`, possibly
    through its own link) and ``u`` (4, the commands sent). Outputs (state, changing only at the
    updates ``k T + offset``): ``x_hat`` (12, the estimate predicted to the update instant, for a
    controller), ``x_filtered`` (12, at the newest fused stamp), ``covariance`` (144, its P row by
    row), ``innovations`` (4 + m: gyro p, q, r, ranger, then the position channels; 0 where not
    fused) and ``innovation_valid`` (4 + m, 1.0 where fused this update).

    At each update: the command is recorded; a new position packet is buffered; if the IMU packet
    is new, every buffered position packet stamped before it is fused in stamp order (predict to
    its stamp, update), then the IMU packet at its stamp, jointly with a position of that
    instant (a synchronised motion capture's); finally the estimate is predicted from
    the newest stamp to now (no covariance) with the recorded commands. A position packet older
    than the newest fused stamp is dropped.
    """

    POSITION_SLOTS = 4
    COMMAND_SLOTS = 8

    def __init__(self, config: EkfConfig, position):
        super().__init__()
        self.config, self.position = config, position
        self.steps = EkfSteps(config, position)
        m = position.size
        self._m = m
        self.innovation_size = 4 + m
        self._imu = self.DeclareVectorInputPort("imu_packet", len(IMU_PACKET))
        self._position = self.DeclareVectorInputPort("position_packet", 2 * m + 1)
        self._u = self.DeclareVectorInputPort("u", 4)
        self._x_hat = self.DeclareDiscreteState(12)
        self._x_filtered = self.DeclareDiscreteState(12)
        self._P = self.DeclareDiscreteState(np.diag(np.asarray(config.initial_std) ** 2).ravel())
        self._innovations = self.DeclareDiscreteState(self.innovation_size)
        self._innovation_valid = self.DeclareDiscreteState(self.innovation_size)
        # Filter time, newest IMU and position stamps: the estimate stands for t = 0 (set_state),
        # so an IMU packet counts from stamp T on (the link's packet before any sample reads 0).
        self._clock = self.DeclareDiscreteState([0.0, 0.0, NO_STAMP])
        empty = np.r_[np.zeros(2 * m), NO_STAMP]
        self._positions = self.DeclareDiscreteState(np.tile(empty, self.POSITION_SLOTS))
        self._commands = self.DeclareDiscreteState(np.tile(np.r_[-1e9, HOVER_U], self.COMMAND_SLOTS))
        for name, group in (("x_hat", self._x_hat), ("x_filtered", self._x_filtered), ("covariance", self._P),
                            ("innovations", self._innovations), ("innovation_valid", self._innovation_valid)):
            self.DeclareStateOutputPort(name, group)
        self.DeclarePeriodicDiscreteUpdateEvent(config.period_s, config.sample_offset_s, self._update)

    def set_state(self, context, x0, P0=None, u0=HOVER_U) -> None:
        """Start from estimate ``x0`` (12) with covariance ``P0`` (default: the configured initial
        std) at t = 0, the commands so far ``u0`` (in this system's ``context``)."""
        x0 = np.asarray(x0, float)
        P0 = np.diag(np.asarray(self.config.initial_std) ** 2) if P0 is None else np.asarray(P0, float)
        context.SetDiscreteState(self._x_hat, x0)
        context.SetDiscreteState(self._x_filtered, x0)
        context.SetDiscreteState(self._P, P0.ravel())
        context.SetDiscreteState(self._commands, np.tile(np.r_[-1e9, u0], self.COMMAND_SLOTS))

    def _update(self, context, discrete_state):
        get = lambda group: context.get_discrete_state(group).value().copy()  # noqa: E731
        t = context.get_time()
        t_filter, last_imu, last_position = get(self._clock)
        x, P = get(self._x_filtered), get(self._P).reshape(12, 12)
        c = self.config
        commands = get(self._commands).reshape(self.COMMAND_SLOTS, 5)
        command_time = math.floor(t / c.command_period_s + 1e-9) * c.command_period_s
        commands = np.vstack([np.r_[command_time, self._u.Eval(context)], commands[:-1]])
        size = 2 * self._m + 1
        positions = get(self._positions).reshape(self.POSITION_SLOTS, size)
        packet = self._position.Eval(context)
        if packet[-1] > last_position:
            last_position = packet[-1]
            if packet[self._m : 2 * self._m].any():
                positions = np.vstack([packet, positions[:-1]])
        imu = self._imu.Eval(context)
        innovations, fused = np.zeros(self.innovation_size), np.zeros(self.innovation_size)
        if imu[-1] > last_imu and imu[-1] >= t_filter:
            last_imu = stamp_imu = imu[-1]
            due = [i for i in np.argsort(positions[:, -1]) if t_filter <= positions[i, -1] <= stamp_imu + SAME_INSTANT_S]
            together = None  # a position of the IMU packet's own instant joins its update
            for i in due:
                reading, valid, stamp = split_packet(positions[i], self._m)
                if abs(stamp - stamp_imu) <= SAME_INSTANT_S:  # stamps of two clocks (k T, k T')
                    together = self.steps.position_block(reading, valid)
                    continue
                x, P = self._predict(x, P, t_filter, stamp, commands)
                t_filter = stamp
                x, P, innovation, _ = self.steps.update(x, P, [self.steps.position_block(reading, valid)])
                innovations[4:], fused[4:] = innovation, valid
            x, P = self._predict(x, P, t_filter, stamp_imu, commands)
            t_filter = stamp_imu
            block = self.steps.imu_block(imu)
            blocks = [block] if together is None else [block, together]
            x, P, innovation, _ = self.steps.update(x, P, blocks)
            innovations[:4], fused[:4] = innovation[:4], block[2]
            if together is not None:
                innovations[4:], fused[4:] = innovation[4:], together[2]
        positions[positions[:, -1] <= t_filter, -1] = NO_STAMP  # fused or too old
        discrete_state.set_value(self._x_filtered, x)
        discrete_state.set_value(self._P, P.ravel())
        x_hat = self._predict(x, None, t_filter, t, commands)[0]
        if not (np.all(np.isfinite(x_hat)) and np.all(np.isfinite(P)) and np.abs(x_hat).max() <= DIVERGENCE_LIMIT):
            raise EstimateLostError(f"the estimate was lost at t = {t:.3f} s: non-finite or beyond "
                                    f"{DIVERGENCE_LIMIT:g} (m, m/s, rad)")
        discrete_state.set_value(self._x_hat, x_hat)
        discrete_state.set_value(self._innovations, innovations)
        discrete_state.set_value(self._innovation_valid, fused)
        discrete_state.set_value(self._clock, [t_filter, last_imu, last_position])
        discrete_state.set_value(self._positions, positions.ravel())
        discrete_state.set_value(self._commands, commands.ravel())

    def _predict(self, x, P, t_from, t_to, commands):
        """Predict from ``t_from`` to ``t_to`` with the recorded ``commands`` (rows ``[t, u]``, newest
        first), each held from its time to the next; the covariance too unless ``P`` is None."""
        times = sorted({t_from, t_to, *(s for s in commands[:, 0] if t_from < s < t_to)})
        for a, b in zip(times, times[1:]):
            held = commands[commands[:, 0] <= a + 1e-9]
            u = (held[0] if len(held) else commands[-1])[1:]
            if P is None:
                x = rk4_step(x, u, b - a)
            else:
                x, P = self.steps.predict(x, P, u, b - a)
        return x, P


def hover_model(config: EkfConfig, position: Mocap):
    """The hover linearisation (Drake's AutoDiff, :func:`~quad_drake.dynamics.linear.hover_linearization`)
    discretised exactly at the filter period, with the measurement matrix of gyros, ranger and
    motion capture at hover written out: ``(F, G, C, W, V)`` of ``x[n+1] = F x + G u + w``,
    ``y = C x + v``."""
    lin = hover_linearization(config.vehicle)
    T = config.period_s
    n = 12
    block = expm(np.block([[lin.A, lin.B], [np.zeros((4, n + 4))]]) * T)
    F, Gd = block[:n, :n], block[:n, n:]
    C = np.zeros((4 + position.size, n))
    C[[0, 1, 2], [9, 10, 11]] = 1.0  # gyros read the Euler rates at level attitude
    C[3, 2] = -1.0  # the ranger reads the height -z
    C[[4, 5, 6, 7], [0, 1, 2, 8]] = 1.0  # motion capture: x, y, z, psi
    W = np.diag(config.process_noise_density * T)
    V = np.diag(np.r_[[config.gyro_std] * 3, config.altitude_std, position.std] ** 2)
    return F, Gd, C, W, V


def hover_kalman_gain(config: EkfConfig, position: Mocap):
    """Drake's ``DiscreteTimeSteadyStateKalmanFilter`` on :func:`hover_model`: the predictor gain
    L of ``x[n+1] = F x + G u + L (y - C x)`` (so the filter gain is ``F^-1 L``)."""
    from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter

    F, _, C, W, V = hover_model(config, position)
    return DiscreteTimeSteadyStateKalmanFilter(F, C, W, V)


def hover_observer(config: EkfConfig, position: Mocap):
    """Drake's ``LuenbergerObserver`` with :func:`hover_kalman_gain` on the discretised hover model:
    inputs ``observed_system_input`` (4, ``u - u_hover``) and ``observed_system_output``
    (``y - y_hover``, the rows of C), output ``estimated_state`` (deviation from hover at the
    origin), updated every filter period."""
    from pydrake.systems.estimators import LuenbergerObserver
    from pydrake.systems.primitives import LinearSystem

    F, Gd, C, _, _ = hover_model(config, position)
    plant = LinearSystem(F, Gd, C, np.zeros((len(C), 4)), config.period_s)
    return LuenbergerObserver(plant, plant.CreateDefaultContext(), hover_kalman_gain(config, position))


@dataclass(frozen=True)
class ComplementaryConfig:
    """The complementary attitude filter's numbers."""

    time_constant_s: float = 1.0
    """Crossover (s): gyros above 1/(2 pi tau) = 0.16 Hz, the accelerometer's tilt below."""
    rate_hz: float = 20.0
    sample_offset_s: float = 0.056

    def __post_init__(self):
        NOISE.require(self.time_constant_s, "ComplementaryConfig.time_constant_s")
        SENSOR_RATE.require(self.rate_hz, "ComplementaryConfig.rate_hz")
        NOISE.require(self.sample_offset_s, "ComplementaryConfig.sample_offset_s")


class ComplementaryFilter(WithoutContinuousState, LeafSystem):
    """Attitude from the IMU packets alone: the classic complementary filter (8.7.2's "attitude
    determination from onboard sensors through a suitable filter", simplest form).

    Roll and pitch: the Euler rates from the gyros (inverse of eq. 2.29) integrated, blended with
    the tilt of the measured specific force (``phi = atan2(-f_y, -f_z)``,
    ``theta = atan2(f_x, sqrt(f_y^2 + f_z^2))``) by ``alpha = tau / (tau + dt)``; yaw integrated.
    Input ``imu_packet`` (9); output ``attitude`` (6: angles and Euler rates, eq. 2.12 order),
    extrapolated from the packet's stamp to now with its rates.
    """

    def __init__(self, config: ComplementaryConfig = ComplementaryConfig()):
        super().__init__()
        self.config = config
        self._imu = self.DeclareVectorInputPort("imu_packet", len(IMU_PACKET))
        self._attitude = self.DeclareDiscreteState(6)
        self._filter = self.DeclareDiscreteState(7)  # angles and rates at the stamp, the stamp (t = 0 at start)
        self.DeclareStateOutputPort("attitude", self._attitude)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, config.sample_offset_s, self._update)

    def set_state(self, context, attitude0) -> None:
        """Start from angles and rates ``attitude0`` (6)."""
        context.SetDiscreteState(self._attitude, np.asarray(attitude0, float))
        context.SetDiscreteState(self._filter, np.r_[attitude0, 0.0])

    def _update(self, context, discrete_state):
        imu = self._imu.Eval(context)
        memory = context.get_discrete_state(self._filter).value().copy()
        angles, stamp = memory[:3], memory[6]
        if imu[-1] > stamp:
            f = imu[3:6]
            tilt = np.array([math.atan2(-f[1], -f[2]), math.atan2(f[0], math.hypot(f[1], f[2]))])
            rates = np.array(euler_rates_zxy(angles[0], angles[2], *imu[0:3]))
            dt = imu[-1] - stamp
            alpha = self.config.time_constant_s / (self.config.time_constant_s + dt)
            angles = angles + rates * dt
            angles[:2] = alpha * angles[:2] + (1 - alpha) * tilt
            memory = np.r_[angles, rates, imu[-1]]
            discrete_state.set_value(self._filter, memory)
        ahead = context.get_time() - memory[6]
        discrete_state.set_value(self._attitude, np.r_[memory[:3] + memory[3:6] * ahead, memory[3:6]])
