"""Vehicle blocks: every C_V vehicle as one Diagram a rigid-body controller can drive.

`make_vehicle(name, ...)` wires allocation -> actuators -> input map M_i -> RigidBodyPlant,
plus the sensors at their own rates. Ports of the returned Diagram:

input   ``thrust_torque``            (4) commanded U_RB = (u_t [N], tau [N m])
outputs ``state``                    (18) true rigid-body state
        ``thrust_torque_achieved``   (4) U_RB the actuators really produce
        ``thrust_torque_error``      (4) achieved - commanded (saturation, unreachable parts)
        ``vehicle_input``            (n) the vehicle's own inputs as applied (U_i)
        ``ips_position`` (3) [m], ``ips_velocity`` (3) [m/s], ``ips_euler`` (3) [rad]: 100 Hz
        ``imu_rates`` (3) [rad/s], ``imu_euler`` (3) [rad], ``imu_attitude`` (9): 1 kHz
quadrotors also:
        ``motor_speeds`` (4) [rad/s, measured, 1 kHz], ``pwm`` (4), ``rotor_forces`` (4) [N]
        ``thrust_sensor`` (2): zeta1 = thrust from measured motor speeds [N] and its backward
        difference zeta2 [N/s] (the augmented states of §4.6.3)

Every sensor samples and holds (ZeroOrderHold) at its rate; with a noise profile other than
`none` it adds clipped Gaussian noise from a `RandomSource` updated at the same rate. Without
noise the whole block converts to AutoDiffXd (`vehicle.ToAutoDiffXd()`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    DiscreteDerivative,
    Gain,
    MatrixGain,
    Multiplexer,
    RandomSource,
    Saturation,
    ZeroOrderHold,
)
from pydrake.common import RandomDistribution

from cvdrake.actuators import QuadrotorActuators
from cvdrake.params import QuadrotorParams, RigidBodyParams, TailsitterParams, UnderwaterParams
from cvdrake.plants import RigidBodyPlant
from cvdrake.sensors import (
    IMU_PERIOD,
    IPS_PERIOD,
    MOTOR_SPEED_PERIOD,
    EulerFromState,
    NoiseProfile,
    RotationNoise,
    ThrustFromMotorSpeeds,
)
from cvdrake.vehicles import (
    AllocatorSystem,
    FailedRotorQuadrotor,
    InputMapSystem,
    Quadrotor,
    Satellite,
    Tailsitter,
    Underwater,
)

__all__ = ["VEHICLE_NAMES", "vehicle_model", "make_vehicle", "set_vehicle_state",
           "vehicle_subsystems"]

VEHICLE_NAMES = ("satellite", "quadrotor", "quadrotor-3rotor", "underwater", "tailsitter")


def vehicle_model(name: str, params=None, *, failed_rotor: int = 2, free_axis: str = "tau_z",
                  free_stream: bool = False):
    """The VehicleModel called `name` (one of VEHICLE_NAMES) with its parameter set."""
    if name == "satellite":
        return Satellite(_params(params, RigidBodyParams, name))
    if name == "quadrotor":
        return Quadrotor(_params(params, QuadrotorParams, name))
    if name == "quadrotor-3rotor":
        return FailedRotorQuadrotor(_params(params, QuadrotorParams, name), failed=failed_rotor,
                                    free_axis=free_axis)
    if name == "underwater":
        return Underwater(_params(params, UnderwaterParams, name))
    if name == "tailsitter":
        return Tailsitter(_params(params, TailsitterParams, name), free_stream=free_stream)
    raise ValueError(f"unknown vehicle {name!r}; available: {', '.join(VEHICLE_NAMES)}")


def _params(params, kind, name):
    if params is None:
        return kind()
    if not isinstance(params, kind):
        raise ValueError(f"vehicle {name!r} takes {kind.__name__}, got {type(params).__name__}")
    return params


def _selector(indices, n=18):
    S = np.zeros((len(indices), n))
    for row, col in enumerate(indices):
        S[row, col] = 1.0
    return S


def _noise_source(builder, name, size, period, noise):
    """Clipped Gaussian noise of `noise.sigma`, updated every `period` s; returns its port."""
    source = builder.AddNamedSystem(
        f"{name}_random", RandomSource(RandomDistribution.kGaussian, size, period))
    gain = builder.AddNamedSystem(f"{name}_sigma", Gain(noise.sigma, size))
    clip = builder.AddNamedSystem(
        f"{name}_bound", Saturation(np.full(size, -noise.bound), np.full(size, noise.bound)))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), clip.get_input_port())
    return clip.get_output_port()


def _add_noise(builder, name, port, size, period, noise):
    if noise is None:
        return port
    adder = builder.AddNamedSystem(f"{name}_noisy", Adder(2, size))
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(_noise_source(builder, name, size, period, noise), adder.get_input_port(1))
    return adder.get_output_port()


def _add_rigid_body_sensors(builder, state_port, profile: NoiseProfile):
    ips = builder.AddNamedSystem("ips_sample", ZeroOrderHold(IPS_PERIOD, 18))
    imu = builder.AddNamedSystem("imu_sample", ZeroOrderHold(IMU_PERIOD, 18))
    builder.Connect(state_port, ips.get_input_port())
    builder.Connect(state_port, imu.get_input_port())
    for name, rows in (("ips_position", [12, 13, 14]), ("ips_velocity", [15, 16, 17])):
        sel = builder.AddNamedSystem(f"{name}_select", MatrixGain(_selector(rows)))
        builder.Connect(ips.get_output_port(), sel.get_input_port())
        builder.ExportOutput(_add_noise(builder, name, sel.get_output_port(), 3, IPS_PERIOD,
                                        profile.noise(name)), name)
    ips_euler = builder.AddNamedSystem("ips_euler_angles", EulerFromState())
    builder.Connect(ips.get_output_port(), ips_euler.get_input_port(0))
    builder.ExportOutput(_add_noise(builder, "ips_euler", ips_euler.get_output_port(0), 3,
                                    IPS_PERIOD, profile.noise("ips_euler")), "ips_euler")

    rates = builder.AddNamedSystem("imu_rates_select", MatrixGain(_selector([9, 10, 11])))
    builder.Connect(imu.get_output_port(), rates.get_input_port())
    builder.ExportOutput(_add_noise(builder, "imu_rates", rates.get_output_port(), 3,
                                    IMU_PERIOD, profile.noise("imu_rates")), "imu_rates")
    imu_euler = builder.AddNamedSystem("imu_euler_angles", EulerFromState())
    builder.Connect(imu.get_output_port(), imu_euler.get_input_port(0))
    attitude = builder.AddNamedSystem("imu_attitude_select", MatrixGain(_selector(range(9))))
    builder.Connect(imu.get_output_port(), attitude.get_input_port())
    angle_noise = profile.noise("imu_euler")
    if angle_noise is None:
        builder.ExportOutput(imu_euler.get_output_port(0), "imu_euler")
        builder.ExportOutput(attitude.get_output_port(), "imu_attitude")
    else:
        n = _noise_source(builder, "imu_angle", 3, IMU_PERIOD, angle_noise)
        adder = builder.AddNamedSystem("imu_euler_noisy", Adder(2, 3))
        builder.Connect(imu_euler.get_output_port(0), adder.get_input_port(0))
        builder.Connect(n, adder.get_input_port(1))
        builder.ExportOutput(adder.get_output_port(), "imu_euler")
        rot = builder.AddNamedSystem("imu_attitude_noisy", RotationNoise())
        builder.Connect(attitude.get_output_port(), rot.get_input_port(0))
        builder.Connect(n, rot.get_input_port(1))
        builder.ExportOutput(rot.get_output_port(0), "imu_attitude")


def make_vehicle(name: str, params=None, *, noise: NoiseProfile | None = None,
                 failed_rotor: int | None = None, failure_time: float = 0.0,
                 free_axis: str = "tau_z", free_stream: bool = False):
    """The vehicle block `name` (see the module doc for its ports).

    `params`: the vehicle's parameter set (RigidBodyParams for the satellite,
    QuadrotorParams, UnderwaterParams, TailsitterParams). `noise`: a NoiseProfile (default
    none). Quadrotors: `failed_rotor` (1..4) fails at `failure_time` [s] for `quadrotor`
    (the allocation does not know); `quadrotor-3rotor` flies without it from the start
    (default rotor 2, the allocation leaves `free_axis` free). Tailsitter: `free_stream`
    uses the body velocity in the aerodynamic model.
    """
    profile = noise or NoiseProfile()
    if name == "quadrotor-3rotor":
        failed_rotor = 2 if failed_rotor is None else failed_rotor
        failure_time = 0.0
    model = vehicle_model(name, params, failed_rotor=failed_rotor or 2, free_axis=free_axis,
                          free_stream=free_stream)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("rigid_body", RigidBodyPlant(model.body))
    is_quadrotor = name in ("quadrotor", "quadrotor-3rotor")
    allocator = builder.AddNamedSystem("allocation", AllocatorSystem(model, clip=not is_quadrotor))
    command = allocator.get_input_port(0)
    builder.ExportInput(command, "thrust_torque")

    if is_quadrotor:
        quad_params = model.params
        actuators = builder.AddNamedSystem(
            "motors", QuadrotorActuators(quad_params, failed_rotor=failed_rotor,
                                         failure_time=failure_time))
        if name == "quadrotor-3rotor":
            expand = builder.AddNamedSystem(
                "working_rotors", MatrixGain(_selector(model.working, 4).T))
            builder.Connect(allocator.get_output_port(0), expand.get_input_port())
            builder.Connect(expand.get_output_port(), actuators.get_input_port(0))
        else:
            builder.Connect(allocator.get_output_port(0), actuators.get_input_port(0))
        input_map = builder.AddNamedSystem("input_map", InputMapSystem(Quadrotor(quad_params)))
        builder.Connect(actuators.GetOutputPort("rotor_forces"), input_map.get_input_port(0))
        applied = actuators.GetOutputPort("rotor_forces")
        builder.ExportOutput(actuators.GetOutputPort("pwm"), "pwm")
        builder.ExportOutput(actuators.GetOutputPort("rotor_forces"), "rotor_forces")
        speeds = builder.AddNamedSystem("motor_speed_sample",
                                        ZeroOrderHold(MOTOR_SPEED_PERIOD, 4))
        builder.Connect(actuators.GetOutputPort("motor_speeds"), speeds.get_input_port())
        measured = _add_noise(builder, "motor_speeds", speeds.get_output_port(), 4,
                              MOTOR_SPEED_PERIOD, profile.noise("motor_speeds"))
        builder.ExportOutput(measured, "motor_speeds")
        thrust = builder.AddNamedSystem("thrust_from_speeds", ThrustFromMotorSpeeds(quad_params))
        builder.Connect(measured, thrust.get_input_port(0))
        rate = builder.AddNamedSystem("thrust_rate", DiscreteDerivative(1, MOTOR_SPEED_PERIOD))
        builder.Connect(thrust.get_output_port(0), rate.get_input_port())
        mux = builder.AddNamedSystem("thrust_sensor", Multiplexer([1, 1]))
        builder.Connect(thrust.get_output_port(0), mux.get_input_port(0))
        builder.Connect(rate.get_output_port(), mux.get_input_port(1))
        builder.ExportOutput(mux.get_output_port(0), "thrust_sensor")
    else:
        input_map = builder.AddNamedSystem("input_map", InputMapSystem(model))
        builder.Connect(allocator.get_output_port(0), input_map.get_input_port(0))
        applied = allocator.get_output_port(0)
    if model.needs_state:
        builder.Connect(plant.get_output_port(), allocator.GetInputPort("state"))
    if input_map.model.needs_state:
        builder.Connect(plant.get_output_port(), input_map.GetInputPort("state"))
    builder.Connect(input_map.get_output_port(0), plant.get_input_port())

    builder.ExportOutput(plant.get_output_port(), "state")
    builder.ExportOutput(input_map.get_output_port(0), "thrust_torque_achieved")
    builder.ExportOutput(applied, "vehicle_input")
    # achieved - commanded: the commanded U_RB reaches the adder through a -1 gain
    negate = builder.AddNamedSystem("negated_command", Gain(-1.0, 4))
    error = builder.AddNamedSystem("thrust_torque_error", Adder(2, 4))
    builder.ConnectInput("thrust_torque", negate.get_input_port())
    builder.Connect(input_map.get_output_port(0), error.get_input_port(0))
    builder.Connect(negate.get_output_port(), error.get_input_port(1))
    builder.ExportOutput(error.get_output_port(), "thrust_torque_error")
    _add_rigid_body_sensors(builder, plant.get_output_port(), profile)
    diagram = builder.Build()
    diagram.set_name(f"vehicle {name}")
    return diagram


def vehicle_subsystems(vehicle) -> dict:
    """The named subsystems of a vehicle block (`rigid_body`, `allocation`, `motors`, ...)."""
    return {s.get_name(): s for s in vehicle.GetSystems()}


def set_vehicle_state(vehicle, root_context, x0, thrust_torque=None):
    """Set the rigid-body state of the vehicle block to `x0` (18) and, for quadrotors with
    motor dynamics, the motor speeds to the steady state of command `thrust_torque`
    (default: hover), so an open-loop hover starts in equilibrium."""
    systems = vehicle_subsystems(vehicle)
    plant = systems["rigid_body"]
    plant.GetMyMutableContextFromRoot(root_context).SetContinuousState(np.asarray(x0, float))
    motors = systems.get("motors")
    if motors is not None and motors.dynamic:
        body = plant.params
        u_rb = np.array([body.m * body.g, 0, 0, 0]) if thrust_torque is None else thrust_torque
        forces = np.asarray(systems["allocation"].model.allocate(np.asarray(u_rb, float)))
        if forces.size == 3:
            forces = _selector(systems["allocation"].model.working, 4).T @ forces
        speeds = [0.0 if (motors.failed_rotor == i + 1 and motors.failure_time <= 0)
                  else motors.speed_for_force(f) for i, f in enumerate(forces)]
        motors.GetMyMutableContextFromRoot(root_context).SetContinuousState(speeds)
