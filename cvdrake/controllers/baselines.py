"""Textbook baselines beside the thesis' laws, on the same attitude-law contract
(`cvdrake.controllers.laws.AttitudeController`), registered as laws of their own.

`GeometricSE3AttitudeController` ("lee-se3"): the attitude part of the geometric tracking
controller on SE(3) of Lee, Leok and McClamroch (2010), with the preliminary feedback
`tau = Omega x J Omega + J u` of the contract and its gains as accelerations, the thesis'
`K1` [1/s^2] and `K2` [1/s] (`GAIN_K1`, `GAIN_K2`, so that a scenario's gains carry over
when its law changes; the paper's torque gains are `J K1`, `J K2`). With E = R_d^T R:

    e_R = 1/2 vee(E - E^T),   e_Omega = Omega - E^T Omega_d,
    u = -K1 e_R - K2 e_Omega - hat(Omega) E^T Omega_d + E^T u_d,

so that `e_Omega' = -K1 e_R - K2 e_Omega` exactly. Its Lyapunov function is
`V = 1/2 |e_Omega|^2 + k Psi` with `Psi = 1/2 trace(I - E)` (`Psi' = e_R . e_Omega`) and k
the mean of K1's eigenvalues; for scalar gains (the paper's) `V' = -K2 |e_Omega|^2`.
Unlike (6.19) (whose f is log E), e_R vanishes at E = I and at every half turn (Psi = 2):
the law converges exponentially from Psi < 2 and does not turn a body out of a half turn.
Its ``f`` output is e_R, ``f_dot`` its rate `e_R' = 1/2 (trace(E^T) I - E^T) e_Omega`.

`hover_lqr(body, ...)`: the linear-quadratic regulator about hover of the Drake
quadrotor example, `LinearQuadraticRegulator` on the Euler-angle model (4.5) linearised at
hover (state [Phi, Omega, chi, chi'], input [u_t, tau]), with Bryson's weights: each state
and input over its largest acceptable deviation, squared. The inputs are weighted as
accelerations (u_t / m [m/s^2], J^-1 tau [rad/s^2]) so that the gains carry over between
bodies as the thesis' do. With weights alike in x and y the gain splits into four chains
(z; x, pitch; y, roll; yaw), which the cascade realises exactly at hover:

* the outer loop (7.5) with `k_x`, `k_v` (diagonal), no rate terms (`omega_terms`
  False: the regulator has none) and a fixed heading (it holds the yaw it was designed
  at), whose extraction turns the position error into the tilt the regulator asks for;
* `LinearAttitudeController` ("linear"), the regulator's attitude rows as a law,

    u = -K1 log(E) - K2 e_Omega - J^-1 (Omega x J Omega),   torque = -J (K1 log(E) + K2 e_Omega),

  the plain linear state feedback (no gyroscopic or reference feed-forward; its ``f``
  output is log(E), ``f_dot`` e_Omega, its V = 1/2 f^T K1 f + 1/2 |e_Omega|^2).

The law takes any K1, K2 (the thesis' defaults, as every law); `HoverLQR.tables()` gives
the scenario tables that fly the regulator: the law with its K1, K2 and the outer loop's
gains.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import Linearize
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import GainedLaw, LogErrorLaw, closed_loop_jets
from cvdrake.controllers.laws import GAIN_K1, GAIN_K2, AttitudeLaw, register_law
from cvdrake.params import RigidBodyParams
from cvdrake.plants import EulerRigidBodyPlant
from cvdrake.plants.rigid_body import inverse3
from cvdrake.scalar import cross
from cvdrake.so3 import hat, log, vee

__all__ = ["GeometricSE3AttitudeController", "GeometricSE3AttitudeController_",
           "LinearAttitudeController", "LinearAttitudeController_", "HoverLQR", "hover_lqr",
           "LQR_DEVIATIONS"]


@TemplateSystem.define("GeometricSE3AttitudeController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def GeometricSE3AttitudeController_(T):
    class Impl(LeafSystem_[T], GainedLaw):
        """The attitude law of Lee, Leok and McClamroch on SE(3) (module doc). Keyword
        arguments ``J`` (3 x 3 or RigidBodyParams), ``K1`` [1/s^2] and ``K2`` [1/s] (a
        positive number, a diagonal or an SPD 3 x 3 matrix)."""

        def _construct(self, *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare(J, K1, K2)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, J=other.J, K1=other.K1, K2=other.K2, converter=converter)

        def input_matrix(self, R, R_d):
            """The identity: the law inverts nothing."""
            return np.eye(3)

        def error_vector(self, R, R_d, Omega=None, Omega_d=None):
            """e_R = 1/2 vee(R_d^T R - R^T R_d) (scalar-generic)."""
            E = np.asarray(R_d).T @ np.asarray(R)
            return 0.5 * vee(E - E.T)

        def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
            """(V, dV/dt) of V = 1/2 |e_Omega|^2 + k Psi (module doc) at one state, exactly
            along the closed loop (second-order jets in time; float inputs)."""
            u = self.law(R, Omega, R_d, Omega_d, u_d)[0]
            Rj, Rdj, Wj, Wdj = closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u)
            E = Rdj.T @ Rj
            e = Wj - E.T @ Wdj
            V = 0.5 * (e @ e) + self._k() * 0.5 * (3.0 - (E[0, 0] + E[1, 1] + E[2, 2]))
            return float(V.v), float(V.d1)

        def _k(self):
            """The weight of Psi in V: the mean of K1's eigenvalues (K1 itself if scalar)."""
            return (self.K1[0, 0] + self.K1[1, 1] + self.K1[2, 2]) / 3.0

        def law(self, R, Omega, R_d, Omega_d, u_d):
            """(Omega' [rad/s^2], V, e_R, e_R') at one state (any scalar type)."""
            E = R_d.T @ R
            Et = E.T
            e_R = 0.5 * vee(E - Et)
            e_Omega = Omega - Et @ Omega_d
            u = (-self.K1 @ e_R - self.K2 @ e_Omega - hat(Omega) @ (Et @ Omega_d)
                 + Et @ u_d)
            trace = E[0, 0] + E[1, 1] + E[2, 2]  # of E and of E^T alike
            V = 0.5 * (e_Omega @ e_Omega) + self._k() * 0.5 * (3.0 - trace)  # Psi = (3 - tr)/2
            e_R_dot = 0.5 * ((trace * np.eye(3) - Et) @ e_Omega)
            return u, V, e_R, e_R_dot

    return Impl


