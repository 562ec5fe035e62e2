"""Vehicle blocks: every registered C_V vehicle as one Diagram a rigid-body controller can
drive.

`make_vehicle(name, ...)` wires allocation -> actuators -> input map M_i -> RigidBodyPlant,
plus the sensor suite of `cvdrake.diagrams.sensors`. The wiring follows the model's own
description (`cvdrake.vehicles.VehicleModel`: `has_rotor_motors`, `allocation_outside_core`,
`priority_mixer`, `failed_rotor`); the vehicles are those of `cvdrake.vehicles.vehicle_names()`.
Ports of the returned Diagram:

input   ``thrust_torque``            (4) commanded U_RB = (u_t [N], tau [N m])
outputs ``state``                    (18) true rigid-body state
        ``thrust_torque_achieved``   (4) U_RB the actuators really produce
        ``thrust_torque_error``      (4) achieved - commanded (saturation, unreachable parts)
        ``vehicle_input``            (n) the vehicle's own inputs as applied (U_i; the four
                                     rotor forces for vehicles with rotor motors)
        ``ips_position`` (3) [m], ``ips_velocity`` (3) [m/s], ``ips_euler`` (3) [rad]: 100 Hz
        ``imu_rates`` (3) [rad/s], ``imu_euler`` (3) [rad], ``imu_attitude`` (9): 1 kHz
vehicles with rotor motors also:
        ``motor_speeds`` (4) [rad/s, measured, 1 kHz], ``pwm`` (4), ``rotor_forces`` (4) [N]
        ``thrust_sensor`` (2): zeta1 = thrust from measured motor speeds [N] and its backward
        difference zeta2 [N/s] (the augmented states of §4.6.3)

Without noise the whole block converts to AutoDiffXd (`vehicle.ToAutoDiffXd()`). The
continuous core (allocation, actuators, input map, rigid body) can run compiled
(`compiled=True`), as one C++-evaluated system that agrees with the Python one (tested).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, MatrixGain, PassThrough

from cvdrake.actuators import QuadrotorActuators
from cvdrake.compiled import compile_system
from cvdrake.params import QuadrotorParams
from cvdrake.plants import RigidBodyPlant
from cvdrake.sensors import NoiseProfile
from cvdrake.vehicles import AllocatorSystem, InputMapSystem, vehicle_spec
from cvdrake.diagrams.sensors import (
    add_gyro_bias,
    add_motor_sensors,
    add_rigid_body_sensors,
)

__all__ = ["VehicleDiagram", "make_vehicle", "vehicle_params", "own_body", "body_table",
           "body_from_table", "body_follows_vehicle", "own_params", "own_params_tables",
           "config_vehicle_params", "FAULT_TOLERANT_ROTORS", "fault_tolerant_quadrotor",
           "working_rotor_saturation"]

MIXERS = ("priority", "clip")


def vehicle_params(name: str, body: dict | None = None, own: dict | None = None):
    """The parameter set of vehicle `name`: its parameter class's defaults with the rigid
    body's fields `body` (m [kg], J [kg m^2] as 3x3, its diagonal, ...) and the vehicle's own
    fields `own` (e.g. the quadrotor's l, d) replaced; ValueError (from the parameter class)
    naming a field that is wrong or unknown."""
    import dataclasses

    from cvdrake.params import RigidBodyParams

    kind = vehicle_spec(name).params_class
    default = kind()
    body = dict(body or {})
    own = dict(own or {})
    names = {f.name for f in dataclasses.fields(kind)}
    body_names = {f.name for f in dataclasses.fields(RigidBodyParams)}
    if sorted(set(body) - body_names):
        raise ValueError(f"the rigid body has no parameter "
                         f"{', '.join(sorted(set(body) - body_names))} (its parameters: "
                         f"{', '.join(sorted(body_names))})")
    unknown = sorted(set(own) - names - {"body"})
    if unknown:
        raise ValueError(f"vehicle {name!r} has no parameter {', '.join(unknown)} (its "
                         f"parameters: {', '.join(sorted(names - {'body'})) or 'none'})")
    if kind is RigidBodyParams:
        return dataclasses.replace(default, **body, **own)
    rigid = dataclasses.replace(default.body, **body)
    return dataclasses.replace(default, body=rigid, **own)


def own_params(name: str) -> dict:
    """Vehicle `name`'s own parameters (its parameter class's fields but the body) at their
    defaults, plain: a scenario's ``vehicle_params.<name>`` table."""
    import dataclasses

    from cvdrake.params import RigidBodyParams

    params = vehicle_spec(name).params_class()
    if isinstance(params, RigidBodyParams):  # the body is all there is
        return {}
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)
            if f.name != "body"}


