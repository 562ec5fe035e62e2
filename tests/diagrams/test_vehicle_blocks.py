import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Sine

from cvdrake import diagrams
from cvdrake import so3
from cvdrake.params import QuadrotorParams
from cvdrake.plants import RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.sensors import NoiseProfile
from cvdrake.diagrams.simulation import simulate
from cvdrake.diagrams.timeseries import Logs
from cvdrake.vehicles import vehicle_names
from cvdrake.diagrams.vehicles import make_vehicle


def closed_rig(vehicle, command, *, wobble=0.0, log=("state",), period=0.01):
    """vehicle driven by a constant command plus small sinusoidal torques."""
    builder = DiagramBuilder()
    builder.AddNamedSystem("vehicle", vehicle)
    base = builder.AddNamedSystem("command", ConstantVectorSource(command))
    if wobble:
        sine = builder.AddNamedSystem("wobble", Sine(
            amplitudes=[0.0, wobble, wobble, 0.3 * wobble], frequencies=[1.0, 1.7, 2.3, 0.9],
            phases=[0.0, 0.2, 0.4, 0.1]))
        add = builder.AddNamedSystem("sum", Adder(2, 4))
        builder.Connect(base.get_output_port(), add.get_input_port(0))
        builder.Connect(sine.get_output_port(0), add.get_input_port(1))
        builder.Connect(add.get_output_port(), vehicle.GetInputPort("thrust_torque"))
    else:
        builder.Connect(base.get_output_port(), vehicle.GetInputPort("thrust_torque"))
    logs = Logs()
    for name in log:
        port = vehicle.GetOutputPort(name)
        logs.add(builder, name, port, [f"{name}{i}" for i in range(port.size())], period)
    return builder.Build(), logs


