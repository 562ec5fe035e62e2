"""The tracking outer loop of chapter 7 (§7.1) in the project's z-down frame (ERRATA 1, 11).

With `e_x = chi - chi_d`, `e_v = v - chi_d'` and the thrust acceleration `T = -(u_t/m) R e3`
(7.3), the translational dynamics are `e_x' = e_v`, `e_v' = g e3 + T - chi_d''` (7.4); the
law (7.5) `T = -g e3 + chi_d'' - k_x e_x - k_v e_v` makes them linear (7.6). Extraction:

    u_t  = m |T|                              (7.7)
    b3d  = -T / |T|                           (7.8: thrust acts along -b3)
    b1d  = (b3d x v_d) / |b3d x v_d|,  b2d = b3d x b1d,  R_d = [b1d b2d b3d]   (ERRATA 11)

`v_d` (not parallel to b3d) fixes the heading: `v_d = (sin psi, -cos psi, 0)` gives yaw psi
at hover (`heading_mode="fixed"`); `heading_mode="velocity"` takes `v_d = u x e3` with u the
direction of the desired velocity, so b1d points along the travel: on a circle the body then
turns at a constant rate instead of rolling and pitching back and forth (and needs no yaw
torque in steady flight, which a quadrotor has little of). The inner loop also needs `Omega_d` and `Omega_d'`: `R_d` is a function of `T`,
so they follow from `T'` and `T''` by exact second-order differentiation (`Jet`), with

    T'  = chi_d''' - k_x e_v - k_v a,         a  = -k_x e_x - k_v e_v
    T'' = chi_d'''' - k_x a - k_v (-k_x e_v - k_v a)

i.e. the closed-loop terms evaluated on the ideal error dynamics (7.6) (documented choice:
no inner-loop state enters them). `omega_terms=False` sets Omega_d = Omega_d' = 0, the variant
some peer controllers use, so the difference can be shown.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import gain_matrix
from cvdrake.params import RigidBodyParams
from cvdrake.references import REFERENCE_SIZE, TRAJECTORY_SIZE
from cvdrake.scalar import Jet, cross, dot, sqrt, value_of
from cvdrake.so3 import exp, vee

__all__ = ["extract_thrust_attitude", "PositionTrackingController",
           "PositionTrackingController_", "OUTER_PERIOD"]

OUTER_PERIOD = 0.01  # s, the positioning system's rate
_STATE = 18  # [u_t, R_d (9), Omega_d (3), Omega_d' (3), t_k, valid]


def extract_thrust_attitude(T, v_d):
    """(u_t / m, R_d) from the thrust acceleration `T` (3) and heading vector `v_d` (3),
    (7.7)-(7.8) with ERRATA 11; scalar-generic (float, AutoDiffXd, Jet)."""
    n = sqrt(dot(T, T))
    b3 = np.array([-T[0] / n, -T[1] / n, -T[2] / n])
    c = cross(b3, v_d)
    nc = sqrt(dot(c, c))
    b1 = np.array([c[0] / nc, c[1] / nc, c[2] / nc])
    b2 = cross(b3, b1)
    return n, np.array([[b1[i], b2[i], b3[i]] for i in range(3)])


@TemplateSystem.define("PositionTrackingController_", scope=sys.modules[__name__])
def PositionTrackingController_(T):
    class Impl(LeafSystem_[T]):
        """Tracking outer loop (7.5) with thrust and attitude extraction (module doc).

        Input ports ``position`` (3) [m], ``velocity`` (3) [m/s] (from the positioning
        system), ``trajectory`` (15) [chi_d and four derivatives].
        Output ports ``thrust`` (1) [N] and ``attitude_reference`` (15) = [R_d (9),
        Omega_d (3), Omega_d' (3)] for the inner loop; between two updates R_d is carried
        forward as `R_d(t_k) exp((t - t_k) hat Omega_d)` so the inner loop sees a smooth
        reference. ``thrust_acceleration`` (3): the commanded T.
        Discrete state (18), updated every `period` s at `offset` (the measurement
        latency, so the update reads the sample of the same instant).

        Keyword arguments: ``body`` (RigidBodyParams: m, g), ``k_x``, ``k_v`` (scalars or
        SPD 3x3), ``heading`` (v_d), ``heading_mode`` ("fixed" or "velocity"),
        ``omega_terms`` (bool), ``period``, ``offset``.
        """

        def _construct(self, body=None, *, k_x=4.0, k_v=4.0, heading=(0.0, -1.0, 0.0),
                       heading_mode="fixed", omega_terms=True, period=OUTER_PERIOD,
                       offset=1e-4, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.body = RigidBodyParams() if body is None else body
            self.k_x = gain_matrix(k_x, "k_x")
            self.k_v = gain_matrix(k_v, "k_v")
            self.heading = np.asarray(heading, dtype=float)
            if self.heading.shape != (3,) or np.linalg.norm(self.heading) < 1e-9:
                raise ValueError(f"PositionTrackingController: heading must be a non-zero "
                                 f"3-vector, got {heading!r}")
            if not (period > 0 and 0 <= offset < period):
                raise ValueError("PositionTrackingController: need period > 0 and "
                                 "0 <= offset < period")
            if heading_mode not in ("fixed", "velocity"):
                raise ValueError(f"PositionTrackingController: heading_mode must be 'fixed' or "
                                 f"'velocity', got {heading_mode!r}")
            self.heading_mode = heading_mode
            self.omega_terms = bool(omega_terms)
            self.period, self.offset = float(period), float(offset)
            self.position_port = self.DeclareVectorInputPort("position", 3)
            self.velocity_port = self.DeclareVectorInputPort("velocity", 3)
            self.trajectory_port = self.DeclareVectorInputPort("trajectory", TRAJECTORY_SIZE)
            x0 = np.zeros(_STATE)
            x0[0] = self.body.m * self.body.g
            x0[1:10] = np.eye(3).reshape(9)
            self.state_index = self.DeclareDiscreteState(BasicVector_[T](x0))
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
            self.DeclareVectorOutputPort("thrust", 1, self._calc_thrust,
                                         prerequisites_of_calc={self.all_state_ticket()})
            self.DeclareVectorOutputPort(
                "attitude_reference", REFERENCE_SIZE, self._calc_reference,
                prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()})
            self.DeclareVectorOutputPort("thrust_acceleration", 3, self._calc_T,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.body, k_x=other.k_x, k_v=other.k_v,
                            heading=other.heading, heading_mode=other.heading_mode,
                            omega_terms=other.omega_terms,
                            period=other.period, offset=other.offset, converter=converter)

        def command(self, position, velocity, trajectory):
            """(u_t [N], R_d, Omega_d, Omega_d', T) for one measurement (plain function)."""
            traj = np.asarray(trajectory)
            chi_d, v_d, a_d, j_d, s_d = (traj[3 * k:3 * k + 3] for k in range(5))
            e_x = np.asarray(position) - chi_d
            e_v = np.asarray(velocity) - v_d
            g_e3 = np.array([0.0, 0.0, self.body.g])
            T_cmd = -g_e3 + a_d - self.k_x @ e_x - self.k_v @ e_v
            if self.omega_terms:
                a = -self.k_x @ e_x - self.k_v @ e_v
                T1 = j_d - self.k_x @ e_v - self.k_v @ a
                T2 = s_d - self.k_x @ a - self.k_v @ (-self.k_x @ e_v - self.k_v @ a)
            else:
                T1 = T2 = np.zeros(3) * T_cmd[0]
            T_jet = np.array([Jet(T_cmd[i], T1[i], T2[i]) for i in range(3)], dtype=object)
            n, Rj = extract_thrust_attitude(T_jet, self._heading_vector(v_d, a_d, j_d))
            R_d = np.vectorize(lambda e: e.v, otypes=[object])(Rj)
            R1 = np.vectorize(lambda e: e.d1, otypes=[object])(Rj)
            R2 = np.vectorize(lambda e: e.d2, otypes=[object])(Rj)
            Omega_d = vee(R_d.T @ R1)
            Omega_d_dot = vee(R1.T @ R1 + R_d.T @ R2)
            return self.body.m * n.v, R_d, Omega_d, Omega_d_dot, T_cmd

        def _heading_vector(self, v_d, a_d, j_d):
            """v_d of the extraction: fixed, or `u x e3` with u the direction of the
            desired velocity (b1d along the travel), as Jets in time."""
            speed2 = value_of(dot(v_d, v_d))
            if self.heading_mode == "fixed" or speed2 < 1e-6:
                return self.heading
            if self.omega_terms:
                vel = np.array([Jet(v_d[i], a_d[i], j_d[i]) for i in range(3)], dtype=object)
            else:  # no rate terms: the heading as a constant of the instant
                vel = np.array([Jet(v_d[i], 0.0 * a_d[i], 0.0 * a_d[i]) for i in range(3)],
                               dtype=object)
            n = sqrt(dot(vel, vel))
            u = np.array([vel[0] / n, vel[1] / n, vel[2] / n])
            return np.array([u[1], -u[0], 0.0 * u[2]])  # u x e3

        def _update(self, context, discrete_state):
            u_t, R_d, Omega_d, Omega_d_dot, _ = self.command(
                self.position_port.Eval(context), self.velocity_port.Eval(context),
                self.trajectory_port.Eval(context))
            x = np.concatenate([[u_t], np.asarray(R_d).reshape(9), Omega_d, Omega_d_dot,
                                [context.get_time(), 1.0 + 0.0 * u_t]])
            discrete_state.get_mutable_vector().SetFromVector(x)

        def _calc_thrust(self, context, output):
            output.SetFromVector([context.get_discrete_state_vector().GetAtIndex(0)])

        def _calc_reference(self, context, output):
            x = context.get_discrete_state_vector().CopyToVector()
            R_k, Omega_k, Omega_dot = x[1:10].reshape(3, 3), x[10:13], x[13:16]
            dt = context.get_time() - x[16]
            if value_of(x[17]) == 0:  # no update yet: hold the initial reference
                dt = 0.0 * dt
            R = R_k @ exp(np.array([dt * w for w in Omega_k]))
            output.SetFromVector(np.concatenate([R.reshape(9), Omega_k + dt * Omega_dot,
                                                 Omega_dot]))

        def _calc_T(self, context, output):
            output.SetFromVector(self.command(
                self.position_port.Eval(context), self.velocity_port.Eval(context),
                self.trajectory_port.Eval(context))[4])

    return Impl


PositionTrackingController = PositionTrackingController_[None]
