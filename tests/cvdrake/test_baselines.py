"""The textbook baselines: the attitude law of Lee, Leok and McClamroch on SE(3) ("lee-se3")
against its own Lyapunov function, the paper's torque, its convergence on both engines, and
what it does from near a half turn compared with (6.19)."""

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
