import numpy as np
import pytest

from cvdrake import so3
from cvdrake.controllers.position import (
    COMMAND,
    COMMAND_SIZE,
    PositionTrackingController,
    extract_thrust_attitude,
)
from cvdrake.params import QuadrotorParams
from cvdrake.references import circle, figure_eight, hover_at, line, trajectory_at
from cvdrake.vehicles import Quadrotor

Q = QuadrotorParams()


# checks: (7.3) (7.7) (7.8)
def test_extraction_inverts_the_thrust_acceleration_in_the_z_down_frame():
    rng = np.random.default_rng(2)
    for _ in range(100):
        T = rng.normal(size=3) + np.array([0.0, 0.0, -9.8])
        v_d = rng.normal(size=3)
        n, R_d = extract_thrust_attitude(T, v_d)
        assert so3.is_rotation(R_d, 1e-12)
        assert np.allclose(-n * R_d[:, 2], T)  # T = -(u_t/m) R_d e3 (7.3)
        assert abs(R_d[:, 0] @ v_d) < 1e-12  # b1d is perpendicular to v_d (ERRATA 11)
    n, R_d = extract_thrust_attitude(np.array([0.0, 0.0, -9.8]), np.array([0.0, -1.0, 0.0]))
    assert n == pytest.approx(9.8) and np.allclose(R_d, np.eye(3))  # hover, yaw 0


# checks: (7.1) (7.6) -- T', T'' along the error dynamics, with and without integral action
@pytest.mark.parametrize("heading_mode, k_i", [("fixed", 0.0), ("velocity", 0.0),
                                               ("fixed", [1.5, 0.5, 2.0])])
def test_omega_d_and_its_rate_are_the_derivatives_of_the_extracted_attitude(heading_mode, k_i):
    ctrl = PositionTrackingController(Q.body, heading_mode=heading_mode,
                                      heading=(1.0, 0.0, 0.0), k_i=k_i)
    spec = circle(1.0, 3.3, ramp_time=2.0)
    k_x, k_v, K_i = ctrl.k_x, ctrl.k_v, ctrl.k_i
    # a state whose errors follow the ideal error dynamics (7.6) exactly: e_x' = e_v,
    # e_v' = -k_x e_x - k_v e_v - zeta, zeta' = k_i e_x (zeta held in the command)
    e0, ev0 = np.array([0.05, -0.02, 0.03]), np.array([0.1, 0.0, -0.05])
    zeta0 = np.array([0.2, -0.1, 0.3]) if np.any(ctrl.k_i) else np.zeros(3)
    M = np.block([[np.zeros((3, 3)), np.eye(3), np.zeros((3, 3))],
                  [-k_x, -k_v, -np.eye(3)],
                  [K_i, np.zeros((3, 6))]])
    from scipy.linalg import expm

    def at(t):
        e = expm(M * t) @ np.concatenate([e0, ev0, zeta0])
        traj = trajectory_at(spec, t)
        held = np.zeros(COMMAND_SIZE)
        held[COMMAND["zeta"]] = e[6:9]  # not valid (flag 0): the update adds nothing
        return ctrl.command_at(traj[0:3] + e[0:3], traj[3:6] + e[3:6], traj, held)

    for t in [0.5, 1.5, 3.0]:
        h = 1e-5
        _, R, W, Wd, _, zeta = at(t)
        _, Rp, Wp, _, _, _ = at(t + h)
        _, Rm, Wm, _, _, _ = at(t - h)
        assert np.allclose(so3.vee(R.T @ (Rp - Rm) / (2 * h)), W, atol=1e-6)
        assert np.allclose((Wp - Wm) / (2 * h), Wd, atol=1e-4)
        assert np.allclose(zeta, (expm(M * t) @ np.concatenate([e0, ev0, zeta0]))[6:9])


def test_without_omega_terms_the_reference_rates_are_zero():
    ctrl = PositionTrackingController(Q.body, omega_terms=False)
    traj = trajectory_at(circle(1.0, 3.3), 0.7)
    _, _, W, Wd, _, _ = ctrl.command_at(traj[0:3], traj[3:6], traj)
    assert np.all(W == 0) and np.all(Wd == 0)