FAULT_TOLERANT_ROTORS = {**own_params("quadrotor"), "reversible": True,
                         "motor_time_constant": 0.005}
"""Chapter 5's rotors: the quadrotor's own numbers (`cvdrake.params.QuadrotorParams`: arm,
drag ratio, pwm map, cap, motor speed per pwm) with reversible rotors and 5 ms motors,
what the chapter-5 law asks of them (a scenario's `rotors` table)."""


def fault_tolerant_body() -> dict:
    """Chapter 5's body as a `body` config table: the project's quadrotor without its
    payload (1.2 kg: the rotors beside the failed one then carry 5.9 N of their 8.09 N
    cap) and with the drag of (5.2) (`cvdrake.controllers.fault_tolerant.FT_DRAG`)."""
    import dataclasses

    from cvdrake.controllers.fault_tolerant import ft_body

    return body_table(dataclasses.replace(ft_body(), m=1.2))


def fault_tolerant_quadrotor(config) -> QuadrotorParams:
    """The quadrotor of a chapter-5 config: `rotors` (its own numbers) and `body` (m [kg],
    J [kg m^2], g, k_t, k_r: `fault_tolerant_body`); ConfigError naming the tables where
    they do not make a quadrotor."""
    import dataclasses

    from cvdrake.diagrams.config import ConfigError
    from cvdrake.params import RigidBodyParams

    try:
        return dataclasses.replace(QuadrotorParams(),
                                   body=RigidBodyParams(**body_from_table(config["body"])),
                                   **config["rotors"])
    except ValueError as err:
        raise ConfigError(f"config keys 'rotors', 'body': {err}") from None


def working_rotor_saturation(pwm, quad: QuadrotorParams) -> float:
    """Share (0..1) of the samples of a chapter-5 quadrotor's pwm log (N, 4) with a working
    rotor (not `cvdrake.controllers.fault_tolerant.FAILED_ROTOR`) at its pwm floor or cap."""
    from cvdrake.controllers.fault_tolerant import FAILED_ROTOR
    from cvdrake.diagrams.metrics import saturation_fraction

    working = np.array([i != FAILED_ROTOR - 1 for i in range(4)])
    return saturation_fraction(pwm, quad.pwm_floor, quad.pwm_cap, working)


def own_params_tables() -> dict:
    """A scenario's ``vehicle_params`` table: `own_params` of every registered vehicle
    that has some, by name (the one `vehicle` chooses is flown)."""
    from cvdrake.vehicles import vehicle_names

    return {name: own for name in vehicle_names() if (own := own_params(name))}


def config_vehicle_params(config: dict):
    """The parameter set of `config["vehicle"]`: the body `config["body"]` and its own
    parameters `config["vehicle_params"][vehicle]` where the config has them
    (`vehicle_params`); ConfigError naming the keys when they do not suit the vehicle."""
    from cvdrake.diagrams.config import ConfigError

    name = config["vehicle"]
    try:
        return vehicle_params(name, body_from_table(config["body"]),
                              config.get("vehicle_params", {}).get(name, {}))
    except ValueError as err:
        raise ConfigError(f"vehicle '{name}' cannot fly body.m = {config['body']['m']:g} kg "
                          f"with its vehicle_params.{name}: {err} (set body.m and body.J, or "
                          f"vehicle_params.{name}, for it)") from None


def own_body(name: str):
    """The RigidBodyParams (m, J, g, drag) vehicle `name` flies with by default."""
    from cvdrake.params import RigidBodyParams

    default = vehicle_spec(name).params_class()
    return default if isinstance(default, RigidBodyParams) else default.body


def body_table(body) -> dict:
    """A RigidBodyParams as a scenario's `body` config table: m [kg], J [kg m^2] (its
    diagonal where J is diagonal, else 3x3), g [m/s^2], k_t, k_r."""
    table = body.as_dict()
    J = np.asarray(body.J, dtype=float)
    if np.allclose(J, np.diag(np.diag(J))):
        table["J"] = [float(v) for v in np.diag(J)]
    return table


