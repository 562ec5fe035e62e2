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
noise the whole block converts to AutoDiffXd (`vehicle.ToAutoDiffXd()`). The continuous
core (allocation, actuators, input map, rigid body) can run compiled (`compiled=True`), as
one C++-evaluated system that agrees with the Python one (tested).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    DiscreteDerivative,
    Gain,
    MatrixGain,
    Multiplexer,
    PassThrough,
    RandomSource,
    Saturation,
    ZeroOrderHold,
)
from pydrake.common import RandomDistribution

from cvdrake.actuators import QuadrotorActuators
from cvdrake.compiled import compile_system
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

__all__ = ["VEHICLE_NAMES", "SENSOR_COLUMNS", "VehicleDiagram", "vehicle_model", "make_vehicle",
           "add_rigid_body_sensors", "selector"]

VEHICLE_NAMES = ("satellite", "quadrotor", "quadrotor-3rotor", "underwater", "tailsitter")
SENSOR_COLUMNS = {
    "ips_position": ["x", "y", "z"],
    "ips_velocity": ["vx", "vy", "vz"],
    "ips_euler": ["phi", "theta", "psi"],
    "imu_rates": ["p", "q", "r"],
    "imu_euler": ["phi", "theta", "psi"],
    "imu_attitude": [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)],
    "motor_speeds": ["w1", "w2", "w3", "w4"],
    "thrust_sensor": ["zeta1", "zeta2"],
}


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


def selector(indices, n=18):
    """The 0/1 matrix picking entries `indices` of an n-vector (for MatrixGain)."""
    S = np.zeros((len(indices), n))
    for row, col in enumerate(indices):
        S[row, col] = 1.0
    return S


def noise_source(builder, name, size, period, noise):
    """Clipped Gaussian noise of `noise.sigma` (a SensorNoise, or one per entry), updated
    every `period` s; returns its port."""
    entries = list(noise) if isinstance(noise, (list, tuple)) else [noise] * size
    sigma = np.array([e.sigma for e in entries])
    bound = np.array([e.bound for e in entries])
    source = builder.AddNamedSystem(
        f"{name}_random", RandomSource(RandomDistribution.kGaussian, size, period))
    gain = builder.AddNamedSystem(f"{name}_sigma", Gain(sigma))
    clip = builder.AddNamedSystem(f"{name}_bound", Saturation(-bound, bound))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), clip.get_input_port())
    return clip.get_output_port()


def add_noise(builder, name, port, size, period, noise):
    if noise is None:
        return port
    adder = builder.AddNamedSystem(f"{name}_noisy", Adder(2, size))
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(noise_source(builder, name, size, period, noise), adder.get_input_port(1))
    return adder.get_output_port()


