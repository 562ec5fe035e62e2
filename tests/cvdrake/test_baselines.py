"""The textbook baselines: the attitude law of Lee, Leok and McClamroch on SE(3) ("lee-se3")
against its own Lyapunov function, the paper's torque, its convergence on both engines, and
what it does from near a half turn compared with (6.19); the hover LQR against Drake's gain
and in flight on both engines."""

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector

from cvdrake import diagrams
from cvdrake.controllers import attitude_law, law_names
from cvdrake.so3 import exp, hat, vee

AXIS = np.array([1.0, 2.0, 2.0]) / 3.0


def _random_state(rng):
    R, R_d = (exp(rng.normal(size=3) * 1.2) for _ in range(2))
    return R, rng.normal(size=3), R_d, rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.5


def test_the_se3_law_is_registered_and_its_v_falls_at_k2_times_the_rate_error_squared():
    """V = 1/2 |e_Omega|^2 + K1 Psi: its rate along the closed loop, from second-order jets
    in time, is -K2 |e_Omega|^2 at every sampled state (two routes: jets and the formula)."""
    assert "lee-se3" in law_names()
    law = attitude_law("lee-se3", J=np.diag([0.02, 0.03, 0.05]), K1=7.0, K2=4.0)
    rng = np.random.default_rng(3)
    for _ in range(50):
        R, W, R_d, W_d, u_d = _random_state(rng)
        V, V_dot = law.lyapunov_rate(R, W, R_d, W_d, u_d)
        e_Omega = W - (R_d.T @ R).T @ W_d
        psi = 0.5 * np.trace(np.eye(3) - R_d.T @ R)
        assert V == pytest.approx(0.5 * e_Omega @ e_Omega + 7.0 * psi, rel=1e-12)
        assert V_dot == pytest.approx(-4.0 * e_Omega @ e_Omega, rel=1e-9, abs=1e-12)


def test_the_se3_law_gives_the_paper_s_torque():
    """With an isotropic inertia J = j I the paper's torque gains are j K1 and j K2:
    M = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (hat(Omega) R^T R_d Omega_d
    - R^T R_d Omega_d') (Lee, Leok and McClamroch 2010, eq. (11))."""
    j, K1, K2 = 0.04, 9.0, 6.0
    law = attitude_law("lee-se3", J=np.eye(3) * j, K1=K1, K2=K2)
    context = law.CreateDefaultContext()
    rng = np.random.default_rng(5)
    for _ in range(20):
        R, W, R_d, W_d, u_d = _random_state(rng)
        law.GetInputPort("R").FixValue(context, BasicVector(R.reshape(-1)))
        law.GetInputPort("Omega").FixValue(context, BasicVector(W))
        law.GetInputPort("reference").FixValue(
            context, BasicVector(np.concatenate([R_d.reshape(-1), W_d, u_d])))
        torque = law.GetOutputPort("torque").Eval(context)
        e_R = 0.5 * vee(R_d.T @ R - R.T @ R_d)
        e_Omega = W - R.T @ R_d @ W_d
        J = np.eye(3) * j
        paper = (-j * K1 * e_R - j * K2 * e_Omega + np.cross(W, J @ W)
                 - J @ (hat(W) @ R.T @ R_d @ W_d - R.T @ R_d @ u_d))
        np.testing.assert_allclose(torque, paper, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(law.GetOutputPort("f").Eval(context), e_R, atol=1e-15)


def _fly(law, degrees, engine="reference", duration=6.0):
    return diagrams.run("attitude-stabilization", {
        "attitude.law": law, "engine": engine,
        "initial.rotvec": list(np.radians(degrees) * AXIS)}, duration=duration, plots=False,
        progress=False)


@pytest.mark.slow
def test_the_se3_law_converges_exponentially_from_85_deg_alike_on_both_engines():
    """From 85 deg (Psi < 2, the paper's exponential region), V never rises along the run
    (to 1e-9 of its start), falls at least as e^(-4 t) and the run settles; both engines
    give the same metrics to 6 digits."""
    runs = {engine: _fly("lee-se3", 85.0, engine) for engine in ("reference", "fast")}
    assert {e: r.engine for e, r in runs.items()} == {"reference": "reference", "fast": "fast"}
    for run in runs.values():
        series = run.series["lyapunov"]
        t, V = series.t, np.asarray(series.data).ravel()
        assert np.max(np.diff(V)) <= 1e-9 * V[0]
        window = (t > 0.5) & (t < 4.0)
        assert np.polyfit(t[window], np.log(V[window]), 1)[0] < -4.0
        assert run.status == "ok" and run.metrics["final_attitude_error"] < 1e-5
    for name, value in runs["reference"].metrics.items():
        assert runs["fast"].metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-12), name


