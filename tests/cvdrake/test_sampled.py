"""The shared sampled-data algorithms (`cvdrake.sampled`) on both bindings: the reference
engine's (`bind`: plain Python) and the fast engine's (`kernel_module`: numba), each checked
against an independent route (closed forms, numpy, Drake's own system)."""

import numpy as np
import pytest
from pydrake.systems.primitives import DiscreteDerivative

from cvdrake import sampled
from cvdrake.kernels import kernel_module
from cvdrake.sampled import SOURCES, Layout, bind

# slots of a test system, the same source in both bindings: x' = A x + B w (P unused),
# whose x3' = w2 is one input alone (a servo that may have a stop); the EKF's model and
# measurement are that system and C x; the law's formulas are z itself
A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 0.5], [0.0, 0.0, 0.0]])
B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
SLOTS = '''
def rate(t, x, w, P):
    if x.shape[0] == 2:  # a lag (tau y' = w1 - y, tau = P[0]) driving x1' = y^2
        return np.array([x[1] * x[1], (w[0] - x[1]) / P[0]])
    return lin(x, w)


def lin(x, w):
    out = np.zeros(x.shape[0])
    for i in range(x.shape[0]):
        for j in range(x.shape[0]):
            out[i] += A_[i, j] * x[j]
        for j in range(w.shape[0]):
            out[i] += B_[i, j] * w[j]
    return out


def substep(t, x, w, h, P):
    return rk4(t, x, w, h, P)


def model_rate(x, u):
    return lin(x, u), A_.copy()


def measurement_jacobian(x):
    y = np.zeros(C_.shape[0])
    for i in range(C_.shape[0]):
        for j in range(x.shape[0]):
            y[i] += C_[i, j] * x[j]
    return y, C_.copy()


def tfl_all(z):
    return z.copy()


def references(tt):
    out = np.zeros(5)
    out[0] = tt[1] * tt[0]
    out[1] = tt[1]
    out[3] = 1.0
    return out
'''
SLOT_NAMES = ("rate", "lin", "substep", "model_rate", "measurement_jacobian", "tfl_all",
              "references")
CONSTANTS = {"A_": A, "B_": B, "C_": C, "NE": 3, "NP": 2, "EKF_PERIOD": 0.01,
             "EKF_ANGLES": np.array([0.0, 1.0]),
             "EKF_STATE_PERIODS": np.array([0.0, 0.0, 0.0]), "REFINE": sampled.REFINE,
             # the law: two outputs of relative degree 2 and 1
             "M": 2, "TOTAL": 3, "RELATIVE_DEGREE": np.array([2.0, 1.0]),
             # the lagged system: its lag, entry 1, and its time constant, P[0]
             "NLAG": 1, "LAG_AT": 1, "LAG_TAU_AT": 0,
             **sampled.EKF_VERDICTS}


def _python_binding():
    namespace = {"np": np, **CONSTANTS}
    exec(SLOTS, namespace)
    algorithms = bind(tuple(SOURCES), **{n: namespace[n] for n in SLOT_NAMES},
                      **{k: v for k, v in CONSTANTS.items()})
    namespace.update(vars(algorithms))  # the slots call rk4 of the same binding
    return algorithms


def _numba_binding():
    slots = tuple("def " + part if i else part
                  for i, part in enumerate(SLOTS.strip().split("\n\n\ndef ")))
    return kernel_module("sampled_test", glue=slots + tuple(SOURCES.values()),
                         constants=CONSTANTS)


@pytest.fixture(scope="module", params=["reference", "fast"])
def alg(request):
    return _python_binding() if request.param == "reference" else _numba_binding()


def test_lu_solve_and_matmul_match_numpy(alg):
    rng = np.random.default_rng(1)
    for n in (1, 2, 4, 6):
        Amat = rng.normal(size=(n, n)) + 3 * np.eye(n)
        Bmat = rng.normal(size=(n, 3))
        X, det = alg.lu_solve(Amat, Bmat)
        assert np.allclose(X, np.linalg.solve(Amat, Bmat), atol=1e-12)
        assert det == pytest.approx(np.linalg.det(Amat), rel=1e-12)
        assert np.allclose(alg.matmul(Amat, Bmat), Amat @ Bmat, atol=1e-13)
    # a zero pivot after pivoting: det 0
    _, det = alg.lu_solve(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones((2, 1)))
    assert det == 0.0