def add_rigid_body_sensors(builder, state_port, profile: NoiseProfile) -> dict:
    """IPS and IMU sensors of a rigid-body state port (see the module doc); returns their
    output ports by name."""
    out = {}
    ips = builder.AddNamedSystem("ips_sample", ZeroOrderHold(IPS_PERIOD, 18))
    imu = builder.AddNamedSystem("imu_sample", ZeroOrderHold(IMU_PERIOD, 18))
    builder.Connect(state_port, ips.get_input_port())
    builder.Connect(state_port, imu.get_input_port())
    for name, rows in (("ips_position", [12, 13, 14]), ("ips_velocity", [15, 16, 17])):
        sel = builder.AddNamedSystem(f"{name}_select", MatrixGain(selector(rows)))
        builder.Connect(ips.get_output_port(), sel.get_input_port())
        out[name] = add_noise(builder, name, sel.get_output_port(), 3, IPS_PERIOD,
                               profile.noise(name))
    ips_euler = builder.AddNamedSystem("ips_euler_angles", EulerFromState())
    builder.Connect(ips.get_output_port(), ips_euler.get_input_port(0))
    out["ips_euler"] = add_noise(builder, "ips_euler", ips_euler.get_output_port(0), 3,
                                  IPS_PERIOD, profile.noise("ips_euler"))

    rates = builder.AddNamedSystem("imu_rates_select", MatrixGain(selector([9, 10, 11])))
    builder.Connect(imu.get_output_port(), rates.get_input_port())
    out["imu_rates"] = add_noise(builder, "imu_rates", rates.get_output_port(), 3,
                                  IMU_PERIOD, profile.noise("imu_rates"))
    imu_euler = builder.AddNamedSystem("imu_euler_angles", EulerFromState())
    builder.Connect(imu.get_output_port(), imu_euler.get_input_port(0))
    attitude = builder.AddNamedSystem("imu_attitude_select", MatrixGain(selector(range(9))))
    builder.Connect(imu.get_output_port(), attitude.get_input_port())
    angle_noise = profile.noise("imu_euler")
    if angle_noise is None:
        out["imu_euler"] = imu_euler.get_output_port(0)
        out["imu_attitude"] = attitude.get_output_port()
    else:
        n = noise_source(builder, "imu_angle", 3, IMU_PERIOD, angle_noise)
        adder = builder.AddNamedSystem("imu_euler_noisy", Adder(2, 3))
        builder.Connect(imu_euler.get_output_port(0), adder.get_input_port(0))
        builder.Connect(n, adder.get_input_port(1))
        out["imu_euler"] = adder.get_output_port()
        rot = builder.AddNamedSystem("imu_attitude_noisy", RotationNoise())
        builder.Connect(attitude.get_output_port(), rot.get_input_port(0))
        builder.Connect(n, rot.get_input_port(1))
        out["imu_attitude"] = rot.get_output_port(0)
    return out


