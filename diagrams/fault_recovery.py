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
from cvdrake.signals import Concatenate
from cvdrake.diagrams.cascade import add_cascade
from cvdrake.diagrams.cv import EXTENDED_STATE_NAMES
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
    detector, the switch, the planar path (cascade) and the space curve (chapter-5 law)."""

    diagram: object
    vehicle: object
    cascade: object
    law: object
    detector: object
    switch: object
    path: Path
    space_path: Path

    def set_state(self, root_context, x0):
        """Start the vehicle at the rigid-body state `x0` (18; motors at hover) and the
        cascade's held command at it (the switch starts in nominal mode)."""
        self.cascade.set_state(root_context, x0)


def build_fault_recovery_loop(path: Path, height: float, speed: float, quad, *,
                              space_path: Path, noise=None, failure_time: float,
                              detector=None, cascade=None, log_period=0.01):
    """The loop of the module doc on the planar `path` at the height `height` [m] (z down)
    and `speed` [m/s], `space_path` the same curve in space (`sinusoid_in_space`), for
    the quadrotor `quad` (QuadrotorParams; reversible rotors for the chapter-5 law) with
    sensor `noise` (NoiseProfile), rotor `FAILED_ROTOR` failing at `failure_time` [s].
    `detector`: keywords of `RotorFailureDetector`; `cascade`: keywords of `add_cascade`
    (gains). Returns (FaultRecoveryLoop, Logs). Logs: ``state`` (18), ``rotor_forces``,
    ``pwm``, ``motor_speeds`` (measured), ``residuals`` (4, the detector's), ``mode`` (1),
    ``declared_at`` (1, the detector's), ``residual_peak`` (1, the detector's),
    ``switched_at`` (1, the switch's; -1 before),
    ``thrust_torque`` (4, the vehicle's command), ``extended`` (14, the chapter-5 law's
    input), ``transformed`` (12, its chain coordinates)."""
    builder = DiagramBuilder()
    vehicle = make_vehicle("quadrotor", quad, noise=noise, failed_rotor=FAILED_ROTOR,
                           failure_time=failure_time, compiled=True)
    law = fault_tolerant_path_following(
        space_path, quad=quad, body=quad.body, path_reference=speed_profile([(0.0, speed)]),
        period=LAW_PERIOD)
    switch = builder.AddNamedSystem("fault_tolerant_switch", FaultTolerantSwitch(
        ft_input_map(quad), period=law.period))
    lam = path.closest_parameter(np.zeros(2))
    tangent = path.sigma(lam)[1]
    heading = np.array([tangent[1], -tangent[0], 0.0]) / np.linalg.norm(tangent)
    outer = PathFollowingController(path, speed=speed, height_z=height, body=quad.body,
                                    heading=heading, heading_mode="velocity")
    parts = add_cascade(builder, outer, vehicle=vehicle, heading=heading,
                        heading_mode="velocity", command_in=switch.GetInputPort("nominal"),
                        **(cascade or {}))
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
    watch = builder.AddNamedSystem("rotor_failure_detector",
                                   RotorFailureDetector(quad, **(detector or {})))
    builder.Connect(vehicle.GetOutputPort("pwm"), watch.GetInputPort("pwm"))
    builder.Connect(vehicle.GetOutputPort("motor_speeds"), watch.GetInputPort("motor_speeds"))
    builder.Connect(watch.GetOutputPort("failed_rotor"), switch.GetInputPort("failed_rotor"))
    logs = Logs()
    rotors = [f"{name}{k}" for name in ("f", "pwm", "w", "r") for k in range(1, 5)]
    logs.add(builder, "state", vehicle.GetOutputPort("state"), RIGID_BODY_STATE_NAMES,
             log_period)
    for i, (channel, system, port) in enumerate((
            ("rotor_forces", vehicle, "rotor_forces"), ("pwm", vehicle, "pwm"),
            ("motor_speeds", vehicle, "motor_speeds"), ("residuals", watch, "residuals"))):
        logs.add(builder, channel, system.GetOutputPort(port), rotors[4 * i:4 * i + 4],
                 log_period)
    logs.add(builder, "mode", switch.GetOutputPort("mode"), ["mode"], log_period)
    logs.add(builder, "declared_at", watch.GetOutputPort("declared_at"), ["t"], log_period)
    logs.add(builder, "residual_peak", watch.GetOutputPort("residual_peak"), ["r"],
             log_period)
    logs.add(builder, "switched_at", switch.GetOutputPort("switched_at"), ["t"], log_period)
    logs.add(builder, "thrust_torque", switch.GetOutputPort("thrust_torque"),
             ["u_t", "tau_x", "tau_y", "tau_z"], log_period)
    logs.add(builder, "extended", extended.get_output_port(0), EXTENDED_STATE_NAMES,
             log_period)
    logs.add(builder, "transformed", law.GetOutputPort("transformed"), FT_TRANSFORMED_NAMES,
             log_period)
    diagram = builder.Build()
    diagram.set_name("rotor failure in flight: cascade -> detector -> chapter-5 law")
    return FaultRecoveryLoop(diagram, vehicle, parts, law, watch, switch, path,
                             space_path), logs