def test_wrap_lands_in_the_half_open_period(alg):
    for value in np.linspace(-20.0, 20.0, 97):
        w = alg.wrap(value, 2 * np.pi)
        assert -np.pi <= w < np.pi
        assert np.isclose(np.cos(w), np.cos(value)) and np.isclose(np.sin(w), np.sin(value))


def test_rk4_is_the_fourth_order_taylor_step_of_a_linear_system(alg):
    """For x' = A x + B w with w held, RK4 is exactly the Taylor polynomial of order 4 of
    the augmented exponential."""
    x, w, h = np.array([0.5, -0.2, 0.1]), np.array([0.3, -1.0]), 0.05
    Mh = np.zeros((5, 5))
    Mh[:3, :3], Mh[:3, 3:] = A * h, B * h
    T4 = sum(np.linalg.matrix_power(Mh, k) / np.prod(range(1, k + 1)) for k in range(5))
    expected = (T4 @ np.concatenate([x, w]))[:3]
    assert np.allclose(alg.rk4(0.0, x, w, h, np.zeros(0)), expected, atol=1e-15)


def test_rk4_lagged_takes_the_lag_exactly_and_the_rest_to_fourth_order(alg):
    """tau y' = u - y driving x' = y^2: y(t) = u + (y0 - u) exp(-t / tau) exactly at a
    step of 5 tau (where plain RK4 on the lag grows by 13.7 per step), and x by Simpson's
    rule on the exact y (error O(h^5): 32x less at half the step)."""
    tau, u, y0, x0 = 0.01, 2.0, 5.0, 0.3
    w, P = np.array([u]), np.array([tau])

    def exact(h):
        a = y0 - u
        return np.array([x0 + u * u * h - 2 * u * a * tau * np.expm1(-h / tau)
                         - a * a * tau / 2 * np.expm1(-2 * h / tau),
                         u + a * np.exp(-h / tau)])

    start = np.array([x0, y0])
    h = 5 * tau
    step = alg.rk4_lagged(0.0, start, w, h, P)
    assert step[1] == pytest.approx(exact(h)[1], rel=1e-15)
    assert abs(alg.rk4(0.0, start, w, h, P)[1] - u) > 10 * abs(y0 - u)
    errors = [abs(alg.rk4_lagged(0.0, start, w, h, P)[0] - exact(h)[0])
              for h in (tau / 8, tau / 16)]
    assert 0.0 < errors[0] < 1e-6 and errors[0] / errors[1] == pytest.approx(32.0, rel=0.1)


def test_advance_retries_a_span_whose_steps_overflow(alg):
    """x' = A x from 1e307: one RK4 step over 4 s overflows (|T4(4 A)| ~ 40), sixteen stay
    finite; advance then returns the sixteen steps' result."""
    x, w, P = np.array([1e307, 0.0, 0.0]), np.zeros(2), np.zeros(0)
    with np.errstate(all="ignore"):
        assert not np.all(np.isfinite(alg.rk4(0.0, x, w, 4.0, P)))
        y = alg.advance(0.0, x, w, 4.0, 1, P)
    expected = x.copy()
    for i in range(16):
        expected = alg.rk4(i * 0.25, expected, w, 0.25, P)
    assert np.all(np.isfinite(y)) and np.array_equal(y, expected)


