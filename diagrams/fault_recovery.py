"""A rotor failing in flight, as one Diagram: the chapter-7 cascade flies a planar path on
four rotors, rotor `FAILED_ROTOR` fails, a detector notices it from its motor speed and a
supervisor hands the vehicle to the chapter-5 law, which follows the same path on three.

    vehicle (quadrotor block; the rotor fails at `failure_time`)
      -> IPS, IMU -> cascade (§7.2 path following, 100 Hz; class-C_R inner loop, 1 kHz)
                     -> nominal (u_t, tau) ------------------------------------+
      -> IMU angles and rates, IPS + zeta -> chapter-5 law (5.11), 1 kHz -> w --+-> switch
      -> pwm sent, motor speeds measured -> RotorFailureDetector -> rotor ------+     |
    vehicle <- (u_t, tau) <--------------------------------------------------------+

The switch (`FaultTolerantSwitch`) carries the chapter-5 law's thrust integrators and
starts them at the nominal thrust when it switches; both laws run throughout (the one not
in command is computed and ignored).

`engine`: "reference" (the Diagram above) or "fast" (`cvdrake.diagrams.fast_recovery`:
the same loop in one kernel, its noise drawn from the same sources in the same order; the
reference where the fast engine cannot run the configuration, with the loop's
`engine_note` saying why).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer

from cvdrake.controllers.cv import speed_profile
from cvdrake.controllers.fault_tolerant import (
    FAILED_ROTOR,
    FT_TRANSFORMED_NAMES,
    FaultTolerantSwitch,
    fault_tolerant_path_following,
    ft_input_map,
)
from cvdrake.controllers.position import PathFollowingController
from cvdrake.fault_detection import RotorFailureDetector
from cvdrake.paths import Path
from cvdrake.plants import RIGID_BODY_STATE_NAMES
from cvdrake.scalar import cos
from cvdrake.sensors import IMU_PERIOD
from cvdrake.signals import Concatenate
from cvdrake.diagrams.attitude import attitude_controller
from cvdrake.diagrams.cascade import INNER_LAW, add_cascade
from cvdrake.diagrams.cv import EXTENDED_STATE_NAMES
from cvdrake.diagrams.fast import BLOCK, check_log_period, on_engine
from cvdrake.diagrams.fast_recovery import SampledFaultRecovery
from cvdrake.diagrams.sensors import add_vehicle_noise_sources
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import make_vehicle

__all__ = ["FaultRecoveryLoop", "build_fault_recovery_loop", "sinusoid_in_space",
           "LAW_PERIOD"]

LAW_PERIOD = 0.001  # s: the chapter-5 law's and the switch's samples (the IMU's rate)


def sinusoid_in_space(amplitude, wavenumber, height, domain, center=(0.0, 0.0)) -> Path:
    """The planar `Path.sinusoid(amplitude, wavenumber, center=center)` at the height z =
    `height` [m] (z down) as a space curve over x in `domain` (`Path.graph`), for the
    chapter-5 law."""
    a, b = float(amplitude), float(wavenumber)
    c1, c2 = float(center[0]), float(center[1])
    return Path.graph(lambda q: c2 + a * cos(b * (q - c1)), lambda q: 0.0 * q + height,
                      domain, name=f"sinusoid ({a:g} cos {b:g} x) at z = {height:g} m")


@dataclass
class FaultRecoveryLoop:
    """The built loop: its Diagram, the vehicle block, the cascade, the chapter-5 law, the
    detector, the switch, the planar path (cascade) and the space curve (chapter-5 law),
    the engine that runs it and why not the one asked for (None: it runs). On the fast
    engine `vehicle` is the `SampledFaultRecovery` (its ``state`` port the true state),
    `cascade` and `switch` None, `law` and `detector` the reference systems it runs (not
    in the Diagram)."""

    diagram: object
    vehicle: object
    cascade: object
    law: object
    detector: object
    switch: object
    path: Path
    space_path: Path
    engine: str = "reference"
    engine_note: str | None = None

    def set_state(self, root_context, x0):
        """Start the vehicle at the rigid-body state `x0` (18; motors at hover) and the
        cascade's held command at it (the switch starts in nominal mode)."""
        if self.engine == "fast":
            self.vehicle.set_state(root_context, x0)
            return
        self.cascade.set_state(root_context, x0)


