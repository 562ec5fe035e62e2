"""The rigid body in z-y-x Euler angles, (4.5) with the drag of (5.2).

Derived from the SO(3) model in the project's frame, not copied: `Phi' = M(Phi) Omega`
(4.2), the same `Omega` and translational equations as `RigidBodyPlant`, with `R = R(Phi)`:

    chi'' = g e3 - (u_t / m) R(Phi) e3 - (k_t / m) chi'

(4.5) prints `+(1/m)(...) u_f` in the x and y rows, which contradicts (2.7) in its own
z-down frame; the signs here follow (2.7) (ERRATA 23), and the agreement with
`RigidBodyPlant` is tested.
The chart is singular at theta = +-90 deg: a float or AutoDiffXd evaluation with
cos(theta) < `singularity_cos` (at, or stepped across, the singularity) stops with a
ValueError naming the time and the angle, never with inf/NaN.
"""

import sys

import numpy as np
from pydrake.math import cos
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.params import RigidBodyParams
from cvdrake.plants.ports import declare_state_ports
from cvdrake.plants.rigid_body import (inverse3, rigid_body_parameters,
                                       split_rigid_body_state)
from cvdrake.scalar import as_vector, cross, is_symbolic, value_of
from cvdrake.so3 import euler_rate_map, euler_to_rotation, rotation_to_euler

__all__ = [
    "EulerRigidBodyPlant",
    "EulerRigidBodyPlant_",
    "EULER_STATE_SIZE",
    "euler_state_from_rigid_body",
    "EulerStateFromRigidBody",
    "EulerStateFromRigidBody_",
]

EULER_STATE_SIZE = 12
DEFAULT_SINGULARITY_COS = 1e-6


def euler_state_from_rigid_body(x_rb):
    """12-state `(Phi, Omega, chi, chi')` of an 18-state `RigidBodyPlant` state."""
    R, Omega, chi, v = split_rigid_body_state(x_rb)
    return np.concatenate([rotation_to_euler(R), Omega, chi, v])


# implements: (4.3) (4.5) -- x, y rows signed as in 2.7, ERRATA 23; drag of 5.2
@TemplateSystem.define("EulerRigidBodyPlant_", scope=sys.modules[__name__])
def EulerRigidBodyPlant_(T):
    class Impl(LeafSystem_[T]):
        """Rigid body in Euler angles (4.5), drag of (5.2).

        Input port ``thrust_torque`` (4): (u_t [N], tau [N m]).
        Output port ``state`` (12): [Phi = (phi, theta, psi) [rad], Omega [rad/s],
        chi [m], chi' [m/s]] (inertial, z down). Continuous state: the same 12 numbers.

        Keyword arguments: ``params`` (RigidBodyParams), ``singularity_cos``: the run stops
        when |cos theta| falls below it (default 1e-6).
        """

        def _construct(self, params=None, *, singularity_cos=DEFAULT_SINGULARITY_COS,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = RigidBodyParams() if params is None else params
            if not isinstance(params, RigidBodyParams):
                raise ValueError("EulerRigidBodyPlant: params must be a RigidBodyParams")
            if not 0 < singularity_cos < 1:
                raise ValueError(
                    f"EulerRigidBodyPlant: singularity_cos must be in (0, 1), got {singularity_cos}"
                )
            self.params = params
            self.singularity_cos = float(singularity_cos)
            self._default_body = rigid_body_parameters(params)
            self._body_index = self.DeclareNumericParameter(
                BasicVector_[T](self._default_body))
            self.input_port, self.state_port = declare_state_ports(
                self, T, np.zeros(EULER_STATE_SIZE), "thrust_torque", 4)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, singularity_cos=other.singularity_cos,
                            converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            theta = x[1]
            if not is_symbolic(theta) and value_of(cos(theta)) < self.singularity_cos:
                raise ValueError(
                    f"EulerRigidBodyPlant: pitch theta = {np.degrees(value_of(theta)):.6f} deg "
                    f"at t = {value_of(context.get_time()):.6g} s reached the z-y-x chart "
                    "singularity (theta = +-90 deg); use RigidBodyPlant for such attitudes"
                )
            u = self.input_port.Eval(context)
            body = context.get_numeric_parameter(self._body_index).CopyToVector()
            derivatives.get_mutable_vector().SetFromVector(self.dynamics(x, u, body))

        def set_body(self, context, params: RigidBodyParams):
            """Write the body `params` into this plant's `context` (as
            `RigidBodyPlant.set_body`)."""
            if not isinstance(params, RigidBodyParams):
                raise ValueError("EulerRigidBodyPlant.set_body: params must be a "
                                 "RigidBodyParams")
            context.get_mutable_numeric_parameter(self._body_index).SetFromVector(
                rigid_body_parameters(params))

        def dynamics(self, x, u, body=None):
            """State derivative for state `x` (12) and input `u` = (u_t, tau) (4) of the
            body `body` (a parameter vector, `RIGID_BODY_PARAMETER_NAMES`; default: this
            plant's default)."""
            body = self._default_body if body is None else body
            m, J, g, k_t, k_r = body[0], np.reshape(body[1:10], (3, 3)), body[10], \
                body[11], body[12]
            x = as_vector(x, EULER_STATE_SIZE, "Euler state")
            Phi, Omega, v = x[0:3], x[3:6], x[9:12]
            u_t, tau = u[0], u[1:4]
            Phi_dot = euler_rate_map(Phi) @ Omega
            Omega_dot = inverse3(J) @ (tau - cross(Omega, J @ Omega) - k_r * Omega)
            b3 = euler_to_rotation(Phi)[:, 2]
            v_dot = np.array([0.0, 0.0, g]) - (u_t / m) * b3 - (k_t / m) * v
            return np.concatenate([Phi_dot, Omega_dot, v, v_dot])

    return Impl


EulerRigidBodyPlant = EulerRigidBodyPlant_[None]


@TemplateSystem.define("EulerStateFromRigidBody_", scope=sys.modules[__name__])
def EulerStateFromRigidBody_(T):
    class Impl(LeafSystem_[T]):
        """The Euler-chart state of a rigid body: `euler_state_from_rigid_body`.

        Input port ``state`` (18, `RigidBodyPlant`'s). Output port ``euler_state`` (12):
        (Phi = (phi, theta, psi) [rad] z-y-x, Omega [rad/s], chi [m], chi' [m/s]).
        """

        def _construct(self, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("state", 18)
            self.DeclareVectorOutputPort("euler_state", EULER_STATE_SIZE, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(euler_state_from_rigid_body(self.get_input_port(0).Eval(context)))

    return Impl


EulerStateFromRigidBody = EulerStateFromRigidBody_[None]