def test_stopped_step_splits_exactly_at_a_stop(alg):
    """x3' = w2 reaches its stop 0.2 at t* = 0.2 / 3 inside a step of 0.2 s: x3 ends on the
    stop and (x1, x2) as RK4 over [0, t*] under w and over [t*, 0.2] with w2 = 0; against a
    fine solution of the same piecewise input (solve_ivp at 1e-12)."""
    from scipy.integrate import solve_ivp

    stops = np.array([[2.0, 1.0, -0.2, 0.2]])
    x, w, h = np.array([0.1, -0.2, 0.0]), np.array([0.5, 3.0]), 0.2
    hit = 0.2 / 3.0
    y = alg.stopped_step(0.0, x, w, h, np.zeros(0), stops)
    assert y[2] == 0.2
    split = alg.rk4(hit, np.concatenate([alg.rk4(0.0, x, w, hit, np.zeros(0))[:2], [0.2]]),
                    np.array([0.5, 0.0]), h - hit, np.zeros(0))
    assert np.array_equal(y, split)

    def f(t, z):
        return A @ z + B @ (w if t < hit else np.array([0.5, 0.0]))
    first = solve_ivp(f, (0, hit), x, rtol=1e-12, atol=1e-14).y[:, -1]
    first[2] = 0.2
    exact = solve_ivp(f, (hit, h), first, rtol=1e-12, atol=1e-14).y[:, -1]
    assert np.allclose(y, exact, atol=1e-7)  # RK4's error over one step of 0.13 s
    # at the stop pushing outwards: held there; pushing inwards: it moves off linearly
    at = np.array([0.0, 0.0, 0.2])
    assert alg.stopped_step(0.0, at, np.array([0.0, 1.0]), 0.1, np.zeros(0), stops)[2] == 0.2
    off = alg.stopped_step(0.0, at, np.array([0.0, -1.0]), 0.1, np.zeros(0), stops)
    assert off[2] == pytest.approx(0.1, abs=1e-15)


def test_next_stop_finds_the_first_stop_reached(alg):
    stops = np.array([[0.0, 0.0, -1.0, 1.0], [1.0, 1.0, -0.3, 0.3]])
    u = np.array([2.0, 1.0])
    first, hit, bound = alg.next_stop(np.array([0.0, 0.0]), u, 1.0, stops)
    assert (first, hit, bound) == (pytest.approx(0.3), 1, 0.3)
    u = np.array([2.0, 1.0])
    first, hit, bound = alg.next_stop(np.array([1.0, 0.0]), u, 1.0, stops)  # at 1, pushing
    assert u[0] == 0.0 and hit == 1


def test_ekf_step_is_the_kalman_filter_of_the_rk4_discretisation(alg):
    """On the linear test system the EKF's prediction is the RK4 map (the order-4 Taylor
    polynomial per substep) and its Joseph-form update the textbook Kalman update; the
    second measurement is an angle, its innovation wrapped."""
    Q, R = np.diag([1e-4, 2e-4, 5e-5]), np.diag([1e-2, 4e-3])
    x, P = np.array([0.5, -0.2, 0.1]), np.eye(3) * 0.3
    u, y = np.array([0.3, -1.0]), np.array([0.45, 0.1 + 2 * np.pi])
    h = 0.01 / 2
    Mh = np.zeros((5, 5))
    Mh[:3, :3], Mh[:3, 3:] = A * h, B * h
    T4 = sum(np.linalg.matrix_power(Mh, k) / np.prod(range(1, k + 1)) for k in range(5))
    Phi = T4 @ T4
    xp = Phi[:3, :3] @ x + Phi[:3, 3:] @ u
    F = Phi[:3, :3]
    Pp = F @ P @ F.T + Q
    S = C @ Pp @ C.T + R
    K = Pp @ C.T @ np.linalg.inv(S)
    nu = y - C @ xp
    nu[1] -= 2 * np.pi
    x_expected, P_expected = xp + K @ nu, (np.eye(3) - K @ C) @ Pp
    xn, Pn, innovation, nis, det = alg.ekf_step(x, P, u, y, True, Q, R, np.zeros((0, 4)), 2)
    assert np.allclose(xn, x_expected, atol=1e-12) and np.allclose(Pn, P_expected, atol=1e-12)
    assert np.allclose(innovation, nu, atol=1e-12)
    assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-10)
    assert det == pytest.approx(np.linalg.det(S), rel=1e-10)
    # the first update: a correction only
    xn, Pn, *_ = alg.ekf_step(x, P, u, y, False, Q, R, np.zeros((0, 4)), 2)
    S0 = C @ P @ C.T + R
    K0 = P @ C.T @ np.linalg.inv(S0)
    nu0 = y - C @ x
    nu0[1] -= 2 * np.pi
    assert np.allclose(xn, x + K0 @ nu0, atol=1e-12)