def body_from_table(table: dict) -> dict:
    """A `body` config table as RigidBodyParams fields (J through `as_matrix`: a number, a
    diagonal or a 3x3)."""
    from cvdrake.diagrams.config import as_matrix

    out = dict(table)
    out["J"] = as_matrix(table["J"], 3, "body.J")
    return out


def model_error_table(applies_to: str, mass_scale: float = 1.0, inertia_scale=(1.0, 1.0, 1.0)):
    """A scenario's `model_error` config table: factors on the mass and the inertia's axes
    of the side `applies_to` names ("plant" or "controller"; `model_error_bodies`)."""
    return {"applies_to": applies_to, "mass_scale": float(mass_scale),
            "inertia_scale": [float(v) for v in inertia_scale]}


def model_error_bodies(body, table: dict) -> tuple:
    """(flown, model): the RigidBodyParams of the plant and of the controllers' model under
    a `model_error` config table: the side its `applies_to` names is `body` with the mass
    times `mass_scale` and the inertia S J S, S = diag(sqrt(`inertia_scale`))
    (`RigidBodyParams.scaled`, the model error of §4.5); the other side is `body`."""
    scaled = body.scaled(table["mass_scale"], table["inertia_scale"])
    return (scaled, body) if table["applies_to"] == "plant" else (body, scaled)


def body_follows_vehicle(defaults: dict, config: dict) -> dict:
    """Scenario `dependent_defaults`: the `body` table defaults to the body of the vehicle
    `config` chooses, so `--set vehicle=quadrotor` flies the quadrotor's own body and the
    recorded config says so."""
    defaults["body"] = body_table(own_body(config["vehicle"]))
    return defaults


