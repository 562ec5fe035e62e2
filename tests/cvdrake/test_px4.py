"""The PX4-style law (`cvdrake.controllers.px4`): its quaternion error, its state (the rate
integral with its clip, the filtered derivative), its linearisation against (6.19)'s, its
rate limit, and its flights on both engines."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from cvdrake import diagrams
from cvdrake.controllers import attitude_law
from cvdrake.controllers.px4 import PX4_STATE, px4_position_gains, quaternion_error
from cvdrake.so3 import exp

J = np.diag([0.02, 0.025, 0.03])
_REST = np.concatenate([np.eye(3).reshape(9), np.zeros(6)])


def test_the_quaternion_error_is_twice_the_half_angle_sine_the_shorter_way_round():
    rng = np.random.default_rng(4)
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.01, 2 * np.pi - 0.01)
        f = quaternion_error(exp(angle * axis))
        shorter = angle if angle <= np.pi else angle - 2 * np.pi  # about -axis beyond pi
        assert np.allclose(f, 2 * np.sin(shorter / 2) * axis, atol=1e-12)
    assert np.allclose(quaternion_error(exp([np.pi, 0.0, 0.0])), 0.0, atol=1e-5)


def test_the_f_dot_output_is_the_rate_of_f_along_e_dot_equal_e_hat_e_omega():
    law = attitude_law("px4", J=J)
    rng = np.random.default_rng(5)
    for _ in range(20):
        R, R_d = exp(rng.normal(size=3)), exp(rng.normal(size=3) * 0.5)
        W, W_d = rng.normal(size=3), rng.normal(size=3)
        _, _, f, f_dot = law.law(R, W, R_d, W_d, np.zeros(3), law.initial_state())
        E = R_d.T @ R
        e_W = W - E.T @ W_d
        h = 1e-6
        numeric = (quaternion_error(E @ exp(h * e_W))
                   - quaternion_error(E @ exp(-h * e_W))) / (2 * h)
        assert np.allclose(f_dot, numeric, atol=1e-6)
        assert np.allclose(f, quaternion_error(E))


def test_at_the_reference_its_gain_is_6_19_s_and_the_linear_law_s():
    """Without integral, derivative or a rate limit in reach, the law's torque has, at
    R = R_d and Omega = Omega_d = 0, the Jacobian of (6.19)'s in (log E, Omega): -J [K1 K2]."""
    K1, K2 = np.diag([100.0, 90.0, 40.0]), np.diag([20.0, 18.0, 10.0])

    def jacobian(name, **extra):
        law = attitude_law(name, J=J, K1=K1, K2=K2, **extra)
        z = InitializeAutoDiff(np.zeros(6)).ravel()
        R = exp(z[0:3])
        state = (law.initial_state(),) if law.STATE_SIZE else ()
        u = law.law(R, z[3:6], np.eye(3), np.zeros(3), np.zeros(3), *state)[0]
        torque = J @ u + np.cross(z[3:6], J @ z[3:6])
        return ExtractGradient(np.asarray(torque, dtype=AutoDiffXd))

    px4 = jacobian("px4")
    assert np.allclose(px4, -J @ np.hstack([K1, K2]), atol=1e-9)
    assert np.allclose(px4, jacobian("6.19"), atol=1e-9)
    assert np.allclose(px4, jacobian("linear"), atol=1e-9)


def test_the_rate_setpoint_is_limited_and_the_torque_follows_it():
    law = attitude_law("px4", J=J, K1=100.0, K2=20.0, rate_limit=[2.0, 3.0, 1.0])
    R = exp([2.5, -2.0, 1.5])  # far off: K_att f would ask for more than the limits
    u = law.law(R, np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), law.initial_state())[0]
    f = quaternion_error(R)
    assert np.allclose(u, -20.0 * np.sign(f) * [2.0, 3.0, 1.0])


