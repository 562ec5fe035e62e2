"""Geometric attitude controllers of the class C_R (chapter 6).

All three are `cvdrake.controllers.laws.AttitudeController`s (its ports: ``R``, ``Omega``,
``reference`` in; ``torque``, ``lyapunov``, ``attitude_error``, ``f``, ``f_dot`` out) with
the preliminary feedback `tau = Omega x J Omega + J u` (§6.1):

* `ExactCRController(f, ...)`: the class-C_R law (6.12) for any error function f of F_R,
  with exact derivatives: `u = A^-1 (-B u_d - c - K1 f - K2 f')`, so that
  `f'' + K2 f' + K1 f = 0` holds exactly. Lyapunov function (ERRATA 15)
  `V = 1/2 |f'|^2 + 1/2 f^T K1 f`, `V' = -f'^T K2 f'`.
* `AlmostGlobalController` (6.19) as printed, f = log(R_d^T R): an exact linearisation not
  of f but of the body-rate error `e_Omega = Omega - E^T Omega_d` (E = R_d^T R, ERRATA 14):
  `e_Omega' = -K1 log(E) - K2 e_Omega`. Its ``f_dot`` output is that e_Omega (the printed
  (6.9)); `V = 1/2 f^T K1 f + 1/2 |e_Omega|^2`, non-increasing for scalar gains.
  Defined everywhere: at trace(E) = -1 the logarithm of `cvdrake.so3.log` is used.
* `LocalController` (6.23), f = R_d^T R - R^T R_d, exact (product rule only, ERRATA 16),
  with `D = trace(E) I - E^T`, det D = 4 cos(a)(1 + cos(a)) for a relative rotation a:
  singular at Lambda = 2 and 2 sqrt 2. (6.23) prints `... Omega_d (K1 f)^ - (K2 f')^`; the
  missing minus sign before `(K1 f)^` is restored. `V` as for the exact law.

Where A (or D) is singular the torque comes from a damped least-squares solve
(`(A^T A + 1e-9 I)^-1 A^T b`): finite, never NaN, and documented as outside the law's domain.
Gains K1, K2: positive scalars, diagonals (3 numbers) or symmetric positive definite 3x3
matrices. Each law's `input_matrix(R, R_d)` is the matrix it inverts (A, D or I) and
`lyapunov_rate(...)` gives its V and the exact dV/dt along the closed loop (second-order
`Jet`s in time, no finite differences). The three laws are registered in
`cvdrake.controllers.laws` as "6.19", "6.23" and "exact", their parameters `K1`, `K2`
(`GAIN_K1`, `GAIN_K2`) and, for "exact", `error_function` (`ERROR_FUNCTION`).
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.math import inv
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.error_functions import error_function
from cvdrake.controllers.laws import (
    GAIN_K1,
    GAIN_K2,
    AttitudeController,
    AttitudeLaw,
    register_law,
)
from cvdrake.declarations import Key
from cvdrake.params import RigidBodyParams
from cvdrake.scalar import Jet, is_symbolic, value_of
from cvdrake.so3 import hat, log, vee

__all__ = [
    "ExactCRController",
    "ExactCRController_",
    "AlmostGlobalController",
    "AlmostGlobalController_",
    "LocalController",
    "LocalController_",
    "GainedLaw",
    "LogErrorLaw",
    "gain_matrix",
    "closed_loop_jets",
    "DAMPING",
    "ERROR_FUNCTION",
]

DAMPING = 1e-9  # regularisation of the solve where A (or D) is singular
_SINGULAR_DET = 1e-9


def gain_matrix(K, name: str, *, zero: bool = False) -> np.ndarray:
    """A positive scalar, a diagonal (3) or an SPD 3x3 matrix as a 3x3 array (with `zero`,
    positive semi-definite: 0 switches the term off); ValueError naming `name`."""
    K = np.asarray(K, dtype=float)
    if K.shape == ():
        K = K * np.eye(3)
    elif K.shape == (3,):
        K = np.diag(K)
    kind = "a number >= 0" if zero else "a positive number"
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"gain {name} must be {kind}, a 3-vector or a 3x3 matrix, got {K!r}")
    if not np.allclose(K, K.T, atol=1e-12):
        raise ValueError(f"gain {name} must be symmetric")
    low = np.linalg.eigvalsh(K)[0]
    if low < -1e-12 * max(1.0, np.abs(K).max()) if zero else low <= 0:
        raise ValueError(f"gain {name} must be positive {'semi-' if zero else ''}definite "
                         f"(eigenvalues {np.linalg.eigvalsh(K)})")
    return K


def _rotation_jet(R, W, W_dot):
    """R(t) to second order along R' = R hat(W(t)): R, R hat W, R (hat W^2 + hat W')."""
    H = hat(W)
    R1, R2 = R @ H, R @ (H @ H + hat(W_dot))
    return np.array([[Jet(R[i, j], R1[i, j], R2[i, j]) for j in range(3)] for i in range(3)],
                    dtype=object)


def closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u):
    """Second-order time jets (R, R_d as 3x3, Omega, Omega_d as 3) at one state of the loop
    `R' = R hat(Omega)`, `Omega' = u`, `R_d' = R_d hat(Omega_d)`, `Omega_d' = u_d` (the
    rates' second derivatives are not needed by any V here and are left 0)."""
    Rj, Rdj = _rotation_jet(R, Omega, u), _rotation_jet(R_d, Omega_d, u_d)
    Wj = np.array([Jet(Omega[i], u[i], 0.0) for i in range(3)], dtype=object)
    Wdj = np.array([Jet(Omega_d[i], u_d[i], 0.0) for i in range(3)], dtype=object)
    return Rj, Rdj, Wj, Wdj


def _solve(A, b):
    """A^-1 b, or the damped least-squares solution where A is (nearly) singular."""
    if not is_symbolic(A) and abs(np.linalg.det(np.asarray(value_of(A), float))) < _SINGULAR_DET:
        return inv(A.T @ A + DAMPING * np.eye(3)) @ (A.T @ b)
    return inv(A) @ b


class GainedLaw(AttitudeController):
    """A law with the gains K1 [1/s^2] and K2 [1/s] (`GAIN_K1`, `GAIN_K2`: a positive
    number, a diagonal or an SPD 3 x 3 matrix) among its numbers, set with its ports by
    `_declare(J, K1, K2)` in its constructor."""

    NUMBERS = ("J", "K1", "K2")

    def _declare(self, J, K1, K2):
        self.K1 = gain_matrix(K1, "K1")
        self.K2 = gain_matrix(K2, "K2")
        self.declare_attitude_ports(RigidBodyParams() if J is None else J)


class LogErrorLaw(GainedLaw):
    """A gained law on f = log(R_d^T R), inverting nothing, whose V is 1/2 f^T K1 f +
    1/2 |e_Omega|^2 with e_Omega = Omega - E^T Omega_d ((6.19), the hover LQR's linear
    law)."""

    def input_matrix(self, R, R_d):
        """The identity: the law needs no inversion."""
        return np.eye(3)

    def error_vector(self, R, R_d, Omega=None, Omega_d=None):
        """f = log(R_d^T R) (scalar-generic)."""
        return log(np.asarray(R_d).T @ np.asarray(R))

    def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
        """(V, dV/dt) of V = 1/2 f^T K1 f + 1/2 |e_Omega|^2 at one state, exactly along the
        closed loop of this law (second-order jets in time; float inputs)."""
        u = self.law(R, Omega, R_d, Omega_d, u_d)[0]
        Rj, Rdj, Wj, Wdj = closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u)
        E = Rdj.T @ Rj
        f = log(E)
        e = Wj - E.T @ Wdj
        V = 0.5 * (f @ (self.K1 @ f)) + 0.5 * (e @ e)
        return float(V.v), float(V.d1)


