"""Chapter 7's measurement path as one piece of a diagram (sections 7.2.1-7.2.3, 7.4; issue 22
items 2 and 4; docs/decisions.md, Estimation and Flying on estimates).

::

    plant ─x, f─► SensorModel ─► TrackingNotch ─► ImuPacker ─► BluetoothLink ─► ExtendedKalmanFilter ─► x_hat
      │   rotor speeds ─┘   voltages ─┘                    position packet ─────────┘      ▲ u
      └─x─► PositionSensor (─► its own BluetoothLink: onboard wall rangers)

:func:`add_estimation` adds it to a builder. The sensors-fed loop of
:func:`~quad_drake.diagrams.lqr_tracking.build_tracking_diagram` flies on its ``x_hat``; the
open study of :mod:`quad_drake.analysis.estimation` runs it beside a truth-fed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import Demultiplexer, MatrixGain, Multiplexer, ZeroOrderHold

from quad_drake.systems.estimator import ComplementaryFilter, EkfConfig, ExtendedKalmanFilter, ImuPacker
from quad_drake.systems.latency import BluetoothLink
from quad_drake.systems.notch import NotchConfig, TrackingNotch
from quad_drake.systems.position_sensors import Mocap, PositionSensor
from quad_drake.systems.sensors import SensorModel
from quad_drake.vehicle import Vehicle

LINK_OFFSET_S = 2e-4
"""The downlinks sample just after the 20 Hz sensors' update (:class:`~quad_drake.systems.latency.BluetoothSampler`)."""


@dataclass
class Estimation:
    """The systems :func:`add_estimation` added (by name) and the ports it offers: ``x_hat``,
    ``x_filtered``, ``covariance``, ``covariance_diag`` (12), ``innovations``,
    ``innovation_valid``, ``attitude`` (the complementary filter's, when added), ``raw`` and
    ``notched`` (gyro and accelerometer readings, 6) and ``x_true`` (the true state held at the
    EKF's update instants, what ``x_hat`` estimates)."""

    systems: dict
    ports: dict

    def set_initial_state(self, context, x0, guess) -> None:
        """At t = 0 in the root ``context``: the truth hold at ``x0``, the estimators at ``guess``."""
        own = lambda name: self.systems[name].GetMyMutableContextFromRoot(context)  # noqa: E731
        self.systems["x_true_hold"].SetVectorState(own("x_true_hold"), np.asarray(x0, float))
        self.systems["ekf"].set_state(own("ekf"), guess)
        if "complementary" in self.systems:
            self.systems["complementary"].set_state(own("complementary"), np.asarray(guess, float)[6:])


def add_estimation(builder, plant, rotor_speeds, voltages, u, ekf: EkfConfig, position=None, vehicle: Vehicle = None,
                   notch: bool = True, complementary: bool = False) -> Estimation:
    """Add the module doc's chain to ``builder`` for ``plant`` (its ``x`` and ``specific_force``
    outputs): ``rotor_speeds`` (4, for the EM noise), ``voltages`` (4, commanded: the notch's
    frequency) and ``u`` (4, the commands sent: the EKF's prediction) are output ports.
    ``ekf.sensors`` are the onboard sensors, ``position`` the position sensor (default
    :class:`~quad_drake.systems.position_sensors.Mocap`); ``notch`` feeds the estimators the notched
    readings (else the RC-filtered ones); ``complementary`` adds the baseline attitude filter."""
    position = Mocap() if position is None else position
    vehicle = ekf.vehicle if vehicle is None else vehicle
    sensors = ekf.sensors
    add = builder.AddNamedSystem
    x = plant.GetOutputPort("x")
    imu = add("sensors", SensorModel(sensors))
    builder.Connect(x, imu.GetInputPort("x"))
    builder.Connect(plant.GetOutputPort("specific_force"), imu.GetInputPort("specific_force"))
    builder.Connect(rotor_speeds, imu.GetInputPort("rotor_speeds"))
    raw = add("raw", Multiplexer([3, 3]))
    builder.Connect(imu.GetOutputPort("gyro"), raw.get_input_port(0))
    builder.Connect(imu.GetOutputPort("accel"), raw.get_input_port(1))
    notcher = add("notch", TrackingNotch(6, NotchConfig(rate_hz=sensors.sample_rate_hz, vehicle=vehicle)))
    builder.Connect(raw.get_output_port(), notcher.GetInputPort("signal"))
    builder.Connect(voltages, notcher.GetInputPort("voltages"))

    packer = add("packer", ImuPacker(sensors))
    readings = add("readings", Demultiplexer([3, 3]))
    builder.Connect(notcher.GetOutputPort("filtered") if notch else raw.get_output_port(), readings.get_input_port())
    builder.Connect(readings.get_output_port(0), packer.GetInputPort("gyro"))
    builder.Connect(readings.get_output_port(1), packer.GetInputPort("accel"))
    builder.Connect(imu.GetOutputPort("altitude"), packer.GetInputPort("altitude"))
    builder.Connect(imu.GetOutputPort("altitude_valid"), packer.GetInputPort("altitude_valid"))
    downlink = add("downlink", BluetoothLink(9, sample_period_s=sensors.sample_period_s, sample_offset_s=LINK_OFFSET_S))

    sampler = add("position", PositionSensor(position))
    builder.Connect(x, sampler.GetInputPort("x"))
    position_packet = sampler.GetOutputPort("packet")
    systems = {"sensors": imu, "notch": notcher, "downlink": downlink, "position": sampler}
    if not isinstance(position, Mocap):  # onboard rangers share the vehicle's downlink
        link = add("position_link", BluetoothLink(2 * position.size + 1, sample_period_s=sensors.sample_period_s,
                                                  sample_offset_s=LINK_OFFSET_S))  # fmt: skip
        builder.Connect(position_packet, link.get_input_port(0))
        position_packet = link.get_output_port(0)
        systems["position_link"] = link
    builder.Connect(packer.GetOutputPort("packet"), downlink.get_input_port(0))
    estimator = add("ekf", ExtendedKalmanFilter(ekf, position))
    builder.Connect(downlink.get_output_port(0), estimator.GetInputPort("imu_packet"))
    builder.Connect(position_packet, estimator.GetInputPort("position_packet"))
    builder.Connect(u, estimator.GetInputPort("u"))
    systems["ekf"] = estimator
    ports = {name: estimator.GetOutputPort(name)
             for name in ("x_hat", "x_filtered", "covariance", "innovations", "innovation_valid")}
    if complementary:
        baseline = add("complementary", ComplementaryFilter())
        builder.Connect(downlink.get_output_port(0), baseline.GetInputPort("imu_packet"))
        systems["complementary"] = baseline
        ports["attitude"] = baseline.GetOutputPort("attitude")
    truth = add("x_true_hold", ZeroOrderHold(ekf.period_s, 12, ekf.sample_offset_s))
    builder.Connect(x, truth.get_input_port())
    systems["x_true_hold"] = truth
    diagonal = add("covariance_diag", MatrixGain(np.eye(144)[::13]))
    builder.Connect(estimator.GetOutputPort("covariance"), diagonal.get_input_port())
    ports.update(covariance_diag=diagonal.get_output_port(), raw=raw.get_output_port(),
                 notched=notcher.GetOutputPort("filtered"), x_true=truth.get_output_port())
    return Estimation(systems, ports)
