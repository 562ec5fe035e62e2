"""A PX4-style attitude controller ("px4"): a textbook baseline beside the thesis' laws, on
the attitude-law contract (`cvdrake.controllers.laws.AttitudeController`), a law with state.

The structure of PX4's multicopter attitude and rate controllers (mc_att_control,
mc_rate_control) in the project's frame, with its gains as accelerations. With E = R_d^T R
(the body relative to the desired attitude) and E's quaternion (w, v):

    f       = 2 sgn(w) v = vee(E - E^T) / sqrt(1 + trace E)     (the shorter way round)
    rate_sp = clip(E^T Omega_d - K_att f, -rate_limit, rate_limit),   K_att = K2^-1 K1
    e_r     = rate_sp - Omega                                     (the rate error)
    alpha   = K2 e_r + xi - K_D d,          torque = J alpha     (no gyroscopic term)

a proportional attitude loop on the quaternion error over a PID body-rate loop: `xi` the
rate integral, `xi+ = clip(xi + T K_I e_r, +-integral_limit)` per sample of T s (the clip
is the anti-windup), `d` the measured rate's derivative, a backward difference through a
first-order low-pass at `derivative_cutoff` [Hz] (PX4 filters its D term likewise; the
first sample takes none). The gains are the thesis' `K1` [1/s^2], `K2` [1/s] (`GAIN_K1`,
`GAIN_K2`), so that a scenario's gains carry over: for small errors, with K_I = K_D = 0 and
no rate limit, `alpha = -K1 f - K2 e_Omega` with f -> log E, the linearisation of (6.19) at
the same gains. What is left out of PX4: the yaw weighting of its reduced attitude, the rate
feed-forward gain and the thrust-dependent gain scheduling (TPA).

State (`PX4_STATE`, 10): xi (3) [rad/s^2], the previous measured rate (3) [rad/s], d (3)
[rad/s^2], and a flag set after the first sample. Its ``f`` output is f, ``f_dot`` its
rate `f' = |w| e_Omega + f x e_Omega / 2` (E' = E hat(e_Omega)); V = 1/2 |e_Omega|^2 +
2 k (2 - sqrt(1 + trace E)) with k the mean of K1's eigenvalues, whose rate along the loop
is `-K2 |e_Omega|^2` for scalar gains, no rate limit, K_I = K_D = 0 and J = j I (the
gyroscopic term the law leaves in, and its state, add to it).
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.symbolic import max as _symbolic_max
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import GainedLaw, closed_loop_jets, gain_matrix
from cvdrake.controllers.laws import GAIN_K1, GAIN_K2, AttitudeLaw, register_law
from cvdrake.declarations import Key
from cvdrake.layouts import Layout
from cvdrake.plants.rigid_body import inverse3
from cvdrake.scalar import clip, cross, is_symbolic, sqrt, value_part
from cvdrake.sensors import IMU_PERIOD
from cvdrake.so3 import vee

__all__ = ["PX4AttitudeController", "PX4AttitudeController_", "PX4_STATE",
           "quaternion_error", "PX4_RATE_LIMIT", "PX4_POSITION", "px4_position_gains"]

PX4_STATE = Layout([("xi", 3), ("previous_rate", 3), ("rate_derivative", 3), ("primed", 1)])
"""The PX4-style law's state (module doc)."""
PX4_RATE_LIMIT = (3.84, 3.84, 3.49)  # rad/s: PX4's 220, 220 and 200 deg/s by default
_HALF_TURN = 1e-12  # 1 + trace E below this: at a half turn, where f has no direction


def _root(c):
    """sqrt(1 + trace E) = 2 |w|, kept off zero at a half turn (scalar-generic)."""
    if is_symbolic(c):
        return sqrt(_symbolic_max(c, _HALF_TURN))
    return sqrt(c) if value_part(c) > _HALF_TURN else sqrt(0.0 * c + _HALF_TURN)


def quaternion_error(E):
    """f = 2 sgn(w) v for the quaternion (w, v) of the rotation E (3 x 3): 2 sin(a/2) times
    the axis of E's angle a, taken the shorter way round (PX4's); 0 at a half turn, where
    the axis is lost. Scalar-generic (float, AutoDiffXd, Expression, Jet)."""
    E = np.asarray(E)
    return vee(E - E.T) / _root(1.0 + E[0, 0] + E[1, 1] + E[2, 2])