def test_trajectory_derivatives_are_consistent_with_a_smooth_start():
    spec = circle(1.5, 2.0, ramp_time=2.0, center=(0.5, 0.0, -2.0))
    for t in [0.01, 0.4, 1.3, 1.99, 2.01, 2.7]:  # away from the C4 seams at the ramp ends
        h = 1e-5
        a = trajectory_at(spec, t).reshape(5, 3)
        d = (trajectory_at(spec, t + h) - trajectory_at(spec, t - h)).reshape(5, 3) / (2 * h)
        assert np.allclose(d[:4], a[1:], atol=1e-6 * max(1, np.abs(a).max()))
    assert np.allclose(trajectory_at(spec, 0.0)[3:], 0.0)  # starts at rest
    v = trajectory_at(spec, 5.0)[3:6]
    assert np.linalg.norm(v) == pytest.approx(2.0)
    assert np.allclose(trajectory_at(hover_at([1, 2, 3]), 4.0), np.r_[1, 2, 3, np.zeros(12)])
    with pytest.raises(ValueError, match="radius"):
        circle(0.0, 1.0)


def test_a_held_circle_waits_at_its_start_point_then_ramps_as_a_delayed_copy():
    held = circle(1.0, 3.3, ramp_time=3.0, hold_time=6.0, phase=0.4)
    plain = circle(1.0, 3.3, ramp_time=3.0, phase=0.4)
    for t in [0.0, 2.0, 5.999]:
        assert np.allclose(trajectory_at(held, t), trajectory_at(plain, 0.0), atol=1e-12)
    for t in [6.0, 6.5, 8.0, 12.0]:
        assert np.allclose(trajectory_at(held, t), trajectory_at(plain, t - 6.0), atol=1e-12)
    with pytest.raises(ValueError, match="hold_time"):
        circle(1.0, 1.0, hold_time=-1.0)


def test_priority_mixer_keeps_torques_and_gives_way_on_thrust():
    quad = Quadrotor(Q)
    lo, hi = quad.lower[0], quad.upper[0]
    rng = np.random.default_rng(4)
    for _ in range(300):
        u_rb = np.array([rng.uniform(0, 40), *rng.normal(scale=0.6, size=2),
                         rng.normal(scale=0.05)])
        f = quad.mix(u_rb)
        assert np.all(f >= lo - 1e-12) and np.all(f <= hi + 1e-12)
        achieved = quad.map(f)
        spread = np.ptp(quad.N_inv @ np.r_[0.0, u_rb[1:]])
        if spread <= hi - lo:
            assert np.allclose(achieved[1:], u_rb[1:], atol=1e-12)  # torques met exactly
        if np.all((quad.allocate(u_rb) >= lo) & (quad.allocate(u_rb) <= hi)):
            assert np.allclose(f, quad.allocate(u_rb))  # feasible: the plain allocation


# checks: (7.15) (7.16) (7.19)
def test_path_following_law_gives_the_designed_transversal_and_tangential_dynamics():
    from cvdrake.controllers.position import PathFollowingController
    from cvdrake.paths import Path
    from cvdrake.scalar import Jet

    for path in (Path.circle(1.5, center=(0.2, -0.1)), Path.line((0, 1), (1, 1)),
                 Path.sinusoid(0.8, 1.0), Path.sinusoid(0.5, 2.0, center=(0.3, -0.2))):
        ctrl = PathFollowingController(path, speed=2.0, body=Q.body)
        p, v = np.array([1.0, 0.7, -1.2]), np.array([0.3, 1.1, 0.1])
        a, errors = ctrl.acceleration(p, v)
        # alpha'' along p'' = a from exact Jets, against the designed linear laws
        s_p = [Jet(p[i], v[i], a[i]) for i in range(2)]
        a1, _, _, a2, _, _ = path.functions(*s_p)
        k1, k2 = ctrl.k_t
        assert a1.d2 == pytest.approx(-k1 * a1.v - k2 * a1.d1, abs=1e-9)
        target = 2.0 * path.tangent_gain(p[0], p[1])
        assert a2.d2 == pytest.approx(-ctrl.k_s * (a2.d1 - target), abs=1e-9)
        assert a[2] == pytest.approx(-ctrl.k_z[0] * (-0.2) - ctrl.k_z[1] * 0.1)  # f_z = -0.2


