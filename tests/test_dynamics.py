"""Plants, mixer and linearisation, each checked by a route independent of the code under test."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from quad_drake.dynamics import ControlModel, FullModel, Mixer, hover_linearization, linearize
from quad_drake.dynamics.full_model import control_state_from_full, full_state_from_control
from quad_drake.dynamics.kinematics import dcm_xyz, dcm_zxy
from quad_drake.vehicle import DRAGANFLYER_V, G, XPRO


def hand_derived_hover_ab(u1=G):
    """A, B of eq. 2.42–2.43 derived by hand (corrected, docs/conventions.md: columns, u1 = g)."""
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[6:9, 9:12] = np.eye(3)
    A[3, 7] = -u1  # xdd = -u1 sin(theta) cos(phi)
    A[4, 6] = u1  # ydd = u1 sin(phi)
    B = np.zeros((12, 4))
    B[5, 0] = -1.0  # zdd = g - u1 cos cos
    B[9:12, 1:4] = np.eye(3)
    return A, B


def test_drake_linearize_at_hover_equals_hand_derived_ab():
    plant = ControlModel()
    context = plant.CreateDefaultContext()
    plant.GetInputPort("u").FixValue(context, [G, 0, 0, 0])
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))
    lin = Linearize(plant, context, input_port_index=plant.GetInputPort("u").get_index(),
                    output_port_index=plant.GetOutputPort("x").get_index())
    A, B = hand_derived_hover_ab()
    np.testing.assert_allclose(lin.A(), A, atol=1e-12)
    np.testing.assert_allclose(lin.B(), B, atol=1e-12)
    helper = hover_linearization()
    np.testing.assert_allclose(helper.A, A, atol=1e-12)
    assert helper.C[3, 8] == 1.0 and helper.C.shape == (4, 12)  # C selects psi (eq. 2.41 corrected)
    assert helper.statespace.nstates == 12


def test_controllability_rank_12_with_thrust_and_8_in_free_fall():
    assert hover_linearization(u1=G).controllability_rank == 12
    assert hover_linearization(u1=0.5).controllability_rank == 12
    assert hover_linearization(u1=0.0).controllability_rank == 8
    np.testing.assert_allclose(hover_linearization().eigenvalues, np.zeros(12), atol=1e-12)


def test_linearization_off_hover_matches_finite_differences():
    x0 = np.zeros(12)
    x0[6], x0[7] = 0.3, -0.4
    u0 = np.array([8.0, 0.1, -0.2, 0.05])
    lin = linearize(x0, u0)
    plant = ControlModel()
    context = plant.CreateDefaultContext()
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))

    def f(x, u):
        context.SetContinuousState(x)
        plant.GetInputPort("u").FixValue(context, u)
        return plant.EvalTimeDerivatives(context).CopyToVector()

    h = 1e-6
    A_fd = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(12)])
    B_fd = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(lin.A, A_fd, atol=1e-7)
    np.testing.assert_allclose(lin.B, B_fd, atol=1e-7)


def random_state(rng):
    x = rng.normal(size=12)
    x[6:8] = rng.uniform(-0.8, 0.8, size=2)
    x[8] = rng.uniform(-3, 3)
    return x


def test_euler_set_conversion_round_trips_and_preserves_attitude():
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = random_state(rng)
        wind = rng.normal(size=3)
        s = full_state_from_control(x, wind)
        np.testing.assert_allclose(dcm_xyz(*s[6:9]), dcm_zxy(*x[6:9]), atol=1e-12)
        np.testing.assert_allclose(control_state_from_full(s, wind), x, atol=1e-10)


def simulate_full(voltages, duration, x0=np.zeros(12), vehicle=DRAGANFLYER_V):
    builder = DiagramBuilder()
    plant = builder.AddSystem(FullModel(vehicle=vehicle))
    volts = builder.AddSystem(ConstantVectorSource(np.asarray(voltages, float)))
    calm = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(volts.get_output_port(), plant.GetInputPort("voltages"))
    builder.Connect(calm.get_output_port(), plant.GetInputPort("wind"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant_context.SetContinuousState(full_state_from_control(x0))
    simulator.AdvanceTo(duration)
    return plant.GetOutputPort("x").Eval(plant_context)


def test_small_vehicle_has_the_printed_powerplant_numbers():
    """Eq. 2.62–2.64 and A.1: 1.364 N per rotor at 7.10 V, 216 rad/s there, 12.28 m/s^2 in all."""
    v = DRAGANFLYER_V
    assert v.max_voltage == pytest.approx((37.0 * 1.364) ** 0.5) == pytest.approx(7.104, abs=1e-3)
    assert v.speed_per_volt * v.max_voltage == pytest.approx(216.0)
    assert v.u1_max_static == pytest.approx(12.28) and v.mass == pytest.approx(0.4443, abs=1e-4)


def test_zero_voltage_falls_at_g():
    x = simulate_full(np.zeros(4), 1.0)
    assert x[2] == pytest.approx(0.5 * G, rel=1e-9)  # z down: falls 4.905 m in 1 s
    assert x[5] == pytest.approx(G, rel=1e-9)
    np.testing.assert_allclose(x[[0, 1, 3, 4, 6, 7, 8]], 0.0, atol=1e-12)


@pytest.mark.parametrize("vehicle", [DRAGANFLYER_V, XPRO], ids=lambda v: v.name)
def test_hover_voltages_hold_position(vehicle):
    x = simulate_full(np.full(4, vehicle.hover_voltage), 10.0, vehicle=vehicle)
    np.testing.assert_allclose(x, 0.0, atol=1e-9)


def test_pure_yaw_command_yaws_without_translating():
    v = DRAGANFLYER_V
    k = v.thrust_per_volt_sq
    hover = v.mass * G / 4
    dt = 0.02  # N: rotors 3, 4 up, 1, 2 down; total thrust unchanged
    volts = np.sqrt(np.array([hover - dt, hover - dt, hover + dt, hover + dt]) / k)
    x = simulate_full(volts, 2.0)
    assert x[8] > 0.05  # yaw (positive N from rotors 3, 4: eq. 2.5)
    assert x[11] > 0.0
    np.testing.assert_allclose(x[:6], 0.0, atol=1e-3)  # total thrust ~ unchanged: tiny altitude change only
    np.testing.assert_allclose(x[[0, 1, 3, 4, 6, 7]], 0.0, atol=1e-9)  # no horizontal motion, no tilt


def test_mixer_realises_commanded_accelerations_on_the_full_model():
    """Mixer → full model: the control model's accelerations come back (eq. 2.30–2.36 inverted)."""
    rng = np.random.default_rng(7)
    v = DRAGANFLYER_V
    mixer = Mixer(vehicle=v)
    mixer_context = mixer.CreateDefaultContext()
    plant = FullModel(vehicle=v)
    plant_context = plant.CreateDefaultContext()
    plant.GetInputPort("wind").FixValue(plant_context, np.zeros(3))
    for _ in range(10):
        x = random_state(rng) * 0.3
        x[3:6] = 0.0  # no climb through the disks: eq. 2.47's torque is then exactly ∝ thrust
        u = np.array([G + rng.normal(0, 1), *rng.uniform(-0.5, 0.5, 3)])
        mixer.GetInputPort("u").FixValue(mixer_context, u)
        mixer.GetInputPort("x").FixValue(mixer_context, x)
        assert not mixer.GetOutputPort("saturated").Eval(mixer_context).any()
        volts = mixer.GetOutputPort("voltages").Eval(mixer_context)
        plant.GetInputPort("voltages").FixValue(plant_context, volts)
        # Second derivative of the control-model state by finite differences along the full model.
        h = 1e-5
        s0 = full_state_from_control(x)

        def xdot(s):
            plant_context.SetContinuousState(s)
            ds = plant.EvalTimeDerivatives(plant_context).CopyToVector()
            a = control_state_from_full(s + h * ds, np.zeros(3))
            b = control_state_from_full(s - h * ds, np.zeros(3))
            return (np.array(a) - np.array(b)) / (2 * h)

        rates = xdot(s0)
        np.testing.assert_allclose(rates[:3], x[3:6], atol=1e-6)
        accel = rates[3:6]
        expected = [-u[0] * np.sin(x[7]) * np.cos(x[6]), u[0] * np.sin(x[6]), G - u[0] * np.cos(x[7]) * np.cos(x[6])]
        np.testing.assert_allclose(accel, expected, atol=1e-4)
        np.testing.assert_allclose(rates[9:12], u[1:4], atol=1e-5)