@TemplateSystem.define("PX4AttitudeController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def PX4AttitudeController_(T):
    class Impl(LeafSystem_[T], GainedLaw):
        """The PX4-style attitude and rate controller (module doc), updated every `period`
        s. Keyword arguments ``J`` (3 x 3 or RigidBodyParams); ``K1`` [1/s^2], ``K2``
        [1/s] (positive: a number, a diagonal or an SPD 3 x 3); ``K_I`` [1/s^2] and
        ``K_D`` [-] (>= 0, likewise; 0 switches the term off); ``integral_limit``
        [rad/s^2], ``rate_limit`` [rad/s] (a number or one per axis, > 0);
        ``derivative_cutoff`` [Hz] (below the Nyquist rate 1 / (2 period)); ``period``
        [s]."""

        NUMBERS = ("J", "K1", "K2", "K_I", "K_D", "integral_limit", "rate_limit",
                   "derivative_cutoff", "period")
        STATE_SIZE = PX4_STATE.size()

        def _construct(self, *, J=None, K1=9.0, K2=6.0, K_I=0.0, K_D=0.0, integral_limit=10.0,
                       rate_limit=PX4_RATE_LIMIT, derivative_cutoff=30.0, period=IMU_PERIOD,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.K_I = gain_matrix(K_I, "K_I", zero=True)
            self.K_D = gain_matrix(K_D, "K_D", zero=True)
            self.integral_limit = _positive_axes(integral_limit, "integral_limit")
            self.rate_limit = _positive_axes(rate_limit, "rate_limit")
            self.derivative_cutoff = float(derivative_cutoff)
            if not (np.isfinite(period) and period > 0
                    and 0 < self.derivative_cutoff < 0.5 / period):
                raise ValueError("PX4AttitudeController: derivative_cutoff must be in (0, "
                                 f"{0.5 / period:g}) Hz (below the Nyquist rate of the "
                                 f"{period:g} s samples), got {derivative_cutoff!r}")
            self._declare(J, K1, K2)
            self.declare_law_state(period)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, J=other.J, K1=other.K1, K2=other.K2, K_I=other.K_I,
                            K_D=other.K_D, integral_limit=other.integral_limit,
                            rate_limit=other.rate_limit,
                            derivative_cutoff=other.derivative_cutoff, period=other.period,
                            converter=converter)

        def input_matrix(self, R, R_d):
            """The identity: the law inverts nothing."""
            return np.eye(3)

        def error_vector(self, R, R_d, Omega=None, Omega_d=None):
            """f = 2 sgn(w) v of R_d^T R (scalar-generic)."""
            return quaternion_error(np.asarray(R_d).T @ np.asarray(R))

        def _rate_error(self, R, Omega, R_d, Omega_d):
            """(E, f, e_Omega, e_r) at one state."""
            E = R_d.T @ R
            f = quaternion_error(E)
            target = E.T @ Omega_d - inverse3(self.K2) @ (self.K1 @ f)
            rate_sp = np.array([clip(target[i], -self.rate_limit[i], self.rate_limit[i])
                                for i in range(3)])
            return E, f, Omega - E.T @ Omega_d, rate_sp - Omega

        def _V(self, E, e_Omega):
            k = (self.K1[0, 0] + self.K1[1, 1] + self.K1[2, 2]) / 3.0
            return 0.5 * (e_Omega @ e_Omega) + 2.0 * k * (
                2.0 - _root(1.0 + E[0, 0] + E[1, 1] + E[2, 2]))

        def law(self, R, Omega, R_d, Omega_d, u_d, state):
            """(Omega' [rad/s^2], V, f, f') at one state and law state (any scalar type)."""
            E, f, e_Omega, e_r = self._rate_error(R, Omega, R_d, Omega_d)
            xi, d = state[PX4_STATE["xi"]], state[PX4_STATE["rate_derivative"]]
            alpha = self.K2 @ e_r + xi - self.K_D @ d
            u = alpha - inverse3(self.J) @ cross(Omega, self.J @ Omega)
            half_root = 0.5 * _root(1.0 + E[0, 0] + E[1, 1] + E[2, 2])
            f_dot = half_root * e_Omega + 0.5 * cross(f, e_Omega)
            return u, self._V(E, e_Omega), f, f_dot

        def next_state(self, R, Omega, R_d, Omega_d, u_d, state):
            """The state after a sample (module doc; any scalar type)."""
            _, _, _, e_r = self._rate_error(R, Omega, R_d, Omega_d)
            h = self.period
            xi = state[PX4_STATE["xi"]] + h * (self.K_I @ e_r)
            xi = np.array([clip(xi[i], -self.integral_limit[i], self.integral_limit[i])
                           for i in range(3)])
            previous, d = state[PX4_STATE["previous_rate"]], state[PX4_STATE["rate_derivative"]]
            primed = state[PX4_STATE.offset("primed")]
            a = h / (h + 1.0 / (2.0 * np.pi * self.derivative_cutoff))  # the low-pass's gain
            d = primed * (d + a * ((Omega - previous) / h - d))
            return np.concatenate([xi, Omega, d, [1.0 + 0.0 * primed]])

        def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
            """(V, dV/dt) of V (module doc) at one state, at the initial law state, exactly
            along the closed loop (second-order jets in time; float inputs)."""
            u = self.law(R, Omega, R_d, Omega_d, u_d, self.initial_state())[0]
            Rj, Rdj, Wj, Wdj = closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u)
            E = Rdj.T @ Rj
            V = self._V(E, Wj - E.T @ Wdj)
            return float(V.v), float(V.d1)

    return Impl