GeometricSE3AttitudeController = GeometricSE3AttitudeController_[None]

LQR_DEVIATIONS = {"position": 0.1, "velocity": 0.5, "angle": 0.2, "rate": 1.0,
                  "thrust_acceleration": 2.0, "angular_acceleration": 10.0}
"""Bryson's largest acceptable deviations of `hover_lqr` by default: position [m], velocity
[m/s], angle [rad], body rate [rad/s], thrust acceleration u_t / m off hover [m/s^2] and
angular acceleration J^-1 tau [rad/s^2] (the state and input weights are their inverse
squares)."""


@dataclass(frozen=True)
class HoverLQR:
    """A hover LQR (`hover_lqr`): `K` (4 x 12) Drake's gain, input [u_t [N], tau [N m]]
    off hover = -K x for the Euler-angle state x = [Phi, Omega, chi, chi'] off hover;
    `Q` (12 x 12), `R` (4 x 4) its weights (R on [u_t, tau]); `eigenvalues` [1/s] of the
    linearised closed loop; its realisation in the cascade: the attitude law's `K1`
    [1/s^2], `K2` [1/s] and the outer loop's `k_x` [1/s^2], `k_v` [1/s] (diagonal 3 x 3)."""

    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    eigenvalues: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    k_x: np.ndarray
    k_v: np.ndarray

    def tables(self) -> dict:
        """The scenario tables that fly it in a cascade: ``attitude`` (law "linear", K1, K2)
        and ``position`` (k_x, k_v, no integral, no rate terms, the fixed heading it was
        designed at, the plain u_t)."""
        return {"attitude": {"law": "linear", "K1": np.diag(self.K1).tolist(),
                             "K2": np.diag(self.K2).tolist()},
                "position": {"k_x": np.diag(self.k_x).tolist(),
                             "k_v": np.diag(self.k_v).tolist(), "k_i": 0.0,
                             "omega_terms": False, "heading_mode": "fixed",
                             "thrust_projection": False}}