def hover_command(vehicle):
    return np.array([vehicle.body.m * vehicle.body.g, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("name", vehicle_names())
@pytest.mark.parametrize("compiled", [False, True], ids=["python", "compiled"])
def test_noise_free_vehicle_blocks_convert_to_autodiff(name, compiled):
    vehicle = make_vehicle(name, compiled=compiled)
    ad = vehicle.ToAutoDiffXd()
    ctx, ad_ctx = vehicle.CreateDefaultContext(), ad.CreateDefaultContext()
    x = ctx.get_continuous_state_vector().CopyToVector()
    x[:18] = rigid_body_state(R=so3.exp([0.1, 0.2, -0.3]), Omega=[0.2, -0.1, 0.3],
                              v=[0.1, 0.2, -0.6])
    ctx.SetContinuousState(x)
    ad_ctx.SetContinuousState(x)
    u = hover_command(vehicle) + np.array([0.1, 0.01, -0.01, 0.0])
    vehicle.GetInputPort("thrust_torque").FixValue(ctx, u)
    ad.GetInputPort("thrust_torque").FixValue(ad_ctx, u)
    f = vehicle.EvalTimeDerivatives(ctx).CopyToVector()
    f_ad = np.array([e.value() for e in ad.EvalTimeDerivatives(ad_ctx).CopyToVector()])
    assert np.allclose(f, f_ad, atol=1e-12)


@pytest.mark.parametrize("name,kwargs", [
    ("quadrotor", {"failed_rotor": 3, "failure_time": 0.7}),
    ("quadrotor", {"params": dataclasses.replace(QuadrotorParams(),
                                                 motor_time_constant=0.0)}),  # static motors
    ("underwater", {}),
    ("tailsitter", {"free_stream": True}),
    ("satellite", {}),
])
@pytest.mark.slow
def test_compiled_core_agrees_with_python_along_a_driven_trajectory(name, kwargs):
    finals = []
    for compiled in (False, True):
        vehicle = make_vehicle(name, compiled=compiled, **kwargs)
        u0 = hover_command(vehicle) * 1.02
        diagram, logs = closed_rig(vehicle, u0, wobble=0.002)
        x0 = rigid_body_state(chi=[0.0, 0.0, -2.0], v=[0.0, 0.0, -0.8])
        series = simulate(diagram, logs, 1.5,
                          initialize=lambda c, v=vehicle: v.set_state(c, x0, u0))
        finals.append(series["state"].data)
    assert np.abs(finals[0] - finals[1]).max() <= 1e-9


@pytest.mark.parametrize("name", ["satellite", "quadrotor", "underwater", "tailsitter"])
def test_open_loop_hover_scenario_drifts_less_than_1_mm_in_5_s(name):
    result = diagrams.run(f"vehicle-hover-{name}", duration=5.0)
    assert result.metrics["hover_position_drift"] <= 1e-3
    assert result.metrics["saturation_fraction"] == 0.0
    assert result.feasible is True and result.feasibility == "actuators never at a limit"


def test_three_rotor_hover_is_not_reachable_and_is_reported():
    result = diagrams.run("vehicle-hover-quadrotor-3rotor", duration=2.0)
    # hover is off the reachable subspace: the block reports a U_RB error and the vehicle
    # leaves the hover point while rotor 1 and 3 sit at the pwm cap and rotor 4 at pwm 0
    assert result.metrics["saturation_fraction"] == 1.0
    assert result.feasibility == "actuators at a limit in 100 % of samples"
    assert result.metrics["hover_position_drift"] > 1.0
    err = result.series["thrust_torque_error"].data
    assert np.all(np.abs(err[:, 3]) > 0.1)


def test_saturation_is_reported_as_achieved_minus_commanded():
    vehicle = make_vehicle("quadrotor", compiled=True)
    command = hover_command(vehicle) + np.array([0.0, 4.0, 0.0, 0.0])  # beyond the rotors
    diagram, logs = closed_rig(vehicle, command, log=("thrust_torque_achieved",
                                                      "thrust_torque_error", "pwm"))
    series = simulate(diagram, logs, 0.2,
                      initialize=lambda c: vehicle.set_state(c, rigid_body_state(), command))
    achieved = series["thrust_torque_achieved"].data[-1]
    error = series["thrust_torque_error"].data[-1]
    assert np.allclose(error, achieved - command, atol=1e-12)
    assert achieved[1] < 4.0 - 0.5  # the roll torque is cut by the pwm limits
    pwm = series["pwm"].data[-1]
    assert pwm.max() == pytest.approx(vehicle.motors.params.pwm_cap)
    assert pwm.min() == pytest.approx(0.0, abs=1e-5)


def test_rotor_failure_event_in_the_vehicle_block():
    vehicle = make_vehicle("quadrotor", failed_rotor=1, failure_time=0.2, compiled=True)
    u0 = hover_command(vehicle)
    diagram, logs = closed_rig(vehicle, u0, log=("rotor_forces", "thrust_torque_achieved"),
                               period=0.005)
    series = simulate(diagram, logs, 0.4,
                      initialize=lambda c: vehicle.set_state(c, rigid_body_state(), u0))
    f = series["rotor_forces"]
    before, after = f.data[f.t < 0.195], f.data[f.t > 0.205]
    assert np.allclose(before, u0[0] / 4)
    assert np.all(after[:, 0] == 0.0) and np.allclose(after[:, 1:], u0[0] / 4)
    u_t = series["thrust_torque_achieved"].data[:, 0]
    assert u_t[-1] == pytest.approx(0.75 * u0[0])


def test_noise_free_thrust_sensor_reads_the_hover_thrust():
    vehicle = make_vehicle("quadrotor", compiled=True)
    u0 = hover_command(vehicle)
    diagram, logs = closed_rig(vehicle, u0, log=("thrust_sensor", "motor_speeds"))
    series = simulate(diagram, logs, 0.1,
                      initialize=lambda c: vehicle.set_state(c, rigid_body_state(), u0))
    z = series["thrust_sensor"].data
    assert np.allclose(z[:, 0], u0[0], rtol=1e-12)
    assert np.allclose(z[:, 1], 0.0, atol=1e-9)
    assert np.allclose(series["motor_speeds"].data, vehicle.motors.hover_speed())


def test_bad_vehicle_requests_are_refused():
    with pytest.raises(ValueError, match="unknown vehicle 'blimp'; available: satellite"):
        make_vehicle("blimp")
    from cvdrake.params import TailsitterParams

    with pytest.raises(ValueError, match="vehicle 'quadrotor' takes QuadrotorParams"):
        make_vehicle("quadrotor", TailsitterParams())
    with pytest.raises(ValueError, match="'satellite' has no rotor motors to fail"):
        make_vehicle("satellite", failed_rotor=1)
    with pytest.raises(ValueError, match="'underwater' has no option free_stream"):
        make_vehicle("underwater", free_stream=True)


@pytest.mark.slow
def test_sensors_scenario_matches_table_4_1_on_a_short_run():
    result = diagrams.run("sensors-table-4.1", duration=5.0, seed=4)
    m = result.metrics
    assert m["samples_imu_rates"] >= 5000 and m["samples_ips_position"] >= 500
    for channel in ("imu_rates", "imu_euler"):
        assert abs(m[f"sigma_ratio_{channel}"] - 1) < 0.05
    for channel in ("ips_position", "ips_velocity", "ips_euler"):
        assert abs(m[f"sigma_ratio_{channel}"] - 1) < 0.12
    for channel in ("ips_position", "ips_velocity", "ips_euler", "imu_rates", "imu_euler"):
        assert m[f"bound_ratio_{channel}"] <= 1.0
    # numerical differentiation at 1 kHz amplifies the thrust noise (§4.6.3)
    assert m["zeta2_sigma"] > 300 * m["zeta1_sigma"]
    again = diagrams.run("sensors-table-4.1", duration=0.5, seed=4)
    assert np.array_equal(again.series["imu_rates"].data,
                          result.series["imu_rates"].data[: len(again.series["imu_rates"].t)])


def test_vehicle_state_logs_use_the_rigid_body_names():
    result = diagrams.run("vehicle-hover-satellite", duration=0.2)
    assert result.series["state"].columns == RIGID_BODY_STATE_NAMES
    assert NoiseProfile().enabled is False