@pytest.mark.slow
def test_near_a_half_turn_the_se3_law_is_slow_where_6_19_is_not():
    """From 175 deg e_R = vee(E - E^T) / 2 is small: the SE(3) law asks for a twentieth of
    (6.19)'s torque and settles seconds later; both settle (Psi < 2)."""
    lee, thesis = _fly("lee-se3", 175.0, duration=8.0), _fly("6.19", 175.0, duration=8.0)
    assert lee.status == thesis.status == "ok"
    assert lee.metrics["settling_time"] > thesis.metrics["settling_time"] + 2.0
    assert lee.metrics["max_torque"] < thesis.metrics["max_torque"] / 10.0


def _hover_lqr_map(body, lqr, offset=np.array([0.3, -0.2, -1.0])):
    """d[u_t, tau]/dx at hover of the cascade that realises `lqr`: the outer loop (7.5) with
    its k_x, k_v (no rate terms) and the "linear" law with its K1, K2, through AutoDiffXd
    on the Euler-angle state x = [Phi, Omega, chi, chi'] off hover at `offset`."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    from cvdrake.controllers.position import PositionTrackingController
    from cvdrake.so3 import euler_to_rotation

    tables = lqr.tables()
    outer = PositionTrackingController(body, k_x=tables["position"]["k_x"],
                                       k_v=tables["position"]["k_v"], omega_terms=False)
    law = attitude_law("linear", J=body.J, K1=tables["attitude"]["K1"],
                       K2=tables["attitude"]["K2"])
    x = InitializeAutoDiff(np.zeros(12)).ravel()
    trajectory = np.concatenate([offset, np.zeros(12)])
    u_t, R_d, Omega_d, _, _, _ = outer.command_at(offset + x[6:9], x[9:12], trajectory)
    tau = law.torque(euler_to_rotation(x[0:3]), x[3:6], R_d, Omega_d)
    return ExtractGradient(np.concatenate([[u_t], tau]))


@pytest.mark.parametrize("body_kwargs", [{}, {"m": 0.03, "J": [1.4e-5, 1.4e-5, 2.2e-5],
                                               "k_t": 0.1, "k_r": 1e-4}])
def test_the_cascade_of_the_hover_lqr_has_drake_s_gain_for_the_same_q_and_r(body_kwargs):
    """Drake's `LinearQuadraticRegulator` on the Euler-angle model at hover, and the outer
    loop with the "linear" law that `HoverLQR.tables()` gives, differentiated at hover:
    the same 4 x 12 gain to 1e-9 (default body; a crazyflie-sized one with drag), and a
    stable linearised loop."""
    from pydrake.systems.controllers import LinearQuadraticRegulator

    from cvdrake.controllers.baselines import hover_lqr
    from cvdrake.params import RigidBodyParams
    from cvdrake.plants import EulerRigidBodyPlant

    body = RigidBodyParams(**body_kwargs)
    lqr = hover_lqr(body, angle=0.3)
    plant = EulerRigidBodyPlant(body)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [body.m * body.g, 0, 0, 0])
    drake = -LinearQuadraticRegulator(plant, context, lqr.Q, lqr.R).D()
    np.testing.assert_allclose(lqr.K, drake, rtol=1e-12, atol=1e-12)
    realised = -_hover_lqr_map(body, lqr)
    np.testing.assert_allclose(realised, drake, rtol=1e-9, atol=1e-9 * np.abs(drake).max())
    assert np.max(lqr.eigenvalues.real) < -1.0
    # Bryson's weights: a larger acceptable angle is a softer attitude loop
    assert np.all(np.diag(hover_lqr(body, angle=0.6).K1) < np.diag(lqr.K1))


def test_hover_lqr_names_a_bad_deviation():
    from cvdrake.controllers.baselines import hover_lqr

    with pytest.raises(ValueError, match="no deviation tilt"):
        hover_lqr(tilt=0.1)
    with pytest.raises(ValueError, match="angle must be a positive number"):
        hover_lqr(angle=-0.1)


def test_the_linear_law_s_torque_is_the_linear_state_feedback():
    """torque = -J (K1 log(R_d^T R) + K2 (Omega - E^T Omega_d)) at random states (no
    gyroscopic or feed-forward term), and the law has a symbolic form (the fast engine's)."""
    from cvdrake.compiled import symbolic_form
    from cvdrake.so3 import log

    J = np.array([[0.02, 0.001, 0.0], [0.001, 0.03, 0.0], [0.0, 0.0, 0.05]])
    K1, K2 = np.diag([40.0, 50.0, 20.0]), np.diag([9.0, 10.0, 6.0])
    law = attitude_law("linear", J=J, K1=K1, K2=K2)
    rng = np.random.default_rng(11)
    for _ in range(20):
        R, W, R_d, W_d, u_d = _random_state(rng)
        E = R_d.T @ R
        expected = -J @ (K1 @ log(E) + K2 @ (W - E.T @ W_d))
        np.testing.assert_allclose(law.torque(R, W, R_d, W_d, u_d), expected, rtol=1e-12,
                                   atol=1e-12)
    assert symbolic_form(law, lift=law.NUMBERS).outputs["torque"].shape == (3,)


def _fly_lqr(scenario, engine, duration, **sets):
    from cvdrake.controllers.baselines import hover_lqr

    tables = hover_lqr().tables()
    config = {f"{table}.{key}": value for table in ("attitude", "position")
              for key, value in tables[table].items()}
    return diagrams.run(scenario, {**config, "engine": engine, **sets}, plots=False,
                        progress=False, duration=duration)


@pytest.mark.slow
def test_the_hover_lqr_flies_the_circle_and_hovers_from_30_deg_alike_on_both_engines():
    """The regulator in the cascade, Table 4.1 noise: the 1.2 m/s unit circle within 4 cm
    (its lag: no rate feed-forward, where (7.5) over (6.19) keeps 7 mm) and a hover from
    30 deg within 1 mm after recovering in under 2 s; both engines alike to 6 digits."""
    runs = {}
    for engine in ("reference", "fast"):
        circle = _fly_lqr("cascade-tracking-circle", engine, 10.0)
        hover = _fly_lqr("cascade-upside-down", engine, 5.0, settle_time=4.0,
                         **{"initial.rotvec": [float(np.radians(30.0)), 0.0, 0.0]})
        runs[engine] = (circle, hover)
        assert circle.engine == hover.engine == engine
        assert circle.status == hover.status == "ok"
        assert 0.02 < circle.metrics["position_max_error"] < 0.04
        assert circle.metrics["saturation_fraction"] == 0.0
        assert hover.metrics["position_max_error"] < 1e-3
        assert hover.metrics["recovered"] == 1.0 and hover.metrics["recovery_time"] < 2.0
    for reference, fast in zip(*runs.values()):
        for name, value in reference.metrics.items():
            assert fast.metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name