# checks: (7.9)-(7.14) -- z-down rows, ERRATA 1, 12
def test_path_following_command_meets_the_z_down_rows_and_the_height_law():
    from cvdrake.controllers.position import PathFollowingController
    from cvdrake.paths import Path
    from cvdrake.plants import RigidBodyPlant, rigid_body_state
    from cvdrake.scalar import Jet

    body, rng = Q.body, np.random.default_rng(7)
    m, g = body.m, body.g
    plant = RigidBodyPlant(body)  # no drag: k_t = 0
    for path in (Path.circle(1.5, center=(0.2, -0.1)), Path.line((0, 1), (1, 1)),
                 Path.sinusoid(0.8, 1.0)):
        ctrl = PathFollowingController(path, speed=2.0, height_z=-1.0, body=body)
        states = [(np.array([1.0, 0.7, -1.2]), np.array([0.3, 1.1, 0.1]))] + [
            (rng.uniform([0.5, -1.5, -2.0], [2.0, 1.5, -0.5]), rng.normal(size=3))
            for _ in range(5)]
        for p, v in states:
            u_t, R_d, _, _, _, _ = ctrl.command_at(p, v)
            a, errors = ctrl.acceleration(p, v)
            r13, r23, r33 = R_d[:, 2]
            # (7.9)-(7.11) in the z-down frame: the rows give the commanded acceleration
            assert -(u_t / m) * r13 == pytest.approx(a[0], abs=1e-9)
            assert -(u_t / m) * r23 == pytest.approx(a[1], abs=1e-9)
            assert g - (u_t / m) * r33 == pytest.approx(a[2], abs=1e-9)
            # ... and so does the plant (2.7) flown at R = R_d with that thrust
            x_dot = plant.dynamics(rigid_body_state(R=R_d, chi=p, v=v), np.r_[u_t, 0, 0, 0])
            assert np.allclose(x_dot[15:18], a, atol=1e-9)
            # (7.12): f_z = z - z0; (7.14) with f_z' = 1, f_z'' = 0 and the law (7.16)
            f_z = p[2] - ctrl.height_z
            assert errors[2] == pytest.approx(f_z)
            u_z = -ctrl.k_z[0] * f_z - ctrl.k_z[1] * v[2]
            assert u_t == pytest.approx((m / r33) * (g - u_z), rel=1e-12)
            # (7.13): along z'' = g - (r33/m) u_t the height function's second derivative
            # (exact, by a Jet in time) is the commanded u_z
            z = Jet(p[2], v[2], g - r33 * u_t / m)
            assert (z - ctrl.height_z).d2 == pytest.approx(u_z, abs=1e-9)
        # the printed z-up rows (7.9), (7.11) would not give the commanded acceleration
        u_t, R_d, _, _, _, _ = ctrl.command_at(*states[0])
        a, _ = ctrl.acceleration(*states[0])
        assert abs((u_t / m) * R_d[0, 2] - a[0]) > 1e-3
        assert abs(-g + (u_t / m) * R_d[2, 2] - a[2]) > 0.5  # = 2 |z''|


# checks: (7.20)
def test_path_following_refuses_the_singular_point_of_its_decoupling_matrix():
    from cvdrake.controllers.position import PathFollowingController
    from cvdrake.paths import Path

    ctrl = PathFollowingController(Path.circle(1.0), body=Q.body)
    with pytest.raises(ValueError, match="decoupling matrix"):
        ctrl.command_at([0.0, 0.0, -1.0], [0.0, 0.0, 0.0])  # the circle's centre


