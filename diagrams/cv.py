"""The chapter-4 loop as one Diagram: a C_V vehicle following a space curve under the
path-following controller (4.23) (`cvdrake.controllers.cv`).

    truth: RigidBodyPlant (SO(3), the true body; §4.5) or a vehicle block
           (`cvdrake.diagrams.vehicles`: allocation, actuators, input map, rigid body)
      -> the measured (Phi, Omega, chi, chi'): with `measurement="state"` the true state
         through the Euler chart (`EulerStateFromRigidBody`); with "sensors" (vehicle
         blocks) the IMU's angles and rates (1 kHz) and the IPS's position and velocity
         (100 Hz), with the block's noise
      -> law (4.23) sampled every `period` s (continuous with `period=None`), reading
         zeta = (u_t, u_t') from the controller's own integrators (`augmented=
         "integrators"`) or from the thrust sensor (`"thrust-sensor"`: thrust from the
         measured motor speeds and its backward difference, §4.6.3)
      -> w = (u_d, tau) held -> the integrators (4.12): zeta1'' = u_d -> (u_t = zeta1, tau)
      -> truth.

The truth is the SO(3) model, the law's model the Euler chart (4.13): two independent
routes, which agree wherever the chart does (`tests/cvdrake/test_plants.py`). The law's
model may carry other parameters than the truth (the model error of §4.5).

Two engines build the same loop (`build_cv_loop(..., engine=)`): "reference", the systems
above in a Diagram, and "fast" (`cvdrake.diagrams.fast_cv.SampledCVLoop`: the law at 1 kHz,
the truth, the integrators and the sensors in one float-only system, its noise from the
same seeded sources), equal at the sample times to the accuracy of its RK4 steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer

from cvdrake.compiled import compile_system
from cvdrake.params import RigidBodyParams
from cvdrake.paths import Path
from cvdrake.plants import (
    RIGID_BODY_STATE,
    RIGID_BODY_STATE_NAMES,
    EulerStateFromRigidBody,
    RigidBodyPlant,
)
from cvdrake.sensors import IMU_PERIOD
from cvdrake.signals import Concatenate
from cvdrake.tfl import DynamicExtension
from cvdrake.controllers.cv import EXTENSION
from cvdrake.diagrams.fast import BLOCK, ENGINES, check_log_period, on_engine
from cvdrake.diagrams.fast_cv import SampledCVLoop
from cvdrake.diagrams.monitor import Bound, body_rate_bound
from cvdrake.diagrams.sensors import add_vehicle_noise_sources
from cvdrake.diagrams.simulation import simulate_config
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import VehicleDiagram

__all__ = ["CVLoop", "build_cv_loop", "fly_cv_loop", "cv_bounds", "hover_thrust",
           "MEASUREMENTS", "AUGMENTED",
           "EXTENDED_STATE_NAMES", "TRANSFORMED_NAMES", "W_NAMES"]

EXTENDED_STATE_NAMES = ["phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz",
                        "zeta1", "zeta2"]
W_NAMES = ["u_d", "tau_p", "tau_q", "tau_r"]
TRANSFORMED_NAMES = ["xi11", "xi12", "xi13", "xi14", "xi21", "xi22", "xi23", "xi24",
                     "eta11", "eta12", "eta13", "eta14", "eta21", "eta22"]


@dataclass
class CVLoop:
    """The built loop: the Diagram, its parts and how to start it. On the fast engine
    `truth` is the `SampledCVLoop` (its ``state`` port the true state), `controller` the
    reference law it runs (not in the Diagram) and `extension` None."""

    diagram: object
    truth: object
    controller: object
    extension: object
    path: Path
    engine: str = "reference"
    engine_note: str | None = None  # why not the engine asked for (None: it runs)

    def set_state(self, context, x_rb, thrust, thrust_rate=0.0):
        """Start the truth at the rigid-body state `x_rb` (18; a vehicle's motors at the
        steady state of the thrust) and the controller's integrators at the thrust
        `thrust` [N] and its rate [N/s]."""
        if self.engine == "fast":
            self.truth.set_state(context, x_rb, thrust, thrust_rate)
            return
        if isinstance(self.truth, VehicleDiagram):
            self.truth.set_state(context, x_rb, np.array([thrust, 0.0, 0.0, 0.0]))
        else:
            self.truth.GetMyMutableContextFromRoot(context).SetContinuousState(x_rb)
        self.extension.GetMyMutableContextFromRoot(context).SetContinuousState(
            [thrust, thrust_rate])

    def kernel_state(self, x_rb, thrust, thrust_rate=0.0):
        """The fast kernel's state as `set_state` sets it (the start of a batched run,
        `cvdrake.diagrams.batch`); fast engine only."""
        return self.truth.kernel.initial_state(x_rb, thrust, thrust_rate)


MEASUREMENTS = ("state", "sensors")
AUGMENTED = ("integrators", "thrust-sensor")


def build_cv_loop(path: Path, controller, *, body: RigidBodyParams | None = None,
                  vehicle: VehicleDiagram | None = None, measurement="state",
                  augmented="integrators", log_period=0.01, engine="reference",
                  input_map=None, names=None, substeps=None):
    """The loop of the module doc around `controller` (`cv_path_following(path, ...)`):
    the truth `vehicle` (a VehicleDiagram), else a rigid body of `body` (default: the §4.5
    body); `measurement` in MEASUREMENTS, `augmented` in AUGMENTED (module doc). Returns
    (CVLoop, Logs). Logs: ``state`` (18, the truth), ``extended`` (14, the law's input),
    ``transformed`` (14: xi1, xi2, eta1, eta2 chains), ``w`` (4), ``thrust_torque`` (4,
    the command) and with a vehicle block its actuator port (``pwm`` with rotor motors, else
    ``vehicle_input``; `VehicleDiagram.actuator_limits`) and with rotor motors
    ``rotor_forces`` (4) [N]. `engine`: "reference" or "fast" (module doc; the reference
    where the fast one cannot run the configuration, the CVLoop's `engine_note` saying why:
    `cvdrake.diagrams.fast.on_engine`).
    `input_map` (4, m): the truth's (u_t, tau) from the law's m inputs after the
    integrators (u_t, then the torques it commands; default the identity, chapter 5:
    `cvdrake.controllers.fault_tolerant.ft_input_map`); `names`: (transformed, w) column
    names of the logs (default chapter 4's); `substeps`: the fast engine's RK4 steps per
    1 ms sample (`CVLoopKernel`; default `cvdrake.diagrams.fast.sample_substeps`)."""
    if engine not in ENGINES:
        raise ValueError(f"build_cv_loop: engine must be one of {', '.join(ENGINES)}, got "
                         f"{engine!r}")
    if measurement not in MEASUREMENTS or augmented not in AUGMENTED:
        raise ValueError(f"build_cv_loop: measurement must be one of {MEASUREMENTS} and "
                         f"augmented one of {AUGMENTED}, got {measurement!r}, {augmented!r}")
    if vehicle is None and (measurement != "state" or augmented != "integrators"):
        raise ValueError("build_cv_loop: sensors and the thrust sensor need a vehicle block")
    if augmented == "thrust-sensor" and vehicle.motors is None:
        raise ValueError(f"build_cv_loop: the {vehicle.vehicle_name} has no motor speed "
                         "sensors for the thrust")
    m = len(controller.tfl.relative_degree)
    input_map = np.eye(4) if input_map is None else np.asarray(input_map, float)
    if input_map.shape != (4, m):
        raise ValueError(f"build_cv_loop: input_map must be (4, {m}) for a law of {m} "
                         f"inputs, got {input_map.shape}")
    names = (TRANSFORMED_NAMES, W_NAMES) if names is None else names
    (loop, logs), _, loop_note = on_engine(
        engine, lambda: _build_fast(path, controller, body, vehicle, measurement, augmented,
                                    log_period, input_map, names, substeps),
        lambda: _build_reference(path, controller, body, vehicle, measurement, augmented,
                                 log_period, input_map, names))
    loop.engine_note = loop_note
    return loop, logs


def _build_reference(path, controller, body, vehicle, measurement, augmented, log_period,
                     input_map, names):
    """The reference engine's loop (module doc)."""
    m = len(controller.tfl.relative_degree)
    builder = DiagramBuilder()
    if vehicle is None:
        # the continuous parts evaluated in C++ (their symbolic forms): the integrator calls
        # them several times per sample
        truth = builder.AddNamedSystem("rigid_body", compile_system(RigidBodyPlant(body)))
    else:
        truth = builder.AddNamedSystem("vehicle", vehicle)
    if measurement == "state":
        chart = builder.AddNamedSystem("euler_state", EulerStateFromRigidBody())
        builder.Connect(truth.GetOutputPort("state"), chart.get_input_port())
        measured = chart.get_output_port()
    else:
        mux = builder.AddNamedSystem("measured_state", Multiplexer([3, 3, 3, 3]))
        for i, port in enumerate(("imu_euler", "imu_rates", "ips_position", "ips_velocity")):
            builder.Connect(truth.GetOutputPort(port), mux.get_input_port(i))
        measured = mux.get_output_port(0)
    builder.AddNamedSystem("path_following", controller)
    # compiled for a sampled law; a continuous law reads zeta directly, and the compiled
    # system reports zeta as depending on w (its one output carries the torques through)
    integrators = DynamicExtension([EXTENSION[0]] + [0] * (m - 1))
    extension = builder.AddNamedSystem("thrust_integrators", integrators if
                                       controller.period is None else
                                       compile_system(integrators))
    builder.Connect(controller.GetOutputPort("input"), extension.get_input_port(0))
    command = extension.GetOutputPort("u")
    if not np.array_equal(input_map, np.eye(4)):
        to_truth = builder.AddNamedSystem("input_map", MatrixGain(input_map))
        builder.Connect(command, to_truth.get_input_port())
        command = to_truth.get_output_port()
    builder.Connect(command, truth.GetInputPort("thrust_torque"))
    state = builder.AddNamedSystem("extended_state", Concatenate([12, 2]))
    builder.Connect(measured, state.get_input_port(0))
    builder.Connect(extension.GetOutputPort("zeta") if augmented == "integrators"
                    else truth.GetOutputPort("thrust_sensor"), state.get_input_port(1))
    builder.Connect(state.get_output_port(0), controller.GetInputPort("state"))
    logs = _logs(builder, truth, state.get_output_port(0), controller, command, vehicle,
                 names, log_period)
    diagram = builder.Build()
    diagram.set_name("C_V path following (chapter 4)")
    return CVLoop(diagram, truth, controller, extension, path), logs


def _logs(builder, truth, extended, law, thrust_torque, vehicle, names, log_period):
    """The Logs of `build_cv_loop` from the truth's ports, the law's input `extended`, the
    law's (or the fast loop's) ports and the command `thrust_torque`, with the column
    `names` (transformed, w)."""
    logs = Logs()
    logs.add(builder, "state", truth.GetOutputPort("state"), RIGID_BODY_STATE_NAMES,
             log_period)
    logs.add(builder, "extended", extended, EXTENDED_STATE_NAMES, log_period)
    logs.add(builder, "transformed", law.GetOutputPort("transformed"), list(names[0]),
             log_period)
    logs.add(builder, "w", law.GetOutputPort("input"), list(names[1]), log_period)
    logs.add(builder, "thrust_torque", thrust_torque, ["u_t", "tau_x", "tau_y", "tau_z"],
             log_period)
    if vehicle is not None:  # what saturates: the pwm, or the vehicle's own inputs
        port = vehicle.actuator_limits()[0]
        size = truth.GetOutputPort(port).size()
        logs.add(builder, port, truth.GetOutputPort(port),
                 [f"{port}{k + 1}" for k in range(size)], log_period)
        if vehicle.motors is not None:
            logs.add(builder, "rotor_forces", truth.GetOutputPort("rotor_forces"),
                     ["f1", "f2", "f3", "f4"], log_period)
    return logs


def _build_fast(path, controller, body, vehicle, measurement, augmented, log_period,
                input_map, names, substeps):
    """The fast engine's loop (module doc), its noise sources created in the vehicle
    block's order (IMU, IPS, motor speeds) so a seed draws the same noise."""
    check_log_period(log_period)
    truth = vehicle if vehicle is not None else RigidBodyPlant(body)
    builder = DiagramBuilder()
    # every source the vehicle block has draws its seed, whether the loop reads it or not
    sources = {} if vehicle is None else {
        f"{'motor' if name == 'motor_speeds' else name}_noise": port
        for name, port in add_vehicle_noise_sources(builder, vehicle.noise,
                                                    vehicle.motors is not None,
                                                    BLOCK * IMU_PERIOD).items()}
    used = {"imu_noise": measurement == "sensors", "ips_noise": measurement == "sensors",
            "motor_noise": augmented == "thrust-sensor"}
    loop = SampledCVLoop(truth, controller, measurement=measurement, augmented=augmented,
                         noise={name for name in sources if used[name]},
                         input_map=input_map, substeps=substeps)
    builder.AddNamedSystem("cv_loop", loop)
    for name, port in sources.items():
        if used[name]:
            builder.Connect(port, loop.GetInputPort(name))
    logs = _logs(builder, loop, loop.GetOutputPort("extended"), loop,
                 loop.GetOutputPort("thrust_torque"), vehicle, names, log_period)
    diagram = builder.Build()
    diagram.set_name("C_V path following (chapter 4, fast engine)")
    return CVLoop(diagram, loop, controller, None, path, engine="fast"), logs


def hover_thrust(body: RigidBodyParams, euler) -> float:
    """The thrust [N] that holds the altitude at the attitude `euler`: m g / (cos phi
    cos theta)."""
    return body.m * body.g / (np.cos(euler[0]) * np.cos(euler[1]))


def cv_bounds(path: Path) -> tuple:
    """The divergence bounds of a chapter-4 or -5 loop on its logged state: the distance to
    `path` beyond 10 m, the speed beyond 20 m/s, the body rate."""
    within = path.distance_check(10.0)
    return (Bound("distance to the path", "m", 10.0,
                  lambda x: np.array([within(point) for point in x[:, RIGID_BODY_STATE["chi"]]])),
            Bound("speed", "m/s", 20.0,
                  lambda x: np.linalg.norm(x[:, RIGID_BODY_STATE["v"]], axis=1)),
            body_rate_bound())


def fly_cv_loop(config, path: Path, controller, x0, thrust, *, seed=0, progress=None,
                label="", **options):
    """Build (`build_cv_loop`, `options` its keywords) and simulate a chapter-4 or -5 loop
    by a scenario's resolved `config` (its `duration`, `integrator`, `log_period`,
    `engine`) from the rigid-body state `x0` (18) with the law's integrators at `thrust`
    [N], within `cv_bounds`: (CVLoop, series, the engine that ran, why not the one asked
    for or None); a run that stops says which engine ran (`err.engine`,
    `err.engine_note`)."""
    loop, logs = build_cv_loop(path, controller, engine=config["engine"],
                               log_period=config["log_period"], **options)
    series = simulate_config(loop.diagram, logs, config,
                             initialize=lambda ctx: loop.set_state(ctx, x0, thrust),
                             bounds=cv_bounds(path), seed=seed, label=label,
                             progress=progress, engine=loop.engine,
                             engine_note=loop.engine_note)
    return loop, series, loop.engine, loop.engine_note