class VehicleDiagram(Diagram):
    """A vehicle block (see the module doc for its ports); build with `make_vehicle`.

    Attributes: `vehicle_name`, `model` (the VehicleModel of its allocation), `body`
    (RigidBodyParams), `plant` (the RigidBodyPlant), `motors` (QuadrotorActuators or None),
    `compiled` (whether the continuous core runs as a C++-evaluated system).
    """

    def __init__(self, name, params=None, *, noise=None, failed_rotor=None, failure_time=0.0,
                 free_axis="tau_z", free_stream=False, compiled=False, mixer="priority"):
        Diagram.__init__(self)
        profile = noise or NoiseProfile()
        if name == "quadrotor-3rotor":
            failed_rotor = 2 if failed_rotor is None else failed_rotor
            failure_time = 0.0
        if mixer not in ("priority", "clip"):
            raise ValueError(f"vehicle mixer must be 'priority' or 'clip', got {mixer!r}")
        self.mixer = mixer
        self.vehicle_name = name
        self.model = vehicle_model(name, params, failed_rotor=failed_rotor or 2,
                                   free_axis=free_axis, free_stream=free_stream)
        self.body = self.model.body
        self.compiled = bool(compiled)
        self._core = self._build_core(failed_rotor, failure_time)
        core_system = compile_system(self._core, name="core (compiled)") if compiled \
            else self._core

        builder = DiagramBuilder()
        core = builder.AddNamedSystem("core", core_system)
        self._core_in_diagram = core
        if self._allocation_outside:
            # its input is the held command: evaluated once per sample, not at every
            # integration stage of the core
            allocator = builder.AddNamedSystem("allocation", self._allocator())
            builder.ExportInput(allocator.get_input_port(0), "thrust_torque")
            builder.Connect(allocator.get_output_port(0), core.GetInputPort("vehicle_command"))
        else:
            builder.ExportInput(core.GetInputPort("thrust_torque"), "thrust_torque")
        for port in ("state", "thrust_torque_achieved", "vehicle_input"):
            builder.ExportOutput(core.GetOutputPort(port), port)
        # achieved - commanded: the commanded U_RB reaches the adder through a -1 gain
        negate = builder.AddNamedSystem("negated_command", Gain(-1.0, 4))
        error = builder.AddNamedSystem("thrust_torque_error", Adder(2, 4))
        builder.ConnectInput("thrust_torque", negate.get_input_port())
        builder.Connect(core.GetOutputPort("thrust_torque_achieved"), error.get_input_port(0))
        builder.Connect(negate.get_output_port(), error.get_input_port(1))
        builder.ExportOutput(error.get_output_port(), "thrust_torque_error")
        if self.motors is not None:
            self._add_motor_sensors(builder, core, profile)
        sensors = add_rigid_body_sensors(builder, core.GetOutputPort("state"), profile)
        for sensor, port in sensors.items():
            builder.ExportOutput(port, sensor)
        builder.BuildInto(self)
        self.set_name(f"vehicle {name}")

    def _allocator(self):
        model = self.model
        is_quadrotor = isinstance(model, (Quadrotor, FailedRotorQuadrotor))
        return AllocatorSystem(model, clip=not is_quadrotor,
                               priority=self.mixer == "priority" and isinstance(model, Quadrotor))

    def _build_core(self, failed_rotor, failure_time):
        """(allocation ->) (motors ->) input map -> rigid body: the continuous part. The
        quadrotors' allocation sits outside it (input ``vehicle_command``)."""
        model = self.model
        builder = DiagramBuilder()
        self.plant = builder.AddNamedSystem("rigid_body", RigidBodyPlant(model.body))
        is_quadrotor = isinstance(model, (Quadrotor, FailedRotorQuadrotor))
        # the quadrotor's attitude-priority mix is a large expression: outside the compiled
        # core it runs once per command sample instead of at every integration stage
        self._allocation_outside = is_quadrotor
        if self._allocation_outside:
            split = builder.AddNamedSystem("vehicle_command",
                                           PassThrough(model.num_inputs))
            builder.ExportInput(split.get_input_port(), "vehicle_command")
            allocated = split.get_output_port()
        else:
            allocator = builder.AddNamedSystem("allocation", self._allocator())
            builder.ExportInput(allocator.get_input_port(0), "thrust_torque")
            allocated = allocator.get_output_port(0)
        self.motors = None
        if is_quadrotor:
            self.motors = builder.AddNamedSystem(
                "motors", QuadrotorActuators(model.params, failed_rotor=failed_rotor,
                                             failure_time=failure_time))
            forces = allocated
            if isinstance(model, FailedRotorQuadrotor):
                expand = builder.AddNamedSystem("working_rotors",
                                                MatrixGain(selector(model.working, 4).T))
                builder.Connect(forces, expand.get_input_port())
                forces = expand.get_output_port()
            builder.Connect(forces, self.motors.get_input_port(0))
            input_map = builder.AddNamedSystem("input_map",
                                               InputMapSystem(Quadrotor(model.params)))
            applied = self.motors.GetOutputPort("rotor_forces")
            for port in ("pwm", "rotor_forces", "motor_speeds"):
                builder.ExportOutput(self.motors.GetOutputPort(port), port)
        else:
            input_map = builder.AddNamedSystem("input_map", InputMapSystem(model))
            applied = allocated
        builder.Connect(applied, input_map.get_input_port(0))
        if model.needs_state:
            builder.Connect(self.plant.get_output_port(), allocator.GetInputPort("state"))
        if input_map.model.needs_state:
            builder.Connect(self.plant.get_output_port(), input_map.GetInputPort("state"))
        builder.Connect(input_map.get_output_port(0), self.plant.get_input_port())
        builder.ExportOutput(self.plant.get_output_port(), "state")
        builder.ExportOutput(input_map.get_output_port(0), "thrust_torque_achieved")
        builder.ExportOutput(applied, "vehicle_input")
        core = builder.Build()
        core.set_name("core")
        return core

    def _add_motor_sensors(self, builder, core, profile):
        builder.ExportOutput(core.GetOutputPort("pwm"), "pwm")
        builder.ExportOutput(core.GetOutputPort("rotor_forces"), "rotor_forces")
        speeds = builder.AddNamedSystem("motor_speed_sample",
                                        ZeroOrderHold(MOTOR_SPEED_PERIOD, 4))
        builder.Connect(core.GetOutputPort("motor_speeds"), speeds.get_input_port())
        measured = add_noise(builder, "motor_speeds", speeds.get_output_port(), 4,
                              MOTOR_SPEED_PERIOD, profile.noise("motor_speeds"))
        builder.ExportOutput(measured, "motor_speeds")
        thrust = builder.AddNamedSystem("thrust_from_speeds",
                                        ThrustFromMotorSpeeds(self.model.params))
        builder.Connect(measured, thrust.get_input_port(0))
        rate = builder.AddNamedSystem("thrust_rate", DiscreteDerivative(1, MOTOR_SPEED_PERIOD))
        builder.Connect(thrust.get_output_port(0), rate.get_input_port())
        mux = builder.AddNamedSystem("thrust_sensor", Multiplexer([1, 1]))
        builder.Connect(thrust.get_output_port(0), mux.get_input_port(0))
        builder.Connect(rate.get_output_port(), mux.get_input_port(1))
        builder.ExportOutput(mux.get_output_port(0), "thrust_sensor")

    def set_state(self, root_context, x0, thrust_torque=None):
        """Set the rigid-body state to `x0` (18) and, with motor dynamics, the motor speeds
        to the steady state of the command `thrust_torque` (default: hover), so an open-loop
        hover starts in equilibrium. `root_context` is the context of the enclosing Diagram."""
        core_ctx = self._core.CreateDefaultContext()
        self._core.GetMutableSubsystemContext(self.plant, core_ctx).SetContinuousState(
            np.asarray(x0, dtype=float))
        if self.motors is not None and self.motors.dynamic:
            body = self.body
            u_rb = (np.array([body.m * body.g, 0.0, 0.0, 0.0]) if thrust_torque is None
                    else np.asarray(thrust_torque, dtype=float))
            forces = np.asarray(self.model.allocate(u_rb), dtype=float)
            if isinstance(self.model, FailedRotorQuadrotor):
                forces = selector(self.model.working, 4).T @ forces
            motors = self.motors
            speeds = [0.0 if (motors.failed_rotor == i + 1 and motors.failure_time <= 0)
                      else motors.speed_for_force(f) for i, f in enumerate(forces)]
            self._core.GetMutableSubsystemContext(motors, core_ctx).SetContinuousState(speeds)
        x = core_ctx.get_continuous_state_vector().CopyToVector()
        self._core_in_diagram.GetMyMutableContextFromRoot(root_context).SetContinuousState(x)


