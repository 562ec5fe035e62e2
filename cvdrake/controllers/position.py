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
torque in steady flight, which a quadrotor has little of). The inner loop also needs
`Omega_d` and `Omega_d'`: `R_d` is a function of `T`,
so they follow from `T'` and `T''` by exact second-order differentiation (`Jet`), with

    T'  = chi_d''' - k_x e_v - k_v a,         a  = -k_x e_x - k_v e_v
    T'' = chi_d'''' - k_x a - k_v (-k_x e_v - k_v a)

i.e. the closed-loop terms evaluated on the ideal error dynamics (7.6) (documented choice:
no inner-loop state enters them). `omega_terms=False` sets Omega_d = Omega_d' = 0, the variant
some peer controllers use, so the difference can be shown.

Integral action (not in the thesis; off by default, `k_i = 0`): the tracking loop adds
`-zeta` to (7.5), with `zeta` the integral term `k_i int e_x dt` [m/s^2] held in the
command. Each update adds `period k_i e_x` (an update after a command that is not yet valid
adds nothing) and clips every entry to `[-integral_limit, integral_limit]` (anti-windup: a
clipped integrator stops growing). The ideal error dynamics become
`e_x''' = -k_x e_x' - k_v e_x'' - k_i e_x` (stable per axis when `k_x k_v > k_i`), and T',
T'' above take `zeta' = k_i e_x`, `zeta'' = k_i e_v` on the entries that are not clipped.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.symbolic import if_then_else
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import gain_matrix
from cvdrake.layouts import Layout
from cvdrake.params import RigidBodyParams
from cvdrake.paths import Path
from cvdrake.references import REFERENCE_SIZE, TRAJECTORY_SIZE
from cvdrake.scalar import Jet, clip, cross, dot, is_symbolic, select, sqrt, value_of
from cvdrake.so3 import exp, vee

__all__ = ["extract_thrust_attitude", "carried_reference", "PositionTrackingController",
           "PositionTrackingController_", "PathFollowingController", "PathFollowingController_",
           "ThrustProjection", "ThrustProjection_", "thrust_alignment", "OUTER_PERIOD",
           "COMMAND", "COMMAND_SIZE", "INTEGRAL_LIMIT"]

OUTER_PERIOD = 0.01  # s, the positioning system's rate
COMMAND = Layout([("u_t", 1), ("R_d", 9), ("Omega_d", 3), ("Omega_d_dot", 3), ("zeta", 3),
                  ("t_k", 1), ("valid", 1)])
"""An outer loop's held command: u_t [N], R_d (row-major), Omega_d, Omega_d', zeta (the
integral term [m/s^2], zero without integral action), the time of the update t_k and its
flag (1 once an update has run)."""
COMMAND_SIZE = COMMAND.size()
INTEGRAL_LIMIT = 2.0  # m/s^2, the integral term's bound per axis by default


# implements: (7.3) (7.7) (7.8) -- z down, ERRATA 1, 11
def extract_thrust_attitude(T, v_d):
    """(u_t / m, R_d) from the thrust acceleration `T` (3) and heading vector `v_d` (3),
    (7.7)-(7.8) with ERRATA 11; scalar-generic (float, AutoDiffXd, Jet). ValueError where
    R_d is undefined: a zero thrust acceleration, or b3d parallel to v_d."""
    n = sqrt(dot(T, T))
    if not is_symbolic(n) and not value_of(n) > 1e-9:
        raise ValueError("outer loop: the commanded thrust acceleration is zero (or not "
                         "finite): the attitude reference R_d is undefined")
    b3 = np.array([-T[0] / n, -T[1] / n, -T[2] / n])
    c = cross(b3, v_d)
    nc = sqrt(dot(c, c))
    if not is_symbolic(nc) and not value_of(nc) > 1e-9:
        raise ValueError("outer loop: the thrust direction b3d is parallel to the heading "
                         "vector v_d: the heading of R_d is undefined")
    b1 = np.array([c[0] / nc, c[1] / nc, c[2] / nc])
    b2 = cross(b3, b1)
    return n, np.array([[b1[i], b2[i], b3[i]] for i in range(3)])