def test_ekf_predict_through_a_stop_has_the_derivative_of_its_map(alg):
    """x3' = w2 reaches its stop within the period: with the saltation at the split F is
    the derivative of the predicted state (central differences)."""
    stops = np.array([[2.0, 1.0, -0.12, 0.12]])
    x, u = np.array([0.1, -0.2, 0.1]), np.array([0.0, 3.0])
    z, F = alg.ekf_predict(x.copy(), u, stops, 2)
    assert z[2] == pytest.approx(0.12)
    eps = 1e-6
    numeric = np.column_stack([
        (alg.ekf_predict(x + eps * e, u, stops, 2)[0]
         - alg.ekf_predict(x - eps * e, u, stops, 2)[0])
        / (2 * eps) for e in np.eye(3)])
    assert np.allclose(F, numeric, atol=1e-6)


def test_tfl_command_closes_the_loops_and_solves(alg):
    """tfl_all(z) = z: chains (y1, y1', y2) = z[:3], b = z[3:5], D = z[5:9]; references
    (c t, c, 0 | 1, 0) at t = 2 with their number c = 0.5; output 1 on a closed path of
    length 4 (its period, a number too); integral terms zeta = (0.1, -0.3) held, output 1
    with k_I = 10 bounded at 0.2 (its update is clipped), output 2 without."""
    D = np.array([[2.0, 0.5], [-1.0, 3.0]])
    b = np.array([0.2, -0.4])
    chains = np.array([5.2, 0.3, 0.7])  # y1 = 5.2: 4.2 past its reference, wrapped to 0.2
    # the gains, the periods, k_I, their bounds, the sample period T, c
    numbers = np.array([4.0, 2.5, 1.5, 4.0, 0.0, 10.0, 0.0, 0.2, 5.0, 0.01, 0.5])
    zeta = np.array([0.1, -0.3])
    z = np.concatenate([chains, b, D.ravel()])
    w, eta, v, det, b_finite, zeta_after = alg.tfl_command(2.0, z, numbers, zeta)
    v_expected = np.array([0.0 - 4.0 * 0.2 - 2.5 * (0.3 - 0.5) - 0.1,
                           0.0 - 1.5 * (0.7 - 1.0) + 0.3])
    assert np.allclose(v, v_expected, atol=1e-14)
    assert np.allclose(w, np.linalg.solve(D, v_expected - b), atol=1e-14)
    assert np.array_equal(eta, chains) and det == pytest.approx(np.linalg.det(D)) and b_finite
    # output 1: 0.1 + 0.01 * 10 * 0.2 (the wrapped error) = 0.12; output 2: no gain, held
    assert np.allclose(zeta_after, [0.12, -0.3], atol=1e-14)
    numbers[5] = 100.0  # 0.1 + 0.2 = 0.3: clipped at its bound 0.2
    assert alg.tfl_command(2.0, z, numbers, zeta)[5][0] == pytest.approx(0.2)
    z[3] = np.inf
    assert not alg.tfl_command(2.0, z, numbers, zeta)[4]
    z[3], z[5] = 0.2, np.nan
    assert np.isnan(alg.tfl_command(2.0, z, numbers, zeta)[3])


def test_backward_difference_is_drakes_discrete_derivative(alg):
    """Against DiscreteDerivative (initial transient suppressed) fed the same samples."""
    period = 1e-3
    system = DiscreteDerivative(1, period, suppress_initial_transient=True)
    context = system.CreateDefaultContext()
    samples = [0.3, 0.7, 0.2, 1.5, 1.5]
    latest, before, count = 0.0, 0.0, 0.0
    for value in samples:
        system.get_input_port().FixValue(context, [value])
        state = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.get_mutable_discrete_state().SetFrom(state)
        before, latest, count = latest, value, count + 1
        ours = alg.backward_difference(latest, before, count, period)
        assert ours == pytest.approx(system.get_output_port().Eval(context)[0], abs=1e-9)