def test_the_rate_integral_is_clipped_and_the_derivative_is_the_filtered_rate_change():
    law = attitude_law("px4", J=J, K1=100.0, K2=20.0, K_I=400.0,
                       integral_limit=[0.5, 5.0, 5.0], derivative_cutoff=30.0)
    T = law.period
    state = law.initial_state()
    W = np.array([0.0, 0.0, 0.0])
    R = exp([0.1, 0.0, 0.0])  # asks for a rate of -5 * f about x
    rate_sp = -5.0 * quaternion_error(R)
    for k in range(3):
        state = law.next_state(R, W, np.eye(3), np.zeros(3), np.zeros(3), state)
    xi = state[PX4_STATE["xi"]]
    assert xi[0] == pytest.approx(-0.5)  # 3 * T * 400 * rate_sp_x = -0.6, clipped at 0.5
    assert xi[1] == 0.0 and xi[2] == 0.0
    assert abs(rate_sp[0] * 3 * T * 400) > 0.5
    # a rate ramp of 50 rad/s^2: the first sample takes no derivative, then the low-pass
    a = T / (T + 1 / (2 * np.pi * 30.0))
    state = law.initial_state()
    d = 0.0
    for k in range(40):
        W = np.array([50.0 * k * T, 0.0, 0.0])
        state = law.next_state(np.eye(3), W, np.eye(3), np.zeros(3), np.zeros(3), state)
        if k > 0:
            d = d + a * (50.0 - d)
        assert state[PX4_STATE["rate_derivative"]][0] == pytest.approx(d, rel=1e-9, abs=1e-12)
    assert state[PX4_STATE.offset("primed")] == 1.0 and d > 0.99 * 50.0 * (1 - (1 - a) ** 39)


def test_its_v_decreases_at_minus_k2_e_omega_squared_for_scalar_gains_and_a_round_body():
    law = attitude_law("px4", J=0.03 * np.eye(3), K1=30.0, K2=6.0, rate_limit=1e3)
    rng = np.random.default_rng(6)
    for _ in range(20):
        R, W = exp(rng.normal(size=3) * 0.8), rng.normal(size=3)
        _, V_dot = law.lyapunov_rate(R, W, np.eye(3), np.zeros(3), np.zeros(3))
        assert V_dot == pytest.approx(-6.0 * W @ W, rel=1e-9)


def test_px4_s_position_loop_is_7_5_with_integral_action():
    g = px4_position_gains()
    assert g["k_x"] == pytest.approx([1.8 * 0.95 + 0.4] * 2 + [4.0 * 1.0 + 2.0])
    assert g["k_v"] == [1.8, 1.8, 4.0] and g["k_i"] == pytest.approx([0.38, 0.38, 2.0])
    # stable per axis: k_x k_v > k_i (the ideal loop's third-order Routh condition)
    assert all(kx * kv > ki for kx, kv, ki in zip(g["k_x"], g["k_v"], g["k_i"]))


@pytest.mark.parametrize("scenario, extra", [("attitude-stabilization", {}),
                                             ("cascade-tracking-circle", {})])
def test_the_law_with_its_state_flies_alike_on_both_engines(scenario, extra):
    over = {"attitude.law": "px4", "attitude.K_I": 20.0, "attitude.K_D": 0.4, **extra}
    runs = {e: diagrams.run(scenario, {**over, "engine": e}, duration=4.0)
            for e in ("fast", "reference")}
    assert {e: r.engine for e, r in runs.items()} == {"fast": "fast", "reference": "reference"}
    a, b = runs["fast"].series["state"], runs["reference"].series["state"]
    assert np.abs(a.data - b.data).max() < 1e-5
    for name, value in runs["reference"].metrics.items():
        assert runs["fast"].metrics[name] == pytest.approx(value, rel=1e-5, abs=1e-8), name


def test_the_rate_integral_removes_the_lag_of_the_p_loop_on_the_circle():
    base = {"attitude.law": "px4", "attitude.K1": 100.0, "attitude.K2": 20.0}
    plain = diagrams.run("cascade-tracking-circle", base, duration=10.0)
    integral = diagrams.run("cascade-tracking-circle", {**base, "attitude.K_I": 20.0},
                            duration=10.0)
    # P over P is the linear law (15 mm); the rate integral brings it to (6.19)'s 6 mm
    assert plain.metrics["position_rms_error"] == pytest.approx(0.0151, abs=5e-4)
    assert integral.metrics["position_rms_error"] == pytest.approx(0.0060, abs=5e-4)


@pytest.mark.parametrize("kwargs, named", [({"K_I": -1.0}, "K_I"),
                                           ({"K_D": [1.0, -1.0, 0.0]}, "K_D"),
                                           ({"integral_limit": 0.0}, "integral_limit"),
                                           ({"rate_limit": [1.0, 2.0]}, "rate_limit"),
                                           ({"derivative_cutoff": 600.0}, "derivative_cutoff")])
def test_bad_settings_are_named(kwargs, named):
    with pytest.raises(ValueError, match=named):
        attitude_law("px4", J=J, **kwargs)