def build_fault_recovery_loop(path: Path, height: float, speed: float, quad, *,
                              space_path: Path, noise=None, failure_time: float,
                              detector=None, attitude=None, log_period=0.01,
                              engine="reference"):
    """The loop of the module doc on the planar `path` at the height `height` [m] (z down) and
    `speed` [m/s], `space_path` the same curve in space (`sinusoid_in_space`), for the
    quadrotor `quad` (QuadrotorParams; reversible rotors for the chapter-5 law) with sensor
    `noise` (NoiseProfile), rotor `FAILED_ROTOR` failing at `failure_time` [s]. `detector`:
    keywords of `RotorFailureDetector`; `attitude`: the cascade's inner law as an attitude
    config table (`cvdrake.diagrams.cascade.INNER_LAW` by default). Returns
    (FaultRecoveryLoop, Logs). Logs: ``state`` (18), ``rotor_forces``, ``pwm``,
    ``motor_speeds`` (measured), ``residuals`` (4, the detector's), ``mode`` (1),
    ``declared_at`` (1, the detector's), ``residual_peak`` (1, the detector's),
    ``switched_at`` (1, the switch's; -1 before), ``thrust_torque`` (4, the vehicle's
    command), ``extended`` (14, the chapter-5 law's input), ``transformed`` (12, its chain
    coordinates). `engine`: module doc."""
    (loop, logs), running, note = on_engine(
        engine, lambda: _build_fast(path, height, speed, quad, space_path, noise, failure_time,
                                    detector, attitude, log_period),
        lambda: _build_reference(path, height, speed, quad, space_path, noise, failure_time,
                                 detector, attitude, log_period))
    loop.engine, loop.engine_note = running, note
    return loop, logs


def _parts(path, height, speed, quad, space_path, detector):
    """(the chapter-5 law, the detector, the path-following outer loop, its heading)."""
    law = fault_tolerant_path_following(
        space_path, quad=quad, body=quad.body, path_reference=speed_profile([(0.0, speed)]),
        period=LAW_PERIOD)
    lam = path.closest_parameter(np.zeros(2))
    tangent = path.sigma(lam)[1]
    heading = np.array([tangent[1], -tangent[0], 0.0]) / np.linalg.norm(tangent)
    outer = PathFollowingController(path, speed=speed, height_z=height, body=quad.body,
                                    heading=heading, heading_mode="velocity")
    return law, RotorFailureDetector(quad, **(detector or {})), outer, heading


def _build_fast(path, height, speed, quad, space_path, noise, failure_time, detector,
                attitude, log_period):
    """The fast engine's loop (module doc), its noise sources created in the vehicle
    block's order (IMU, IPS, motor speeds) so a seed draws the same noise."""
    check_log_period(log_period)
    vehicle = make_vehicle("quadrotor", quad, noise=noise, failed_rotor=FAILED_ROTOR,
                           failure_time=failure_time)
    law, watch, outer, _ = _parts(path, height, speed, quad, space_path, detector)
    inner = attitude_controller(attitude or INNER_LAW, quad.body)
    builder = DiagramBuilder()
    inputs = {"imu": "noise", "ips": "ips_noise", "motor_speeds": "motor_noise"}
    sources = {inputs[name]: port for name, port in
               add_vehicle_noise_sources(builder, vehicle.noise, motors=True,
                                         block_period=BLOCK * IMU_PERIOD).items()}
    loop = builder.AddNamedSystem("recovery_loop", SampledFaultRecovery(
        vehicle, inner, outer, law, watch, ft_input_map(quad), noise=set(sources)))
    for name, port in sources.items():
        builder.Connect(port, loop.GetInputPort(name))
    logs = _logs(builder, {name: loop.GetOutputPort(name) for name in _LOGGED}, log_period)
    diagram = builder.Build()
    diagram.set_name("rotor failure in flight: cascade -> detector -> chapter-5 law "
                     "(fast engine)")
    return FaultRecoveryLoop(diagram, loop, None, law, watch, None, path, space_path,
                             engine="fast"), logs


