"""The rigid body on SO(3): (2.3), (2.6), (2.7), with the optional linear drag of (5.2).

Frame: inertial z down, gravity `+g e3`, thrust `u_t` along `-R e3` (ERRATA 1):

    R'     = R hat(Omega) - (k_orth / 2) R (R^T R - I)
    J Omega' = tau - Omega x J Omega - k_r Omega
    chi'   = v
    m v'   = m g e3 - u_t R e3 - k_t v

The term with `k_orth` vanishes on SO(3) and pulls a drifting `R` back to it
(`d/dt (R^T R - I) = -k_orth (R^T R - I) + rotation terms`), so numerical drift stays at
the integrator's local error level instead of growing.

The body's numbers (m, J, g, k_t, k_r) are a numeric parameter of the system
(`RIGID_BODY_PARAMETER_NAMES`), read from the Context: a changed body is a changed
Context, not a new system, and the fast engine's kernels take them as data.
"""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.layouts import Layout
from cvdrake.params import RigidBodyParams
from cvdrake.plants.ports import declare_state_ports
from cvdrake.scalar import as_matrix3, as_vector, cross
from cvdrake.so3 import check_rotation, hat

__all__ = [
    "RigidBodyPlant",
    "RigidBodyPlant_",
    "RIGID_BODY_STATE",
    "RIGID_BODY_STATE_SIZE",
    "RIGID_BODY_STATE_NAMES",
    "RIGID_BODY_PARAMETER_NAMES",
    "rigid_body_parameters",
    "inverse3",
    "rigid_body_state",
    "split_rigid_body_state",
]

RIGID_BODY_STATE = Layout([("R", 9), ("Omega", 3), ("chi", 3), ("v", 3)])
"""The rigid body's state (18): R row-major (body to inertial), Omega [rad/s] (body),
chi [m] and v [m/s] (inertial, z down); the columns of every logged ``state`` channel."""
RIGID_BODY_STATE_SIZE = RIGID_BODY_STATE.size()
RIGID_BODY_STATE_NAMES = (
    [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]
    + ["Omega1", "Omega2", "Omega3", "x", "y", "z", "vx", "vy", "vz"]
)
RIGID_BODY_PARAMETER_NAMES = (["m"] + [f"J{i}{j}" for i in range(1, 4) for j in range(1, 4)]
                              + ["g", "k_t", "k_r"])
DEFAULT_ORTHOGONALITY_GAIN = 10.0  # 1/s


def rigid_body_parameters(params: RigidBodyParams) -> np.ndarray:
    """The plant's parameter vector of `params`: [m [kg], J row-major [kg m^2] (9),
    g [m/s^2], k_t [N s/m], k_r [N m s/rad]] (`RIGID_BODY_PARAMETER_NAMES`)."""
    return np.concatenate([[params.m], np.asarray(params.J, float).reshape(9),
                           [params.g, params.k_t, params.k_r]])


def _exactly_zero(e) -> bool:
    """Whether the scalar `e` is an exact 0 that carries nothing (a float 0, the constant
    Expression 0, an AutoDiffXd 0 without derivatives; never a Variable)."""
    if isinstance(e, Variable):
        return False
    if isinstance(e, Expression):
        return e.EqualTo(Expression(0.0))
    if isinstance(e, AutoDiffXd):
        return e.value() == 0.0 and not np.any(e.derivatives())
    return e == 0.0


def inverse3(J):
    """The inverse of a 3x3 matrix by its adjugate, for any scalar type; of a diagonal one
    (its products exactly zero) the reciprocals of its diagonal, which keeps symbolic
    formulas of the body free of determinants that do not cancel."""
    if all(_exactly_zero(J[i][j]) for i in range(3) for j in range(3) if i != j):
        zero = J[0][1]
        return np.array([[1.0 / J[0][0], zero, zero], [zero, 1.0 / J[1][1], zero],
                         [zero, zero, 1.0 / J[2][2]]])
    a, b, c = J[0]
    d, e, f = J[1]
    g, h, i = J[2]
    cof = np.array([[e * i - f * h, c * h - b * i, b * f - c * e],
                    [f * g - d * i, a * i - c * g, c * d - a * f],
                    [d * h - e * g, b * g - a * h, a * e - b * d]])
    return cof / (a * cof[0, 0] + b * cof[1, 0] + c * cof[2, 0])