def hover_lqr(body: RigidBodyParams | None = None, **deviations) -> HoverLQR:
    """The LQR of `body` (RigidBodyParams; the default body if None) about hover, Drake's
    `LinearQuadraticRegulator` on its Euler-angle model (module doc), with Bryson's
    weights from `deviations` (the keys of `LQR_DEVIATIONS`, each > 0; its values for
    those not given). ValueError naming a bad deviation, or where the gain does not split
    into the cascade's chains."""
    body = RigidBodyParams() if body is None else body
    unknown = sorted(set(deviations) - set(LQR_DEVIATIONS))
    if unknown:
        raise ValueError(f"hover_lqr: no deviation {', '.join(unknown)} (known: "
                         f"{', '.join(LQR_DEVIATIONS)})")
    d = {**LQR_DEVIATIONS, **deviations}
    for name, value in d.items():
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise ValueError(f"hover_lqr: the deviation {name} must be a positive number, "
                             f"got {value!r}")
    plant = EulerRigidBodyPlant(body)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [body.m * body.g, 0.0, 0.0, 0.0])
    Q = np.diag(np.repeat([d["angle"], d["rate"], d["position"], d["velocity"]], 3) ** -2.0)
    scale = np.zeros((4, 4))  # input [u_t, tau] = scale @ [u_t / m, J^-1 tau]
    scale[0, 0], scale[1:, 1:] = body.m, np.asarray(body.J, float)
    inverse = np.linalg.inv(scale)
    R = inverse.T @ np.diag([d["thrust_acceleration"] ** -2.0]
                            + [d["angular_acceleration"] ** -2.0] * 3) @ inverse
    K = -np.asarray(LinearQuadraticRegulator(plant, context, Q, R).D())  # its D is -K
    linear = Linearize(plant, context)
    eigenvalues = np.linalg.eigvals(linear.A() - linear.B() @ K)
    G = inverse @ K  # in accelerations: [u_t / m, J^-1 tau] off hover = -G x
    K1 = np.diag([G[1, 0], G[2, 1], G[3, 2]])
    K2 = np.diag([G[1, 3], G[2, 4], G[3, 5]])
    g = body.g
    # at hover the extraction tilts by r_d = ((k_x e_x + k_v e_v)_y (-1), (...)_x, 0) / g
    # and u_t / m changes by (k_x e_x + k_v e_v)_z: the chains' position columns
    k_x = np.diag([-g * G[2, 6] / K1[1, 1], g * G[1, 7] / K1[0, 0], -G[0, 8]])
    k_v = np.diag([-g * G[2, 9] / K1[1, 1], g * G[1, 10] / K1[0, 0], -G[0, 11]])
    chains = np.zeros((4, 12), bool)
    chains[0, [8, 11]] = chains[1, [0, 3, 7, 10]] = chains[2, [1, 4, 6, 9]] = True
    chains[3, [2, 5]] = True
    if np.max(np.abs(G[~chains])) > 1e-9 * np.max(np.abs(G)):
        raise ValueError("hover_lqr: the regulator's gain does not split into the cascade's "
                         "chains (z; x, pitch; y, roll; yaw)")
    return HoverLQR(K=K, Q=Q, R=R, eigenvalues=eigenvalues[np.lexsort((eigenvalues.imag,
                                                                       eigenvalues.real))],
                    K1=K1, K2=K2, k_x=k_x, k_v=k_v)


@TemplateSystem.define("LinearAttitudeController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def LinearAttitudeController_(T):
    class Impl(LeafSystem_[T], LogErrorLaw):
        """The hover LQR's attitude rows as a law ("linear", module doc): torque =
        -J (K1 log(R_d^T R) + K2 e_Omega); its f and V those of `LogErrorLaw` (V is no
        Lyapunov function of this law away from R = R_d: its rate may be positive there).
        Keyword arguments ``J`` (3 x 3 or RigidBodyParams), ``K1`` [1/s^2] and ``K2``
        [1/s] (a positive number, a diagonal or an SPD 3 x 3 matrix)."""

        def _construct(self, *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare(J, K1, K2)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, J=other.J, K1=other.K1, K2=other.K2, converter=converter)

        def law(self, R, Omega, R_d, Omega_d, u_d):
            """(Omega' [rad/s^2], V, log(E), e_Omega) at one state (any scalar type)."""
            E = R_d.T @ R
            f = log(E)
            e_Omega = Omega - E.T @ Omega_d
            u = (-self.K1 @ f - self.K2 @ e_Omega
                 - inverse3(self.J) @ cross(Omega, self.J @ Omega))
            V = 0.5 * (f @ (self.K1 @ f)) + 0.5 * (e_Omega @ e_Omega)
            return u, V, f, e_Omega

    return Impl


LinearAttitudeController = LinearAttitudeController_[None]

register_law(AttitudeLaw(
    "lee-se3", summary="baseline: the attitude law of Lee, Leok and McClamroch on SE(3) "
                       "(2010), e_R = vee(E - E^T) / 2; not from the thesis",
    parameters={"K1": GAIN_K1, "K2": GAIN_K2},
    build=lambda *, J, K1, K2: GeometricSE3AttitudeController(J=J, K1=K1, K2=K2)))

register_law(AttitudeLaw(
    "linear", summary="baseline: linear state feedback, torque = -J (K1 log(E) + K2 "
                      "e_Omega), the attitude rows of a hover LQR with hover_lqr's gains; "
                      "not from the thesis",
    parameters={"K1": GAIN_K1, "K2": GAIN_K2},
    build=lambda *, J, K1, K2: LinearAttitudeController(J=J, K1=K1, K2=K2)))