def _positive_axes(value, name: str) -> np.ndarray:
    """A number or one per axis, each finite and > 0, as 3 floats; ValueError naming it."""
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy() \
        if np.ndim(value) == 0 or np.shape(value) == (3,) else None
    if v is None or not np.all(np.isfinite(v)) or not np.all(v > 0):
        raise ValueError(f"PX4AttitudeController: {name} must be a number > 0 or three of "
                         f"them, got {value!r}")
    return v


PX4AttitudeController = PX4AttitudeController_[None]

register_law(AttitudeLaw(
    "px4", summary="baseline: PX4-style P attitude control on the quaternion error over a "
                   "PID body-rate loop with anti-windup and rate limits; not from the thesis",
    parameters={
        "K1": GAIN_K1, "K2": GAIN_K2,
        "K_I": Key("1/s^2", "rate-loop integral gain (0: none)", range=(0.0, 1e6), matrix=3,
                   default=0.0),
        "K_D": Key("", "rate-loop derivative gain on the filtered rate derivative (0: none)",
                   range=(0.0, 1e3), matrix=3, default=0.0),
        "integral_limit": Key("rad/s^2", "bound of the rate integral per axis (anti-windup)",
                              range=(1e-6, 1e6), default=10.0),
        "rate_limit": Key("rad/s", "bound of the rate setpoint per axis",
                          range=(1e-3, 1e3), default=PX4_RATE_LIMIT),
        "derivative_cutoff": Key("Hz", "cut-off of the derivative's low-pass",
                                 range=(0.1, 499.0), default=30.0)},
    build=lambda *, J, K1, K2, K_I, K_D, integral_limit, rate_limit, derivative_cutoff:
    PX4AttitudeController(J=J, K1=K1, K2=K2, K_I=K_I, K_D=K_D, integral_limit=integral_limit,
                          rate_limit=rate_limit, derivative_cutoff=derivative_cutoff)))


PX4_POSITION = {"xy": {"P": 0.95, "vel_P": 1.8, "vel_I": 0.4},
                "z": {"P": 1.0, "vel_P": 4.0, "vel_I": 2.0}}
"""PX4's position and velocity gains by default (MPC_XY_P, MPC_XY_VEL_P_ACC,
MPC_XY_VEL_I_ACC; MPC_Z_*), [1/s], [1/s], [1/s^2]."""


def px4_position_gains(xy: dict | None = None, z: dict | None = None) -> dict:
    """The tracking loop (7.5) with integral action that is PX4's position loop: a P loop
    on the position, `v_sp = v_d - P e_x`, over a PI loop on the velocity, `a = a_d +
    vel_P (v_sp - v) + vel_I int (v_sp - v) dt`. Since `int (v_sp - v) = -P int e_x - e_x`
    (up to the integral's start), that is (7.5) with `k_x = vel_P P + vel_I`, `k_v = vel_P`
    and `k_i = vel_I P` per axis. `xy`, `z`: PX4's gains ({"P", "vel_P", "vel_I"}, those of
    `PX4_POSITION` by default). PX4's velocity D term acts on an estimated acceleration the
    positioning system does not give, and is left out. Returns {"k_x", "k_v", "k_i"} (3
    each)."""
    axes = [{**PX4_POSITION["xy"], **(xy or {})}] * 2 + [{**PX4_POSITION["z"], **(z or {})}]
    return {"k_x": [a["vel_P"] * a["P"] + a["vel_I"] for a in axes],
            "k_v": [a["vel_P"] for a in axes],
            "k_i": [a["vel_I"] * a["P"] for a in axes]}