@pytest.mark.parametrize("spec", [
    circle(1.5, 2.0, ramp_time=2.0, center=(0.5, 0.0, -2.0), phase=0.3),
    line((0.0, 1.0, -1.0), (1.0, 1.0, -0.2), 1.5, ramp_time=1.0, hold_time=0.5),
    figure_eight(2.0, 1.5, ramp_time=2.0, phase=0.4)])
def test_every_moving_trajectory_has_consistent_derivatives_up_to_snap(spec):
    for t in [0.01, 0.4, 0.9, 1.3, 1.99, 2.01, 2.7, 6.0]:
        h = 1e-5
        a = trajectory_at(spec, t).reshape(5, 3)
        d = (trajectory_at(spec, t + h) - trajectory_at(spec, t - h)).reshape(5, 3) / (2 * h)
        assert np.allclose(d[:4], a[1:], atol=1e-6 * max(1, np.abs(a).max()))


def test_figure_eight_keeps_its_mean_speed_and_crosses_its_centre():
    spec = figure_eight(2.0, 1.5, center=(1.0, -1.0, -2.0))
    w = np.linalg.norm(trajectory_at(spec, 0.0)[3:6])  # at the crossing: |c'| = a sqrt 2
    period = 2 * np.pi * 2.0 * np.sqrt(2.0) / w
    ts = np.linspace(0.0, period, 4001)[:-1]
    speeds = [np.linalg.norm(trajectory_at(spec, t)[3:6]) for t in ts]
    assert np.mean(speeds) == pytest.approx(1.5, rel=1e-6)
    assert np.allclose(trajectory_at(spec, period)[:3], [1.0, -1.0, -2.0], atol=1e-9)
    assert np.allclose(trajectory_at(spec, period / 2)[:3], [1.0, -1.0, -2.0], atol=1e-9)


def test_unknown_kinds_and_bad_numbers_are_refused_with_the_known_kinds():
    from cvdrake.references import ReferenceSpec, TrajectorySpec

    with pytest.raises(ValueError, match="known kinds: hover, circle, line, figure-eight"):
        TrajectorySpec("spiral", np.zeros(3))
    with pytest.raises(ValueError, match="known kinds: constant, sinusoid, flips"):
        ReferenceSpec("figure-eight", np.eye(3))
    with pytest.raises(ValueError, match="speed must be a finite number >= 0"):
        circle(1.0, -1.0)
    with pytest.raises(ValueError, match="size must be > 0"):
        figure_eight(0.0, 1.0)
    with pytest.raises(ValueError, match="direction must be a non-zero"):
        line((0, 0, 0), (0, 0, 0), 1.0)
    with pytest.raises(ValueError, match="hover point must be finite"):
        hover_at([0.0, np.nan, 0.0])


def test_a_circle_at_speed_zero_is_a_hover_with_a_defined_heading():
    from cvdrake.references import initial_heading

    spec = circle(1.0, 0.0, ramp_time=3.0, phase=0.5)
    start = trajectory_at(spec, 0.0)
    for t in (0.0, 1.0, 4.0):
        assert np.allclose(trajectory_at(spec, t), start)
    heading = initial_heading(spec)
    assert np.all(np.isfinite(heading)) and np.allclose(heading, [0.0, -1.0, 0.0])
    ctrl = PositionTrackingController(Q.body, heading=heading, heading_mode="velocity")
    u_t, R_d, W, Wd, _, _ = ctrl.command_at(start[0:3], np.zeros(3), start)
    assert np.isfinite(u_t) and so3.is_rotation(R_d, 1e-12)
    assert np.allclose(R_d, np.eye(3)) and np.all(W == 0)  # the fixed heading: yaw 0


def test_a_user_trajectory_from_python_is_checked_against_its_own_derivatives():
    from cvdrake.references import trajectory_function

    def helix(t):
        c, s = np.cos(t), np.sin(t)
        return [[c, s, -1.0 - 0.1 * t], [-s, c, -0.1], [-c, -s, 0.0], [s, -c, 0.0],
                [c, s, 0.0]]

    spec = trajectory_function(helix)
    assert np.allclose(trajectory_at(spec, 0.7), np.ravel(helix(0.7)))
    with pytest.raises(ValueError, match="the jerk .* is not the derivative"):
        trajectory_function(lambda t: np.vstack([helix(t)[:3], [0, 0, 0], [0, 0, 0]]))
    with pytest.raises(ValueError, match="5 x 3"):
        trajectory_function(lambda t: [1.0, 2.0])