def scalar_instances(system):
    """``system`` and its AutoDiff (and, where supported, symbolic) conversions."""
    out = [system, system.ToAutoDiffXd()]
    if system.ToSymbolicMaybe() is not None:
        out.append(system.ToSymbolic())
    return out


@pytest.mark.parametrize("plant", [ControlModel(), FullModel()], ids=["control", "full"])
def test_plant_state_is_a_plain_12_vector_not_positions_and_velocities(plant):
    """As Drake's QuadrotorPlant: d(position)/dt is the ground velocity, not a state (wind)."""
    for system in scalar_instances(plant):
        state = system.CreateDefaultContext().get_continuous_state()
        assert (state.size(), state.num_q(), state.num_v(), state.num_z()) == (12, 0, 0, 12)


@pytest.mark.parametrize("plant", [ControlModel(), FullModel()], ids=["control", "full"])
def test_plant_sets_its_state_from_a_state_in_wind(plant):
    rng = np.random.default_rng(11)
    context = plant.CreateDefaultContext()
    for _ in range(5):
        x, wind = random_state(rng), rng.normal(size=3)
        plant.set_state(context, x, wind)
        plant.GetInputPort("wind").FixValue(context, wind)
        np.testing.assert_allclose(plant.GetOutputPort("x").Eval(context), x, atol=1e-10)
        plant.set_state(context, x)  # still air by default: x's velocity is air-relative
        plant.GetInputPort("wind").FixValue(context, np.zeros(3))
        np.testing.assert_allclose(plant.GetOutputPort("x").Eval(context), x, atol=1e-10)
    with pytest.raises(ValueError, match="12"):
        plant.set_state(context, np.zeros(6))
