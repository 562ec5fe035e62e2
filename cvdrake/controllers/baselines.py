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
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import closed_loop_jets, gain_matrix
from cvdrake.controllers.laws import (
    GAIN_K1,
    GAIN_K2,
    AttitudeController,
    AttitudeLaw,
    register_law,
)
from cvdrake.params import RigidBodyParams
from cvdrake.so3 import hat, vee

__all__ = ["GeometricSE3AttitudeController", "GeometricSE3AttitudeController_"]


@TemplateSystem.define("GeometricSE3AttitudeController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def GeometricSE3AttitudeController_(T):
    class Impl(LeafSystem_[T], AttitudeController):
        """The attitude law of Lee, Leok and McClamroch on SE(3) (module doc). Keyword
        arguments ``J`` (3 x 3 or RigidBodyParams), ``K1`` [1/s^2] and ``K2`` [1/s] (a
        positive number, a diagonal or an SPD 3 x 3 matrix)."""

        NUMBERS = ("J", "K1", "K2")

        def _construct(self, *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.K1, self.K2 = gain_matrix(K1, "K1"), gain_matrix(K2, "K2")
            self.declare_attitude_ports(RigidBodyParams() if J is None else J)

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

register_law(AttitudeLaw(
    "lee-se3", summary="baseline: the attitude law of Lee, Leok and McClamroch on SE(3) "
                       "(2010), e_R = vee(E - E^T) / 2; not from the thesis",
    parameters={"K1": GAIN_K1, "K2": GAIN_K2},
    build=lambda *, J, K1, K2: GeometricSE3AttitudeController(J=J, K1=K1, K2=K2)))