def test_the_outer_loop_starts_with_the_command_of_the_initial_state():
    """Before any periodic update the held R_d is the one of the measured start, not I."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    spec = circle(1.0, 1.2, ramp_time=3.0)
    heading = np.array([1.0, 0.0, 0.0])  # yaw 90 deg: the circle's start direction
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(PositionTrackingController(Q.body, heading=heading))
    start = trajectory_at(spec, 0.0)
    for port, value in (("position", start[0:3]), ("velocity", np.zeros(3)),
                        ("trajectory", start)):
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), ctrl.GetInputPort(port))
    sim = Simulator(builder.Build())
    sim.Initialize()  # the initialisation event, no periodic update yet
    ctx = ctrl.GetMyContextFromRoot(sim.get_context())
    R_d = ctrl.GetOutputPort("attitude_reference").Eval(ctx)[:9].reshape(3, 3)
    assert np.allclose(R_d, so3.exp([0.0, 0.0, np.pi / 2]), atol=1e-12)
    assert ctrl.GetOutputPort("thrust").Eval(ctx)[0] == pytest.approx(Q.body.m * 9.8)


def test_path_following_needs_a_path_with_closed_forms():
    from cvdrake.controllers.position import PathFollowingController
    from cvdrake.paths import Path
    from cvdrake.scalar import cos, sin

    ellipse = Path(lambda l: [2 * cos(l), sin(l)], lambda y: [y[0] ** 2 / 4 + y[1] ** 2 - 1],
                   domain=(0, 2 * np.pi), closed=True, name="ellipse")
    with pytest.raises(ValueError, match="closed forms"):
        PathFollowingController(ellipse, body=Q.body)


# checks: (7.5) -- the integral term's update and its anti-windup clip (module doc)
def test_the_integral_term_adds_period_k_i_e_x_and_is_clipped_at_its_limit():
    ctrl = PositionTrackingController(Q.body, k_i=[2.0, 0.0, 4.0], integral_limit=0.5)
    traj = trajectory_at(hover_at([0.0, 0.0, -1.0]), 0.0)
    held = np.zeros(COMMAND_SIZE)
    held[COMMAND.offset("valid")], held[COMMAND["zeta"]] = 1.0, [0.1, 0.3, 0.49]
    e_x = np.array([0.2, -0.4, 0.5])
    _, _, _, _, T, zeta = ctrl.command_at(traj[0:3] + e_x, np.zeros(3), traj, held)
    assert np.allclose(zeta, [0.1 + 0.01 * 2.0 * 0.2, 0.3, 0.5])  # z: 0.51 clipped to 0.5
    g_e3 = np.array([0.0, 0.0, Q.body.g])
    assert np.allclose(T, -g_e3 - ctrl.k_x @ e_x - zeta)
    # before a valid command (the set start) nothing is added; without one zeta is 0
    held[COMMAND.offset("valid")] = 0.0
    assert np.allclose(ctrl.command_at(traj[0:3] + e_x, np.zeros(3), traj, held)[5],
                       held[COMMAND["zeta"]])
    assert np.all(ctrl.command_at(traj[0:3] + e_x, np.zeros(3), traj)[5] == 0)


@pytest.mark.parametrize("kwargs, named", [({"k_i": -1.0}, "k_i"), ({"k_i": [1.0, 2.0]}, "k_i"),
                                           ({"k_i": [[0, 1, 0], [1, 0, 0], [0, 0, 1]]}, "k_i"),
                                           ({"integral_limit": 0.0}, "integral_limit"),
                                           ({"integral_limit": np.inf}, "integral_limit")])
def test_bad_integral_settings_are_named(kwargs, named):
    with pytest.raises(ValueError, match=named):
        PositionTrackingController(Q.body, **kwargs)