def _heading_jets(mode, fixed, v, a, j, rate_terms):
    """v_d of the extraction as Jets in time: the fixed vector, or `u x e3` with u the
    direction of the horizontal part of the velocity v (derivatives a, j; dropped without
    rate terms). Below 1 mm/s of horizontal speed the direction of travel is undefined and
    the fixed vector is used."""
    symbolic = is_symbolic(v)
    if mode == "fixed" or (not symbolic and value_of(v[0] * v[0] + v[1] * v[1]) < 1e-6):
        return fixed
    if rate_terms:
        vel = [Jet(v[i], a[i], j[i]) for i in range(2)]
    else:  # no rate terms: the heading as a constant of the instant
        vel = [Jet(v[i], 0.0 * a[i], 0.0 * a[i]) for i in range(2)]
    n = sqrt(vel[0] * vel[0] + vel[1] * vel[1])
    u = [vel[0] / n, vel[1] / n]
    moving = [u[1], -u[0], 0.0 * u[0]]  # u x e3
    if not symbolic:
        return np.array(moving, dtype=object)
    slow = v[0] * v[0] + v[1] * v[1] < 1e-6
    return np.array([Jet(if_then_else(slow, f, m.v), if_then_else(slow, 0.0, m.d1),
                         if_then_else(slow, 0.0, m.d2)) for f, m in zip(fixed, moving)],
                    dtype=object)


def _attitude_from_jets(T_jet, v_d):
    """(u_t / m, R_d, Omega_d, Omega_d') from the thrust acceleration as Jets in time."""
    n, Rj = extract_thrust_attitude(T_jet, v_d)
    R_d = np.vectorize(lambda e: e.v, otypes=[object])(Rj)
    R1 = np.vectorize(lambda e: e.d1, otypes=[object])(Rj)
    R2 = np.vectorize(lambda e: e.d2, otypes=[object])(Rj)
    return n.v, R_d, vee(R_d.T @ R1), vee(R1.T @ R1 + R_d.T @ R2)


def carried_reference(command, t):
    """The inner loop's reference (15) = [R_d (9), Omega_d (3), Omega_d' (3)] at time `t`
    from an outer loop's held `command` (COMMAND_SIZE, its discrete state; the integral term
    is not read): `R_d(t_k) exp((t - t_k) hat Omega_d)`, `Omega_d + (t - t_k) Omega_d'`;
    before the first update (flag 0) the initial reference itself. Scalar-generic (the flag
    through `if_then_else` for Expression)."""
    x, L = command, COMMAND
    R_k = np.asarray(x[L["R_d"]]).reshape(3, 3)
    Omega_k, Omega_dot = x[L["Omega_d"]], x[L["Omega_d_dot"]]
    t_k, valid = x[L.offset("t_k")], x[L.offset("valid")]
    if is_symbolic(valid):
        dt = if_then_else(valid == 0, 0.0, t - t_k)
    else:
        dt = t - t_k if value_of(valid) != 0 else 0.0 * (t - t_k)
    R = R_k @ exp(np.array([dt * w for w in Omega_k]))
    return np.concatenate([R.reshape(9), Omega_k + dt * Omega_dot, Omega_dot])