def test_detector_step_runs_the_motor_model_counts_and_latches(alg):
    """Healthy motors measured exactly: the model is the first-order motor sampled exactly
    (speed - target = a^n (start - target)) and no residual counts; one motor 50 rad/s
    slow for two samples declares it at the second (persistence 2), latched, reported
    `latency` later; a shorter run beyond the threshold only raises the peak."""
    a, threshold, persistence, latency = 0.8, 30.0, 2.0, 0.004
    x = np.zeros(13)
    x[10] = -1.0
    target = np.array([400.0, 410.0, 420.0, 430.0])
    speeds = np.array([300.0, 300.0, 300.0, 300.0])
    x = alg.detector_step(x, speeds, target, 0.0, threshold, persistence, a)
    assert x[8] == 1.0 and np.array_equal(x[0:4], speeds)  # the model starts next sample
    x = alg.detector_step(x, speeds, target, 0.001, threshold, persistence, a)
    true = target + a * (speeds - target)  # the motors' speeds at the next sample
    assert np.allclose(x[0:4], true, rtol=0, atol=1e-12)
    for n in range(2, 6):
        assert np.array_equal(alg.detector_residuals(x, true), np.zeros(4))
        x = alg.detector_step(x, true, target, 0.001 * n, threshold, persistence, a)
        true = target + a * (true - target)
        assert np.allclose(x[0:4], true, atol=1e-9) and x[9] == 0.0
    slow = true.copy()
    slow[1] -= 40.0  # one sample beyond the threshold, then back: a near false alarm
    x = alg.detector_step(x, slow, target, 0.006, threshold, persistence, a)
    assert x[5] == 1.0 and x[12] == pytest.approx(40.0) and x[9] == 0.0
    true = target + a * (true - target)
    x = alg.detector_step(x, true, target, 0.007, threshold, persistence, a)
    assert x[5] == 0.0 and x[11] == pytest.approx(40.0) and x[12] == 0.0
    # the model predicts the next sample: no residual where the motor runs as modelled
    assert alg.detector_residuals(x, target + a * (true - target)) == pytest.approx(
        np.zeros(4), abs=1e-9)
    for n in (8, 9):
        true = target + a * (true - target)
        slow = true.copy()
        slow[1] -= 50.0
        x = alg.detector_step(x, slow, target, 0.001 * n, threshold, persistence, a)
    assert x[9] == 2.0 and x[10] == 0.001 * 9  # declared at the second sample beyond
    assert alg.detector_report(x, 0.012, latency) == 0.0
    assert alg.detector_report(x, 0.0135, latency) == 2.0
    x = alg.detector_step(x, true - 100.0, target, 0.010, threshold, persistence, a)
    assert x[9] == 2.0 and x[10] == 0.001 * 9  # latched


def test_switch_carries_the_integrators_exactly_and_sends_the_input_map(alg):
    """Before a report: zeta = (nominal thrust, 0) and the nominal command; from the
    report on, zeta1'' = u_d integrated exactly under the held u_d (a quadratic), the
    command the input map of (zeta1 at the last sample, the law's torques)."""
    x = np.array([0.0, 0.0, 0.0, 0.0, -1.0])
    nominal = np.array([11.0, 0.1, -0.2, 0.3])
    w = np.array([2.0, 0.05, -0.07])
    input_map = np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.array_equal(alg.switch_zeta(x, 11.0, 2.0, 0.001), [11.0, 0.0])
    x = alg.switch_step(x, 11.0, 2.0, 0.0, 0.001)
    assert x[3] == 0.0 and np.array_equal(alg.switch_command(x, nominal, w, input_map), nominal)
    x = alg.switch_step(x, 11.0, 2.0, 2.0, 0.002)
    assert x[3] == 1.0 and x[4] == 0.002 and np.array_equal(x[0:2], [11.0, 0.0])
    for k in range(3, 8):
        x = alg.switch_step(x, 99.0, 2.0, 0.0, 0.001 * k)
        dt = 0.001 * (k - 2)
        assert x[0] == pytest.approx(11.0 + dt * dt, abs=1e-13) and x[1] == pytest.approx(
            2.0 * dt, abs=1e-13) and x[4] == 0.002
    command = alg.switch_command(x, nominal, w, input_map)
    assert np.allclose(command, input_map @ np.array([x[0], w[1], w[2]]), atol=1e-15)