_LOGGED = ("state", "rotor_forces", "pwm", "motor_speeds", "residuals", "mode",
           "declared_at", "residual_peak", "switched_at", "thrust_torque", "extended",
           "transformed")


def _logs(builder, ports, log_period) -> Logs:
    """The Logs of `build_fault_recovery_loop` from the ports `_LOGGED` by name."""
    logs = Logs()
    rotors = {name: [f"{prefix}{k}" for k in range(1, 5)] for name, prefix in
              (("rotor_forces", "f"), ("pwm", "pwm"), ("motor_speeds", "w"),
               ("residuals", "r"))}
    names = {"state": RIGID_BODY_STATE_NAMES, **rotors, "mode": ["mode"],
             "declared_at": ["t"], "residual_peak": ["r"], "switched_at": ["t"],
             "thrust_torque": ["u_t", "tau_x", "tau_y", "tau_z"],
             "extended": EXTENDED_STATE_NAMES, "transformed": FT_TRANSFORMED_NAMES}
    for name in _LOGGED:
        logs.add(builder, name, ports[name], list(names[name]), log_period)
    return logs


def _build_reference(path, height, speed, quad, space_path, noise, failure_time, detector,
                     attitude, log_period):
    """The reference engine's loop (module doc)."""
    builder = DiagramBuilder()
    vehicle = make_vehicle("quadrotor", quad, noise=noise, failed_rotor=FAILED_ROTOR,
                           failure_time=failure_time, compiled=True)
    law, watch, outer, _ = _parts(path, height, speed, quad, space_path, detector)
    switch = builder.AddNamedSystem("fault_tolerant_switch", FaultTolerantSwitch(
        ft_input_map(quad), period=law.period))
    parts = add_cascade(builder, outer, vehicle=vehicle,
                        command_in=switch.GetInputPort("nominal"), attitude=attitude)
    builder.Connect(switch.GetOutputPort("thrust_torque"), vehicle.GetInputPort("thrust_torque"))
    builder.AddNamedSystem("fault_tolerant_law", law)
    measured = builder.AddNamedSystem("measured_state", Multiplexer([3, 3, 3, 3]))
    for i, port in enumerate(("imu_euler", "imu_rates", "ips_position", "ips_velocity")):
        builder.Connect(vehicle.GetOutputPort(port), measured.get_input_port(i))
    extended = builder.AddNamedSystem("extended_state", Concatenate([12, 2]))
    builder.Connect(measured.get_output_port(0), extended.get_input_port(0))
    builder.Connect(switch.GetOutputPort("zeta"), extended.get_input_port(1))
    builder.Connect(extended.get_output_port(0), law.GetInputPort("state"))
    builder.Connect(law.GetOutputPort("input"), switch.GetInputPort("fault_tolerant"))
    builder.AddNamedSystem("rotor_failure_detector", watch)
    builder.Connect(vehicle.GetOutputPort("pwm"), watch.GetInputPort("pwm"))
    builder.Connect(vehicle.GetOutputPort("motor_speeds"), watch.GetInputPort("motor_speeds"))
    builder.Connect(watch.GetOutputPort("failed_rotor"), switch.GetInputPort("failed_rotor"))
    ports = {name: vehicle.GetOutputPort(name) for name in
             ("state", "rotor_forces", "pwm", "motor_speeds")}
    ports.update({name: watch.GetOutputPort(name) for name in
                  ("residuals", "declared_at", "residual_peak")})
    ports.update({name: switch.GetOutputPort(name) for name in
                  ("mode", "switched_at", "thrust_torque")})
    ports["extended"] = extended.get_output_port(0)
    ports["transformed"] = law.GetOutputPort("transformed")
    logs = _logs(builder, ports, log_period)
    diagram = builder.Build()
    diagram.set_name("rotor failure in flight: cascade -> detector -> chapter-5 law")
    return FaultRecoveryLoop(diagram, vehicle, parts, law, watch, switch, path,
                             space_path), logs
