"""The chapter-4 loop as one Diagram: a C_V vehicle following a space curve under the
path-following controller (4.23) (`cvdrake.controllers.cv`).

    truth: RigidBodyPlant (SO(3), the vehicle's true body)
      -> the extended state's measured part (Phi, Omega, chi, chi') of the true state
         (`EulerStateFromRigidBody`)
      -> law (4.23) sampled every `period` s (continuous with `period=None`), reading
         zeta = (u_t, u_t') from the controller's own integrators
      -> w = (u_d, tau) held -> the integrators (4.12): zeta1'' = u_d -> (u_t = zeta1, tau)
      -> truth.

The truth is the SO(3) model, the law's model the Euler chart (4.13): two independent
routes, which agree wherever the chart does (`tests/cvdrake/test_plants.py`). The law's
model may carry other parameters than the truth (the model error of §4.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cvdrake.compiled import compile_system
from cvdrake.params import RigidBodyParams
from cvdrake.paths import Path
from cvdrake.plants import EulerStateFromRigidBody, RigidBodyPlant, RIGID_BODY_STATE_NAMES
from cvdrake.signals import Concatenate
from cvdrake.tfl import DynamicExtension
from cvdrake.controllers.cv import EXTENSION
from cvdrake.diagrams.timeseries import Logs

__all__ = ["CVLoop", "build_cv_loop", "hover_thrust", "EXTENDED_STATE_NAMES", "TRANSFORMED_NAMES"]

EXTENDED_STATE_NAMES = ["phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz",
                        "zeta1", "zeta2"]
TRANSFORMED_NAMES = ["xi11", "xi12", "xi13", "xi14", "xi21", "xi22", "xi23", "xi24",
                     "eta11", "eta12", "eta13", "eta14", "eta21", "eta22"]


@dataclass
class CVLoop:
    """The built loop: the Diagram, its parts and how to start it."""

    diagram: object
    truth: object
    controller: object
    extension: object
    path: Path

    def set_state(self, context, x_rb, thrust, thrust_rate=0.0):
        """Start the truth at the rigid-body state `x_rb` (18) and the controller's
        integrators at the thrust `thrust` [N] and its rate [N/s]."""
        self.truth.GetMyMutableContextFromRoot(context).SetContinuousState(x_rb)
        self.extension.GetMyMutableContextFromRoot(context).SetContinuousState(
            [thrust, thrust_rate])


def build_cv_loop(path: Path, controller, *, body: RigidBodyParams | None = None,
                  log_period=0.01):
    """The loop of the module doc around `controller` (`cv_path_following(path, ...)`),
    the truth a rigid body of `body` (default: the §4.5 body); returns (CVLoop, Logs).
    Logs: ``state`` (18, the truth), ``extended`` (14, the law's input), ``transformed``
    (14: xi1, xi2, eta1, eta2 chains), ``w`` (4) and ``thrust_torque`` (4)."""
    builder = DiagramBuilder()
    # the continuous parts evaluated in C++ (their symbolic forms): the integrator calls
    # them several times per sample
    truth = builder.AddNamedSystem("rigid_body", compile_system(RigidBodyPlant(body)))
    chart = builder.AddNamedSystem("euler_state", EulerStateFromRigidBody())
    builder.Connect(truth.GetOutputPort("state"), chart.get_input_port())
    builder.AddNamedSystem("path_following", controller)
    extension = builder.AddNamedSystem("thrust_integrators",
                                       compile_system(DynamicExtension(EXTENSION)))
    builder.Connect(controller.GetOutputPort("input"), extension.get_input_port(0))
    builder.Connect(extension.GetOutputPort("u"), truth.GetInputPort("thrust_torque"))
    state = builder.AddNamedSystem("extended_state", Concatenate([12, 2]))
    builder.Connect(chart.get_output_port(), state.get_input_port(0))
    builder.Connect(extension.GetOutputPort("zeta"), state.get_input_port(1))
    builder.Connect(state.get_output_port(0), controller.GetInputPort("state"))
    logs = Logs()
    logs.add(builder, "state", truth.GetOutputPort("state"), RIGID_BODY_STATE_NAMES,
             log_period)
    logs.add(builder, "extended", state.get_output_port(0), EXTENDED_STATE_NAMES, log_period)
    logs.add(builder, "transformed", controller.GetOutputPort("transformed"),
             TRANSFORMED_NAMES, log_period)
    logs.add(builder, "w", controller.GetOutputPort("input"), ["u_d", "tau_p", "tau_q",
                                                               "tau_r"], log_period)
    logs.add(builder, "thrust_torque", extension.GetOutputPort("u"),
             ["u_t", "tau_x", "tau_y", "tau_z"], log_period)
    diagram = builder.Build()
    diagram.set_name("C_V path following (chapter 4)")
    return CVLoop(diagram, truth, controller, extension, path), logs


def hover_thrust(body: RigidBodyParams, euler) -> float:
    """The thrust [N] that holds the altitude at the attitude `euler`: m g / (cos phi
    cos theta)."""
    return body.m * body.g / (np.cos(euler[0]) * np.cos(euler[1]))