class _OuterLoop:
    """Ports, state and inner-loop reference shared by the outer loops (LeafSystem mixin):
    a subclass defines `_inputs_declare()` and `command(context) -> (u_t, R_d, Omega_d,
    Omega_d', T, zeta)` (zeta: the integral term after the update)."""

    def _declare_outer(self, body, heading, heading_mode, omega_terms, period, offset):
        self.body = RigidBodyParams() if body is None else body
        self.m, self.g = self.body.m, self.body.g  # what the laws read (numbers to lift)
        self.heading = np.asarray(heading, dtype=float)
        if self.heading.shape != (3,) or np.linalg.norm(self.heading) < 1e-9:
            raise ValueError(f"{type(self).__name__.split('_')[0]}: heading must be a "
                             f"non-zero 3-vector, got {heading!r}")
        if heading_mode not in ("fixed", "velocity"):
            raise ValueError(f"heading_mode must be 'fixed' or 'velocity', got {heading_mode!r}")
        if not (period > 0 and 0 <= offset < period):
            raise ValueError("outer loop: need period > 0 and 0 <= offset < period")
        self.heading_mode = heading_mode
        self.omega_terms = bool(omega_terms)
        self.period, self.offset = float(period), float(offset)
        self.position_port = self.DeclareVectorInputPort("position", 3)
        self.velocity_port = self.DeclareVectorInputPort("velocity", 3)
        self._inputs_declare()
        x0 = np.zeros(COMMAND_SIZE)
        x0[COMMAND["u_t"]] = self.body.m * self.body.g
        x0[COMMAND["R_d"]] = np.eye(3).reshape(9)
        command_state = self.DeclareDiscreteState(BasicVector_[self._T](x0))
        # the first command comes from the measurements and the reference at the start, so
        # the inner loop steers toward the true R_d from t = 0 (not toward R_d = I)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
        self.DeclareVectorOutputPort("thrust", 1, self._calc_thrust,
                                     prerequisites_of_calc={self.all_state_ticket()})
        # the held command itself (for a sampled inner loop that carries the reference)
        self.DeclareStateOutputPort("command", command_state)
        self.DeclareVectorOutputPort(
            "attitude_reference", REFERENCE_SIZE, self._calc_reference,
            prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("thrust_acceleration", 3, self._calc_T,
                                     prerequisites_of_calc={self.all_input_ports_ticket(),
                                                            self.time_ticket()})

    def _held_command(self, command, t):
        u_t, R_d, Omega_d, Omega_d_dot, _, zeta = command
        return np.concatenate([[u_t], np.asarray(R_d).reshape(9), Omega_d, Omega_d_dot, zeta,
                               [t, 1.0 + 0.0 * u_t]])

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetFromVector(
            self._held_command(self.command(context), context.get_time()))

    def set_initial_command(self, context, position, velocity):
        """Set the held command in this system's `context` to the one for the measurement
        (`position` [m], `velocity` [m/s]) at the context's time (the trajectory input, if
        any, is evaluated there): the first reference the inner loop samples is then the
        true one, before any update has run."""
        args = [np.asarray(position), np.asarray(velocity)]
        if getattr(self, "trajectory_port", None) is not None:
            args.append(self.trajectory_port.Eval(context))
        context.SetDiscreteState(self._held_command(self.command_at(*args),
                                                    context.get_time()))

    def _calc_thrust(self, context, output):
        output.SetFromVector([context.get_discrete_state_vector().GetAtIndex(0)])

    def _calc_reference(self, context, output):
        output.SetFromVector(carried_reference(context.get_discrete_state_vector().CopyToVector(),
                                               context.get_time()))

    def _calc_T(self, context, output):
        output.SetFromVector(self.command(context)[4])


@TemplateSystem.define("PositionTrackingController_", scope=sys.modules[__name__])
def PositionTrackingController_(T):
    class Impl(LeafSystem_[T], _OuterLoop):
        """Tracking outer loop (7.5) with thrust and attitude extraction (module doc).

        Input ports ``position`` (3) [m], ``velocity`` (3) [m/s] (from the positioning
        system), ``trajectory`` (15) [chi_d and four derivatives].
        Output ports ``thrust`` (1) [N] and ``attitude_reference`` (15) = [R_d (9),
        Omega_d (3), Omega_d' (3)] for the inner loop; between two updates R_d is carried
        forward as `R_d(t_k) exp((t - t_k) hat Omega_d)` so the inner loop sees a smooth
        reference. ``thrust_acceleration`` (3): the commanded T; ``command``
        (COMMAND_SIZE): the held command (the discrete state, see `carried_reference`).
        Discrete state (COMMAND_SIZE), set at initialisation from the inputs at the start (the
        measured state and the trajectory at t = 0) and updated every `period` s at
        `offset` (the measurement latency, so the update reads the sample of the same
        instant).

        Keyword arguments: ``body`` (RigidBodyParams: m, g), ``k_x``, ``k_v`` (scalars or
        SPD 3x3), ``k_i`` [1/s^3] (the integral gain: a number, a diagonal or a symmetric
        positive semi-definite 3x3; 0: no integral action), ``integral_limit`` [m/s^2]
        (the integral term's bound per axis),
        ``heading`` (v_d), ``heading_mode`` ("fixed" or "velocity"), ``omega_terms``
        (bool), ``period``, ``offset``.
        """

        _T = T

        def _construct(self, body=None, *, k_x=4.0, k_v=4.0, k_i=0.0,
                       integral_limit=INTEGRAL_LIMIT, heading=(0.0, -1.0, 0.0),
                       heading_mode="fixed", omega_terms=True, period=OUTER_PERIOD,
                       offset=1e-4, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.k_x = gain_matrix(k_x, "k_x")
            self.k_v = gain_matrix(k_v, "k_v")
            self.k_i = gain_matrix(k_i, "k_i", zero=True)
            self.integral_limit = float(integral_limit)
            if not (np.isfinite(self.integral_limit) and self.integral_limit > 0):
                raise ValueError("PositionTrackingController: integral_limit must be a finite "
                                 f"number > 0 [m/s^2], got {integral_limit!r}")
            self._declare_outer(body, heading, heading_mode, omega_terms, period, offset)

        def _inputs_declare(self):
            self.trajectory_port = self.DeclareVectorInputPort("trajectory", TRAJECTORY_SIZE)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.body, k_x=other.k_x, k_v=other.k_v, k_i=other.k_i,
                            integral_limit=other.integral_limit, heading=other.heading,
                            heading_mode=other.heading_mode,
                            omega_terms=other.omega_terms, period=other.period,
                            offset=other.offset, converter=converter)

        def command(self, context):
            """`command_at` on the values of the position, velocity and trajectory ports in
            `context`."""
            return self.command_at(self.position_port.Eval(context),
                                   self.velocity_port.Eval(context),
                                   self.trajectory_port.Eval(context),
                                   context.get_discrete_state_vector().CopyToVector())

        def _integral(self, e_x, e_v, previous):
            """(zeta after this update, zeta', zeta'') from the held command `previous`
            (None: none yet) and the errors (module doc)."""
            if previous is None:  # as after a command that is not valid: zeta = 0
                previous = np.zeros(COMMAND_SIZE)
            zeta, rate, rate_dot = [], [], []
            held, valid = previous[COMMAND["zeta"]], previous[COMMAND.offset("valid")]
            k_e, k_e_dot = self.k_i @ e_x, self.k_i @ e_v
            for i in range(3):
                raw = held[i] + valid * self.period * k_e[i]
                zeta.append(clip(raw, -self.integral_limit, self.integral_limit))
                if is_symbolic(raw, self.integral_limit):
                    inside = select(raw * raw < self.integral_limit * self.integral_limit,
                                    1.0, 0.0)
                else:
                    inside = 1.0 if abs(raw) < self.integral_limit else 0.0
                rate.append(inside * k_e[i])
                rate_dot.append(inside * k_e_dot[i])
            return np.array(zeta), np.array(rate), np.array(rate_dot)

        # implements: (7.1)-(7.8) -- z down, ERRATA 1, 11
        def command_at(self, position, velocity, trajectory, previous=None):
            """(u_t [N], R_d, Omega_d, Omega_d', T, zeta) for one measurement after the held
            command `previous` (COMMAND_SIZE; None: none, zeta starts at 0) (plain
            function)."""
            traj = np.asarray(trajectory)
            chi_d, v_d, a_d, j_d, s_d = (traj[3 * k:3 * k + 3] for k in range(5))
            e_x = np.asarray(position) - chi_d
            e_v = np.asarray(velocity) - v_d
            g_e3 = np.array([0.0, 0.0, self.g])
            zeta, zeta1, zeta2 = self._integral(e_x, e_v, previous)
            a = -self.k_x @ e_x - self.k_v @ e_v - zeta
            T_cmd = -g_e3 + a_d + a
            if self.omega_terms:
                a1 = -self.k_x @ e_v - self.k_v @ a - zeta1
                T1 = j_d + a1
                T2 = s_d - self.k_x @ a - self.k_v @ a1 - zeta2
            else:
                T1 = T2 = np.zeros(3) * T_cmd[0]
            T_jet = np.array([Jet(T_cmd[i], T1[i], T2[i]) for i in range(3)], dtype=object)
            heading = _heading_jets(self.heading_mode, self.heading, v_d, a_d, j_d,
                                    self.omega_terms)
            n, R_d, Omega_d, Omega_d_dot = _attitude_from_jets(T_jet, heading)
            return self.m * n, R_d, Omega_d, Omega_d_dot, T_cmd, zeta

    return Impl


@TemplateSystem.define("PathFollowingController_", scope=sys.modules[__name__])
def PathFollowingController_(T):
    class Impl(LeafSystem_[T], _OuterLoop):
        """Path-following outer loop (§7.2) in the z-down frame.

        Height: f_z = z - z_0, `f_z'' = f_z''(z) z'^2 + f_z'(z) z''` (ERRATA 12; the first
        term vanishes for this f_z), with `f_z'' = -k_z1 f_z - k_z2 f_z'`. Plane: the
        transversal alpha1 and tangential alpha2 of `path` (cvdrake.paths) obey
        `alpha1'' = -k_t1 alpha1 - k_t2 alpha1'` and `alpha2'' = -k_s (alpha2' - v g)` with
        v the desired speed and g the rate of alpha2 per metre along the path; the
        accelerations come from `[grad alpha1; grad alpha2] (x'', y'') = (alpha'' - v^T H v)`,
        whose matrix is (7.19) up to the factor u_t/m (singular where the gradients are
        dependent, e.g. a circle's centre). The acceleration is turned into thrust and
        attitude as in the tracking loop; Omega_d and Omega_d' come from the derivatives
        of the law along the ideal closed loop (two Jet passes). With
        ``heading_mode="velocity"`` b1d follows the path's tangent at the vehicle's position.

        Input ports ``position`` (3), ``velocity`` (3). Outputs as PositionTrackingController
        (the discrete state likewise set at initialisation from the measured state),
        plus ``path_errors`` (3) = (alpha1 [m], alpha2' - v g, f_z [m]).
        Keyword arguments: ``path`` (a `cvdrake.paths.Path` with closed forms: circle, line
        or sinusoid; default the unit circle), ``speed`` [m/s], ``height_z`` (z_0, m, z down),
        ``k_t`` (k_t1, k_t2), ``k_s``, ``k_z`` (k_z1, k_z2), ``body``, ``heading``,
        ``heading_mode``, ``omega_terms``, ``period``, ``offset``.
        """

        _T = T

        def _construct(self, path=None, *, speed=1.0, height_z=-1.0, k_t=(4.0, 4.0), k_s=2.0,
                       k_z=(4.0, 4.0), body=None, heading=(0.0, -1.0, 0.0),
                       heading_mode="velocity", omega_terms=True, period=OUTER_PERIOD,
                       offset=1e-4, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.path = Path.circle(1.0) if path is None else path
            if not isinstance(self.path, Path) or not self.path.has_closed_forms:
                raise ValueError("PathFollowingController: path must be a planar Path with "
                                 "closed forms (Path.circle, Path.line or Path.sinusoid), got "
                                 f"{getattr(self.path, 'name', self.path)!r}")
            if not np.isfinite(speed):
                raise ValueError(f"PathFollowingController: speed must be finite, got {speed}")
            for name, gains in (("k_t", k_t), ("k_z", k_z)):
                if len(gains) != 2 or min(gains) <= 0:
                    raise ValueError(f"PathFollowingController: {name} must be two positive "
                                     f"gains, got {gains!r}")
            if not k_s > 0:
                raise ValueError(f"PathFollowingController: k_s must be > 0, got {k_s}")
            self.speed, self.height_z = float(speed), float(height_z)
            # the path's numbers as an attribute the formulas read (a compiled form lifts
            # them to variables, so one serves every circle, line or sinusoid)
            self.path_numbers = np.array(self.path.numbers, dtype=float)
            self.k_t, self.k_s, self.k_z = tuple(map(float, k_t)), float(k_s), \
                tuple(map(float, k_z))
            self._declare_outer(body, heading, heading_mode, omega_terms, period, offset)
            self.DeclareVectorOutputPort("path_errors", 3, self._calc_errors,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _inputs_declare(self):
            pass

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.path, speed=other.speed, height_z=other.height_z,
                            k_t=other.k_t, k_s=other.k_s, k_z=other.k_z, body=other.body,
                            heading=other.heading, heading_mode=other.heading_mode,
                            omega_terms=other.omega_terms, period=other.period,
                            offset=other.offset, converter=converter)

        # implements: (7.12)-(7.17) (7.19) -- z down, ERRATA 12
        def acceleration(self, p, v):
            """Commanded acceleration (3) and the path errors at position p, velocity v."""
            a1, g1, h1, _, g2, h2 = self.path.functions(p[0], p[1], self.path_numbers)
            vx, vy = v[0], v[1]
            a1_dot = g1[0] * vx + g1[1] * vy
            a2_dot = g2[0] * vx + g2[1] * vy
            q1 = vx * (h1[0][0] * vx + h1[0][1] * vy) + vy * (h1[1][0] * vx + h1[1][1] * vy)
            q2 = vx * (h2[0][0] * vx + h2[0][1] * vy) + vy * (h2[1][0] * vx + h2[1][1] * vy)
            target = self.speed * self.path.tangent_gain(p[0], p[1], self.path_numbers)
            w1 = -self.k_t[0] * a1 - self.k_t[1] * a1_dot - q1
            w2 = -self.k_s * (a2_dot - target) - q2
            det = g1[0] * g2[1] - g1[1] * g2[0]
            ax = (g2[1] * w1 - g1[1] * w2) / det
            ay = (-g2[0] * w1 + g1[0] * w2) / det
            f_z = p[2] - self.height_z
            az = -self.k_z[0] * f_z - self.k_z[1] * v[2]
            return np.array([ax, ay, az]), np.array([a1, a2_dot - target, f_z])

        def command(self, context):
            """`command_at` on the values of the position, velocity and trajectory ports in
            `context`."""
            return self.command_at(self.position_port.Eval(context),
                                   self.velocity_port.Eval(context))

        # implements: (7.9)-(7.11) (7.14) -- z-down rows, ERRATA 1, 12
        def command_at(self, position, velocity):
            """(u_t [N], R_d, Omega_d, Omega_d', T, zeta = 0) for one measurement (plain
            function)."""
            p, v = np.asarray(position), np.asarray(velocity)
            if not is_symbolic(p):  # (a compiled form sees a singular point as non-finite)
                self.path.check_point(value_of(p[0]), value_of(p[1]))
            a, _ = self.acceleration(p, v)
            g_e3 = np.array([0.0, 0.0, self.g])
            if self.omega_terms:
                # along the ideal closed loop p' = v, v' = a: pass 1 gives a', pass 2 a''
                a1 = self._flow(p, v, a, np.zeros(3) * a[0], "d1")
                a2 = self._flow(p, v, a, a1, "d2")
            else:
                a1 = a2 = np.zeros(3) * a[0]
            T_jet = np.array([Jet(a[i] - g_e3[i], a1[i], a2[i]) for i in range(3)],
                             dtype=object)
            heading = self.heading if self.heading_mode == "fixed" else \
                self._tangent_heading(p, v, a)
            n, R_d, Omega_d, Omega_d_dot = _attitude_from_jets(T_jet, heading)
            return self.m * n, R_d, Omega_d, Omega_d_dot, a - g_e3, np.zeros(3) * n

        def _tangent_heading(self, p, v, a):
            """v_d = t x e3 with t the path's unit tangent (direction of travel) at the
            position, as Jets along the ideal closed loop (b1d along the path)."""
            if self.omega_terms:
                pj = [Jet(p[0], v[0], a[0]), Jet(p[1], v[1], a[1])]
            else:
                pj = [Jet(p[0], 0.0 * v[0], 0.0 * v[0]), Jet(p[1], 0.0 * v[1], 0.0 * v[1])]
            _, g1, _, _, g2, _ = self.path.functions(pj[0], pj[1], self.path_numbers)
            n = sqrt(g1[0] * g1[0] + g1[1] * g1[1])
            t = [g1[1] / n, -g1[0] / n]
            along = g2[0] * t[0] + g2[1] * t[1]
            if is_symbolic(along):
                sign = if_then_else(along.v < 0, -1.0, 1.0)
                t = [t[0] * sign, t[1] * sign]
            elif value_of(along) < 0:
                t = [-t[0], -t[1]]
            return np.array([t[1], -t[0], 0.0 * t[0]], dtype=object)

        def _flow(self, p, v, a, a_dot, which):
            pj = np.array([Jet(p[i], v[i], a[i]) for i in range(3)], dtype=object)
            vj = np.array([Jet(v[i], a[i], a_dot[i]) for i in range(3)], dtype=object)
            acc, _ = self.acceleration(pj, vj)
            return np.array([getattr(e, which) for e in acc])

        def _calc_errors(self, context, output):
            p = self.position_port.Eval(context)
            output.SetFromVector(self.acceleration(p, self.velocity_port.Eval(context))[1])

    return Impl


@TemplateSystem.define("ThrustProjection_", scope=sys.modules[__name__])
def ThrustProjection_(T):
    class Impl(LeafSystem_[T]):
        """The thrust of Lee, Leok and McClamroch (2010) in a cascade: the outer loop's
        `u_t = m |T|` projected on the body's thrust axis, `u_t (R_d e3 . R e3)`, so the
        thrust that reaches the desired direction is the one asked for while the body is
        still turning (a tilted body gets less thrust; past 90 deg from R_d it is
        negative, which one-way rotors clip).

        Input ports ``thrust`` (1) [N], ``R`` (9, row-major: the attitude the inner law
        reads), ``reference`` (15: R_d first, the inner law's reference); output port
        ``thrust`` (1) [N]."""

        def _construct(self, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("thrust", 1)
            self.DeclareVectorInputPort("R", 9)
            self.DeclareVectorInputPort("reference", REFERENCE_SIZE)
            self.DeclareVectorOutputPort("thrust", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter)

        def _calc(self, context, output):
            u = self.get_input_port(0).Eval(context)[0]
            output.SetFromVector([u * thrust_alignment(self.get_input_port(1).Eval(context),
                                                       self.get_input_port(2).Eval(context))])

    return Impl


def thrust_alignment(R, reference):
    """`R_d e3 . R e3` for the attitude `R` (9, row-major) and a reference (R_d in its first
    9 entries, row-major): the cosine of the angle between desired and actual thrust axes."""
    return reference[2] * R[2] + reference[5] * R[5] + reference[8] * R[8]


PositionTrackingController = PositionTrackingController_[None]
PathFollowingController = PathFollowingController_[None]
ThrustProjection = ThrustProjection_[None]