def rigid_body_state(R=np.eye(3), Omega=np.zeros(3), chi=np.zeros(3), v=np.zeros(3)):
    """Pack `[R row-major (9), Omega [rad/s] (3), chi [m] (3), v [m/s] (3)]`.

    Float input is validated: `R` must be a rotation (`cvdrake.so3.check_rotation` with
    its default tolerance: a reflection or a non-orthogonal matrix is refused) and every
    entry finite; ValueError naming the argument otherwise. AutoDiffXd and Expression
    entries pass unchecked."""
    R = as_matrix3(R, "rigid_body_state: R")
    if R.dtype != object:
        check_rotation(R, "rigid_body_state: R")
    parts = [R, as_vector(Omega, 3, "Omega"), as_vector(chi, 3, "chi"), as_vector(v, 3, "v")]
    for name, part in zip(("Omega", "chi", "v"), parts[1:]):
        if part.dtype != object and not np.all(np.isfinite(part)):
            raise ValueError(f"rigid_body_state: {name} has non-finite entries {part.tolist()}")
    return np.concatenate([parts[0].reshape(9)] + parts[1:])


def split_rigid_body_state(x):
    """Unpack an 18-vector into `(R (3x3), Omega, chi, v)`."""
    x = as_vector(x, RIGID_BODY_STATE_SIZE, "rigid body state")
    L = RIGID_BODY_STATE
    return x[L["R"]].reshape(3, 3), x[L["Omega"]], x[L["chi"]], x[L["v"]]


# implements: (2.3) (2.6) (2.7) (5.2) -- z down, ERRATA 1; of 5.2 only the drag terms
@TemplateSystem.define("RigidBodyPlant_", scope=sys.modules[__name__])
def RigidBodyPlant_(T):
    class Impl(LeafSystem_[T]):
        """Rigid body moving in free space (thesis (2.3), (2.6), (2.7), drag of (5.2)).

        Input port ``thrust_torque`` (4): U_RB = (u_t [N], tau [N m], body frame).
        Output port ``state`` (18): [R row-major (9), Omega [rad/s] (3), chi [m] (3),
        v [m/s] (3)], R body-to-inertial, chi and v inertial (z down).
        Continuous state: the same 18 numbers.
        Numeric parameter 0: the body (`rigid_body_parameters`; `set_body` writes one).

        Keyword arguments: ``params`` (RigidBodyParams, default §4.5: the parameter's
        default), ``orthogonality_gain`` (k_orth >= 0, 1/s, pulls R back to SO(3)).
        """

        def _construct(self, params=None, *, orthogonality_gain=DEFAULT_ORTHOGONALITY_GAIN,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = RigidBodyParams() if params is None else params
            if not isinstance(params, RigidBodyParams):
                raise ValueError("RigidBodyPlant: params must be a RigidBodyParams")
            if not np.isfinite(orthogonality_gain) or orthogonality_gain < 0:
                raise ValueError(
                    f"RigidBodyPlant: orthogonality_gain must be >= 0, got {orthogonality_gain}"
                )
            self.params = params
            self.orthogonality_gain = float(orthogonality_gain)
            self._default_body = rigid_body_parameters(params)
            self._body_index = self.DeclareNumericParameter(
                BasicVector_[T](self._default_body))
            self.input_port, self.state_port = declare_state_ports(
                self, T, rigid_body_state(), "thrust_torque", 4)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, orthogonality_gain=other.orthogonality_gain,
                            converter=converter)

        def set_body(self, context, params: RigidBodyParams):
            """Write the body `params` into this plant's `context` (its own or, through
            `GetMyMutableContextFromRoot`, the root's)."""
            if not isinstance(params, RigidBodyParams):
                raise ValueError("RigidBodyPlant.set_body: params must be a RigidBodyParams")
            context.get_mutable_numeric_parameter(self._body_index).SetFromVector(
                rigid_body_parameters(params))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self.input_port.Eval(context)
            body = context.get_numeric_parameter(self._body_index).CopyToVector()
            derivatives.get_mutable_vector().SetFromVector(self.dynamics(x, u, body))

        def dynamics(self, x, u, body=None):
            """State derivative for state `x` (18) and input `u` = (u_t, tau) (4) of the
            body `body` (a parameter vector; default: this plant's default)."""
            body = self._default_body if body is None else body
            m, J, g, k_t, k_r = body[0], np.reshape(body[1:10], (3, 3)), body[10], \
                body[11], body[12]
            R = x[RIGID_BODY_STATE["R"]].reshape(3, 3)
            Omega, v = x[RIGID_BODY_STATE["Omega"]], x[RIGID_BODY_STATE["v"]]
            u_t, tau = u[0], u[1:4]
            E = R.T @ R - np.eye(3)
            R_dot = R @ hat(Omega) - (0.5 * self.orthogonality_gain) * (R @ E)
            Omega_dot = inverse3(J) @ (tau - cross(Omega, J @ Omega) - k_r * Omega)
            v_dot = np.array([0.0, 0.0, g]) - (u_t / m) * R[:, 2] - (k_t / m) * v
            return np.concatenate([R_dot.reshape(9), Omega_dot, v, v_dot])

    return Impl


RigidBodyPlant = RigidBodyPlant_[None]