def test_layout_names_slices_in_order():
    layout = Layout([("a", 2), ("b", 0), ("c", 3)], start=1)
    assert layout["a"] == slice(1, 3) and layout["c"] == slice(3, 6)
    assert layout.size() == 5 and layout.size("c") == 3 and layout.offset("b") == 3
    assert layout.constants({"c": "C_AT"}) == {"C_AT": 3} and "b" in layout
    with pytest.raises(ValueError, match="repeated"):
        Layout([("a", 1), ("a", 2)])


def test_bind_refuses_an_unknown_algorithm():
    with pytest.raises(ValueError, match="no algorithm"):
        bind(("ekf_smoother",))


def test_each_algorithm_is_defined_in_one_place():
    """No other module of the project defines a function of the same name as a shared
    algorithm, nor wraps an angle by hand."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    names = [fn.__name__ for fn in sampled.ALGORITHMS]
    definition = re.compile(r"^\s*def (" + "|".join(names) + r")\(", re.MULTILINE)
    by_hand = re.compile(r"\+ (np\.pi|0\.5 \* \w+)\) % ")
    offenders = []
    for folder in ("cvdrake", "diagrams", "analysis", "bench"):
        for path in (root / folder).rglob("*.py"):
            if path.name == "sampled.py":
                continue
            text = path.read_text()
            offenders += [f"{path.relative_to(root)}: def {m}" for m in definition.findall(text)]
            offenders += [f"{path.relative_to(root)}: a wrap" for _ in by_hand.findall(text)]
    assert not offenders, offenders


def test_ekf_verdict_checks_ranges_finiteness_definiteness_variance_and_nis_in_order(alg):
    """positive_definite agrees with numpy's Cholesky; each guard of the EKF fires alone,
    the earlier one first, and the NIS count runs and resets."""
    rng = np.random.default_rng(4)
    for _ in range(40):
        A = rng.normal(size=(4, 4))
        S = A @ A.T + rng.uniform(-1.0, 1.0) * np.eye(4)
        try:
            np.linalg.cholesky(S)
            expected = True
        except np.linalg.LinAlgError:
            expected = False
        assert alg.positive_definite(S) == expected
    x, P = np.array([0.1, 0.2, 0.3]), np.diag([1.0, 2.0, 0.5])
    ranges = np.array([[1.0, -1.0, 1.0]])
    ok = sampled.EKF_OK

    def verdict(x, P, nis=1.0, beyond=0, bound=10.0, window=3):
        return tuple(alg.ekf_verdict(x, P, nis, beyond, ranges, bound, 5.0, window))

    assert verdict(x, P) == (ok, 0, 0)
    assert verdict(np.array([0.1, 1.5, np.nan]), P * np.nan) == (sampled.EKF_OUT_OF_RANGE, 0, 0)
    assert verdict(x, P * np.nan)[0] == sampled.EKF_NOT_FINITE
    assert verdict(x, np.diag([1.0, -2.0, 0.5]))[0] == sampled.EKF_NOT_POSITIVE
    assert verdict(x, P, bound=1.5)[:2] == (sampled.EKF_VARIANCE, 1)
    assert verdict(x, P, nis=6.0, beyond=1) == (ok, 0, 2)
    assert verdict(x, P, nis=6.0, beyond=2) == (sampled.EKF_NIS, 0, 3)
    assert verdict(x, P, nis=4.0, beyond=2) == (ok, 0, 0)
    assert verdict(x, P, nis=6.0, beyond=7, window=0) == (ok, 0, 8)  # no window: no test