def make_vehicle(name: str, params=None, *, noise: NoiseProfile | None = None,
                 failed_rotor: int | None = None, failure_time: float = 0.0,
                 free_axis: str = "tau_z", free_stream: bool = False,
                 compiled: bool = False, mixer: str = "priority") -> VehicleDiagram:
    """The vehicle block `name` (see the module doc for its ports).

    `params`: the vehicle's parameter set (RigidBodyParams for the satellite,
    QuadrotorParams, UnderwaterParams, TailsitterParams). `noise`: a NoiseProfile (default
    none). Quadrotors: `failed_rotor` (1..4) fails at `failure_time` [s] for `quadrotor`
    (the allocation does not know); `quadrotor-3rotor` flies without it from the start
    (default rotor 2, the allocation leaves `free_axis` free). Tailsitter: `free_stream`
    uses the body velocity in the aerodynamic model. `compiled`: run the continuous core
    (allocation, motors, input map, rigid body) as one C++-evaluated system. `mixer` (the
    4-rotor quadrotor): "priority" keeps torques and gives way on thrust when rotors would
    saturate (`Quadrotor.mix`), "clip" applies N_Q^-1 and lets each pwm saturate.
    """
    return VehicleDiagram(name, params, noise=noise, failed_rotor=failed_rotor,
                          failure_time=failure_time, free_axis=free_axis,
                          free_stream=free_stream, compiled=compiled, mixer=mixer)