class VehicleDiagram(Diagram):
    """A vehicle block (see the module doc for its ports); build with `make_vehicle`.

    Attributes: `vehicle_name`, `model` (the VehicleModel of its allocation), `body`
    (RigidBodyParams), `plant` (the RigidBodyPlant), `motors` (QuadrotorActuators or None),
    `compiled` (whether the continuous core runs as a C++-evaluated system), `mixer`,
    `noise` (its sensors' NoiseProfile).
    """

    def __init__(self, name, params=None, *, noise=None, failed_rotor=None, failure_time=0.0,
                 compiled=False, mixer="priority", **options):
        Diagram.__init__(self)
        profile = noise or NoiseProfile()
        self.noise = profile
        if mixer not in MIXERS:
            raise ValueError(f"vehicle mixer must be one of {', '.join(MIXERS)}, got {mixer!r}")
        self.mixer = mixer
        self.vehicle_name = name
        self.model = vehicle_spec(name).build(params, **options)
        model = self.model
        if failed_rotor is not None and not model.has_rotor_motors:
            raise ValueError(f"vehicle {name!r} has no rotor motors to fail")
        if model.failed_rotor is not None:
            if failed_rotor is not None and failed_rotor != model.failed_rotor:
                raise ValueError(f"vehicle {name!r} flies without rotor {model.failed_rotor} "
                                 f"from the start; choose the rotor with its option 'failed'")
            failed_rotor, failure_time = model.failed_rotor, 0.0
        self.body = model.body
        self.compiled = bool(compiled)
        self._core = self._build_core(failed_rotor, failure_time)
        core_system = compile_system(self._core, name="core (compiled)") if compiled \
            else self._core

        builder = DiagramBuilder()
        core = builder.AddNamedSystem("core", core_system)
        self._core_in_diagram = core
        if model.allocation_outside_core:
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
        # the random sources draw their seeds in this order: IMU, IPS, motor speeds, and
        # last the gyro bias (so that setting one leaves the others' draws as they were)
        sensors = add_rigid_body_sensors(builder, core.GetOutputPort("state"), profile)
        motor_sensors = {} if self.motors is None else add_motor_sensors(
            builder, core.GetOutputPort("motor_speeds"), model.params, profile)
        if profile.has_gyro_bias:
            sensors["imu_rates"] = add_gyro_bias(builder, sensors["imu_rates"], profile)
        for sensor, port in sensors.items():
            builder.ExportOutput(port, sensor)
        if self.motors is not None:
            builder.ExportOutput(core.GetOutputPort("pwm"), "pwm")
            builder.ExportOutput(core.GetOutputPort("rotor_forces"), "rotor_forces")
            for sensor, port in motor_sensors.items():
                builder.ExportOutput(port, sensor)
        builder.BuildInto(self)
        self.set_name(f"vehicle {name}")

    def logical_parts(self):
        """The block in a logical diagram (`cvdrake.diagrams.picture.logical_graph`): the
        model's actuator chain (`VehicleModel.actuator_chain`, from ``thrust_torque``), the
        rigid body, the IMU and IPS, the motor speed and thrust sensors with rotor motors,
        and each sensor's noise where the profile has it, in one box."""
        from cvdrake.diagrams.picture import LogicalParts, noise_label, wrapped

        chain = self.model.actuator_chain or ("input map",)
        stages = [f"stage {k + 1}" for k in range(len(chain))]
        nodes = {stage: wrapped(text) for stage, text in zip(stages, chain)}
        nodes["rigid_body"] = f"rigid body\nm = {float(self.body.m):.4g} kg"
        nodes["imu"], nodes["ips"] = "IMU\nattitude, rates", "IPS\nposition, velocity"
        edges = [(a, b, "") for a, b in zip(stages, stages[1:])]
        edges += [(stages[-1], "rigid_body", "thrust, torques"), ("rigid_body", "imu", "state"),
                  ("rigid_body", "ips", "state")]
        outputs = {"thrust_torque_achieved": stages[-1], "vehicle_input": stages[0]}
        # (sensor, its noise channel, the noise node: its sources' name, `noise_node`)
        sensors = [("imu", "imu_rates", "imu noise"), ("ips", "ips_position", "ips noise")]
        if self.motors is not None:
            motors = next((s for s, text in zip(stages, chain) if "motors" in text), stages[-1])
            nodes["thrust_sensor"] = "motor speed sensors\nthrust sensor"
            edges.append((motors, "thrust_sensor", "motor speeds"))
            outputs.update(motor_speeds="thrust_sensor", thrust_sensor="thrust_sensor",
                           pwm=next((s for s, t in zip(stages, chain) if "pwm" in t), motors),
                           rotor_forces=motors)
            sensors.append(("thrust_sensor", "motor_speeds", "motor_speeds noise"))
        for sensor, channel, source in sensors:
            if self.noise.noise(channel) is not None:
                nodes[source] = noise_label(source)
                edges.append((source, sensor, "noise"))
        if self.noise.has_gyro_bias:
            nodes["gyro_bias noise"] = noise_label("gyro_bias noise")
            edges.append(("gyro_bias noise", "imu", "noise"))
        for port in (self.get_output_port(i).get_name() for i in range(self.num_output_ports())):
            for prefix in ("imu", "ips"):
                if port.startswith(prefix + "_"):
                    outputs[port] = prefix
        return LogicalParts(nodes, edges, "rigid_body", {"thrust_torque": stages[0]}, outputs,
                            {node: f"vehicle {self.vehicle_name}" for node in nodes})

    def _allocator(self):
        model = self.model
        # with rotor motors, the pwm saturation holds the limits: no clipping before it
        return AllocatorSystem(model, clip=not model.has_rotor_motors,
                               priority=self.mixer == "priority" and model.priority_mixer)

    def _build_core(self, failed_rotor, failure_time):
        """(allocation ->) (motors ->) input map -> rigid body: the continuous part. An
        allocation outside it leaves the input ``vehicle_command``."""
        model = self.model
        builder = DiagramBuilder()
        self.plant = builder.AddNamedSystem("rigid_body", RigidBodyPlant(model.body))
        allocator = None
        if model.allocation_outside_core:
            split = builder.AddNamedSystem("vehicle_command", PassThrough(model.num_inputs))
            builder.ExportInput(split.get_input_port(), "vehicle_command")
            allocated = split.get_output_port()
        else:
            allocator = builder.AddNamedSystem("allocation", self._allocator())
            builder.ExportInput(allocator.get_input_port(0), "thrust_torque")
            allocated = allocator.get_output_port(0)
        self.motors = None
        if model.has_rotor_motors:
            self.motors = builder.AddNamedSystem(
                "motors", QuadrotorActuators(model.params, failed_rotor=failed_rotor,
                                             failure_time=failure_time))
            forces = allocated
            to_rotors = model.rotor_selector()
            if not np.array_equal(to_rotors, np.eye(4)):
                expand = builder.AddNamedSystem("working_rotors", MatrixGain(to_rotors))
                builder.Connect(forces, expand.get_input_port())
                forces = expand.get_output_port()
            builder.Connect(forces, self.motors.get_input_port(0))
            input_map = builder.AddNamedSystem("input_map",
                                               InputMapSystem(model.rotor_map_model()))
            applied = self.motors.GetOutputPort("rotor_forces")
            for port in ("pwm", "rotor_forces", "motor_speeds"):
                builder.ExportOutput(self.motors.GetOutputPort(port), port)
        else:
            input_map = builder.AddNamedSystem("input_map", InputMapSystem(model))
            applied = allocated
        builder.Connect(applied, input_map.get_input_port(0))
        if allocator is not None and model.needs_state:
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

    def actuator_limits(self):
        """Where the actuators saturate: (port name, lower, upper, active) for
        `cvdrake.diagrams.metrics.saturation_fraction`. With rotor motors the pwm commands
        in [pwm_floor, pwm_cap] (a failed rotor inactive); otherwise the vehicle inputs in the
        model's limits."""
        if self.motors is not None:
            params = self.motors.params
            active = np.array([self.motors.failed_rotor != i + 1 for i in range(4)])
            return "pwm", np.full(4, params.pwm_floor), np.full(4, params.pwm_cap), active
        return "vehicle_input", self.model.lower, self.model.upper, None

    def set_state(self, root_context, x0, thrust_torque=None):
        """Set the rigid-body state to `x0` (18) and, with motor dynamics, the motor speeds
        to the steady state of the command `thrust_torque` (default: hover), so an open-loop
        hover starts in equilibrium. `root_context` is the context of the enclosing Diagram."""
        self._core_in_diagram.GetMyMutableContextFromRoot(root_context).SetContinuousState(
            self.core_state(x0, thrust_torque))

    def motor_state_offset(self) -> int | None:
        """Where the motor speeds (4) sit in the core's continuous state (`core_state`);
        None without motor dynamics."""
        if self.motors is None or not self.motors.dynamic:
            return None
        core_ctx = self._core.CreateDefaultContext()  # finite but for the marked speeds
        self._core.GetMutableSubsystemContext(self.motors, core_ctx).SetContinuousState(
            np.full(4, np.nan))
        return int(np.flatnonzero(np.isnan(
            core_ctx.get_continuous_state_vector().CopyToVector()))[0])

    def core_state(self, x0, thrust_torque=None):
        """The continuous state of the core for the rigid-body state `x0` (18) with the
        motors (if dynamic) at the steady state of `thrust_torque` (default: hover)."""
        core_ctx = self._core.CreateDefaultContext()
        self._core.GetMutableSubsystemContext(self.plant, core_ctx).SetContinuousState(
            np.asarray(x0, dtype=float))
        if self.motors is not None and self.motors.dynamic:
            body = self.body
            u_rb = (np.array([body.m * body.g, 0.0, 0.0, 0.0]) if thrust_torque is None
                    else np.asarray(thrust_torque, dtype=float))
            forces = self.model.rotor_selector() @ np.asarray(self.model.allocate(u_rb),
                                                              dtype=float)
            motors = self.motors
            speeds = [0.0 if (motors.failed_rotor == i + 1 and motors.failure_time <= 0)
                      else motors.speed_for_force(f) for i, f in enumerate(forces)]
            self._core.GetMutableSubsystemContext(motors, core_ctx).SetContinuousState(speeds)
        return core_ctx.get_continuous_state_vector().CopyToVector()


def make_vehicle(name: str, params=None, *, noise: NoiseProfile | None = None,
                 failed_rotor: int | None = None, failure_time: float = 0.0,
                 compiled: bool = False, mixer: str = "priority", **options) -> VehicleDiagram:
    """The vehicle block of the registered vehicle `name` (see the module doc for its ports).

    `params`: the vehicle's parameter set (its spec's `params_class`: RigidBodyParams for
    the satellite, QuadrotorParams, UnderwaterParams, TailsitterParams; default its
    defaults). `noise`: a NoiseProfile (default none). `options`: the model's own options
    (e.g. `free_stream=True` for the tailsitter, `failed=3` or `free_axis="tau_x"` for
    quadrotor-3rotor). Vehicles with rotor motors: `failed_rotor` (1..4) fails at
    `failure_time` [s] (the allocation does not know). `compiled`: run the continuous core
    as one C++-evaluated system. `mixer` (models with a priority mixer): "priority" keeps
    torques and gives way on thrust when rotors would saturate, "clip" applies the plain
    allocation and lets the actuators saturate.
    """
    return VehicleDiagram(name, params, noise=noise, failed_rotor=failed_rotor,
                          failure_time=failure_time, compiled=compiled, mixer=mixer, **options)