class _ClassCR(GainedLaw):
    """What the class-C_R laws on an error function share: their gains and the V of
    (6.12)."""

    def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
        """(V, dV/dt) of the law's V = 1/2 |f'|^2 + 1/2 f^T K1 f at one state, exactly along
        the closed loop (float inputs)."""
        u = self.law(R, Omega, R_d, Omega_d, u_d)[0]
        Rj, Rdj, _, _ = closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u)
        f = self.error_vector(Rj, Rdj)
        fv = np.array([e.v for e in f])
        f1 = np.array([e.d1 for e in f])
        f2 = np.array([e.d2 for e in f])
        return (float(0.5 * f1 @ f1 + 0.5 * fv @ self.K1 @ fv),
                float(f1 @ f2 + fv @ self.K1 @ f1))


# implements: (6.12) -- exact derivatives of f, ERRATA 13, 15
@TemplateSystem.define("ExactCRController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def ExactCRController_(T):
    class Impl(LeafSystem_[T], _ClassCR):
        """Class-C_R law (6.12) with exact derivatives of any error function (module doc).

        Keyword arguments: ``f`` (ErrorFunction, example name such as "6.4.2", or
        fn(R, R_d)), ``J`` (3x3 inertia or RigidBodyParams), ``K1``, ``K2``.
        """

        def _construct(self, f="6.4.2", *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.error_function = error_function(f)
            self._declare(J, K1, K2)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.error_function, J=other.J, K1=other.K1, K2=other.K2,
                            converter=converter)

        def error_vector(self, R, R_d, Omega=None, Omega_d=None):
            """f(R, R_d) as a 3-vector (any scalar type the error function takes)."""
            return np.asarray(self.error_function(R, R_d))

        def input_matrix(self, R, R_d):
            """A = d f' / d Omega at (R, R_d): the law needs it invertible."""
            z = np.zeros(3)
            return np.asarray(self.error_function.flow_derivatives(R, R_d, z, z, z).A, float)

        def law(self, R, Omega, R_d, Omega_d, u_d):
            d = self.error_function.flow_derivatives(R, R_d, Omega, Omega_d, u_d)
            b = -d.B_ud - d.c - self.K1 @ d.f - self.K2 @ d.f_dot
            u = _solve(d.A, b)
            V = 0.5 * (d.f_dot @ d.f_dot) + 0.5 * (d.f @ (self.K1 @ d.f))
            return u, V, d.f, d.f_dot

    return Impl


# implements: (6.19) -- as printed; it linearises e_Omega, ERRATA 14
@TemplateSystem.define("AlmostGlobalController_", scope=sys.modules[__name__])
def AlmostGlobalController_(T):
    class Impl(LeafSystem_[T], LogErrorLaw):
        """(6.19) as printed with f = log(R_d^T R) (module doc; its V and f of
        `LogErrorLaw`). Keyword arguments ``J``, ``K1``, ``K2``."""

        def _construct(self, *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare(J, K1, K2)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, J=other.J, K1=other.K1, K2=other.K2, converter=converter)

        def law(self, R, Omega, R_d, Omega_d, u_d):
            E = R_d.T @ R
            Et = E.T  # R^T R_d
            f = log(E)
            e_Omega = Omega - Et @ Omega_d  # the printed (6.9): Omega^ - E^T Omega_d^ E
            W, Wd, Ud = hat(Omega), hat(Omega_d), hat(u_d)
            u_hat = (Et @ Ud @ E
                     + (Et @ Wd - W @ Et) @ Wd @ E
                     + Et @ Wd @ (E @ W - Wd @ E))
            u = vee(u_hat) - self.K1 @ f - self.K2 @ e_Omega
            V = 0.5 * (f @ (self.K1 @ f)) + 0.5 * (e_Omega @ e_Omega)
            return u, V, f, e_Omega

    return Impl


# implements: (6.10) (6.23) -- minus sign before K1 f restored, ERRATA 16
@TemplateSystem.define("LocalController_", scope=sys.modules[__name__])
def LocalController_(T):
    class Impl(LeafSystem_[T], _ClassCR):
        """(6.23) with f = R_d^T R - R^T R_d (module doc). Keyword arguments ``J``, ``K1``,
        ``K2``."""

        def _construct(self, *, J=None, K1=9.0, K2=6.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare(J, K1, K2)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, J=other.J, K1=other.K1, K2=other.K2, converter=converter)

        @staticmethod
        def input_matrix(R, R_d):
            """D = trace(E) I - E^T (E = R_d^T R; scalar-generic), the matrix (6.23)
            inverts: det D = 4 cos(a)(1 + cos(a)) for a relative rotation of angle a,
            singular at Lambda = 2 and 2 sqrt 2 (Figure 6.2)."""
            E = np.asarray(R_d).T @ np.asarray(R)
            return (E[0, 0] + E[1, 1] + E[2, 2]) * np.eye(3) - E.T

        @staticmethod
        def error_vector(R, R_d, Omega=None, Omega_d=None):
            """f = vee(R_d^T R - R^T R_d) (scalar-generic)."""
            E = np.asarray(R_d).T @ np.asarray(R)
            return vee(E - E.T)

        def law(self, R, Omega, R_d, Omega_d, u_d):
            E = R_d.T @ R
            Et = E.T
            W, Wd, Ud = hat(Omega), hat(Omega_d), hat(u_d)
            f = vee(E - Et)
            E_dot = E @ W - Wd @ E  # (6.10), product rule
            Et_dot = Et @ Wd - W @ Et
            f_dot = vee(E_dot - Et_dot)
            D = self.input_matrix(R, R_d)
            bracket = (Ud @ E + Et @ Ud - E_dot @ W - W @ Et_dot + Wd @ E_dot + Et_dot @ Wd)
            u = _solve(D, vee(bracket) - self.K1 @ f - self.K2 @ f_dot)
            V = 0.5 * (f_dot @ f_dot) + 0.5 * (f @ (self.K1 @ f))
            return u, V, f, f_dot

    return Impl


ExactCRController = ExactCRController_[None]
AlmostGlobalController = AlmostGlobalController_[None]
LocalController = LocalController_[None]


def _error_functions():
    from cvdrake.controllers.error_functions import EXAMPLES

    return tuple(EXAMPLES)


ERROR_FUNCTION = Key("", "the error function of the family F_R (§6.4) the exact law drives "
                         "to 0", choices=_error_functions, default="6.4.2")
"""The exact law's error function: an example name of `cvdrake.controllers.EXAMPLES`."""

_GAINS = {"K1": GAIN_K1, "K2": GAIN_K2}
register_law(AttitudeLaw(
    "6.19", summary="(6.19) as printed, f = log(R_d^T R): almost global", parameters=_GAINS,
    build=lambda *, J, K1, K2: AlmostGlobalController(J=J, K1=K1, K2=K2)))
register_law(AttitudeLaw(
    "6.23", summary="(6.23), f = R_d^T R - R^T R_d: local, singular at Lambda = 2",
    parameters=_GAINS, build=lambda *, J, K1, K2: LocalController(J=J, K1=K1, K2=K2)))
register_law(AttitudeLaw(
    "exact", summary="the class-C_R law (6.12) with exact derivatives of any error function",
    parameters={**_GAINS, "error_function": ERROR_FUNCTION},
    build=lambda *, J, K1, K2, error_function: ExactCRController(error_function, J=J, K1=K1,
                                                                 K2=K2)))
