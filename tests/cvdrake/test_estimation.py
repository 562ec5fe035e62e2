import numpy as np
import pytest
from pydrake.systems.primitives import LinearSystem
from scipy.linalg import expm
from scipy.stats import chi2

from cvdrake.estimation import ExtendedKalmanFilter
from cvdrake.plants import CarPlant
from cvdrake.tfl import extend


def test_on_a_linear_system_it_is_the_kalman_filter():
    A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 0.5], [0.0, 0.0, -1.0]])
    B = np.array([[0.0], [1.0], [0.4]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    dt = 0.01
    Q, R = np.diag([1e-4, 2e-4, 5e-5]), np.diag([1e-2, 4e-3])
    x0, P0 = np.array([0.5, -0.2, 0.1]), np.eye(3) * 0.3
    ekf = ExtendedKalmanFilter(LinearSystem(A, B, np.eye(3), np.zeros((3, 1))), C,
                               period=dt, Q=Q, R=R, x0=x0, P0=P0)
    # the exact discretisation: [Ad Bd] from the exponential of the augmented matrix
    M = expm(np.block([[A, B], [np.zeros((1, 4))]]) * dt)
    Ad, Bd = M[:3, :3], M[:3, 3:]
    rng = np.random.default_rng(3)
    x, P = x0.copy(), P0.copy()
    xe, Pe = x0.copy(), P0.copy()
    for k in range(60):
        u, y = np.array([np.sin(0.1 * k)]), rng.normal(size=2)
        xe, Pe, _, _ = ekf.step(xe, Pe, u, y)
        x, P = Ad @ x + Bd @ u, Ad @ P @ Ad.T + Q
        S = C @ P @ C.T + R
        K = P @ C.T @ np.linalg.inv(S)
        x, P = x + K @ (y - C @ x), (np.eye(3) - K @ C) @ P
        assert np.allclose(xe, x, atol=1e-9) and np.allclose(Pe, P, atol=1e-9)


@pytest.mark.slow
def test_on_the_car_with_known_noise_the_average_nees_is_consistent():
    """Monte Carlo: truth through the same discrete model with noise of covariance Q and
    R; the NEES averaged over the runs stays inside its 95 % chi-square band."""
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    Q = np.diag([1e-6, 1e-6, 1e-5, 1e-5, 1e-5, 1e-4])
    R = np.diag([1e-4, 1e-4, 1e-3])
    x0 = np.array([0.0, 0.0, 0.3, 0.1, 0.0, 0.0])
    P0 = np.diag([1e-3, 1e-3, 1e-2, 1e-2, 1e-3, 1e-3])
    ekf = ExtendedKalmanFilter(model, lambda x: x[:3], period=0.01, Q=Q, R=R, x0=x0, P0=P0,
                               angles=(2,))
    runs, steps, n = 30, 80, 6
    nees = np.zeros((runs, steps))
    rng = np.random.default_rng(7)
    for r in range(runs):
        truth = x0 + rng.multivariate_normal(np.zeros(n), P0)
        x, P = x0.copy(), P0.copy()
        for k in range(steps):
            u = np.array([0.2 * np.sin(0.05 * k), 0.3])
            truth = ekf.predict(truth, u)[0] + rng.multivariate_normal(np.zeros(n), Q)
            y = truth[:3] + rng.multivariate_normal(np.zeros(3), R)
            x, P, _, _ = ekf.step(x, P, u, y)
            e = truth - x
            nees[r, k] = e @ np.linalg.solve(P, e)
    average = nees.mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], runs * n) / runs
    inside = np.mean((average >= lo) & (average <= hi))
    assert inside >= 0.9, (inside, average.min(), average.max(), lo, hi)
    assert lo <= nees.mean() <= hi


def test_bad_covariances_are_refused_by_name():
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    with pytest.raises(ValueError, match="Q must be a symmetric positive semi-definite 6x6"):
        ExtendedKalmanFilter(model, lambda x: x[:3], period=0.01, Q=-np.eye(6), R=np.eye(3),
                             x0=np.zeros(6), P0=np.eye(6))


def _car_filter(**guard):
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    return ExtendedKalmanFilter(model, lambda x: x[:3], period=0.01, Q=np.eye(6) * 1e-8,
                                R=np.eye(3) * 1e-6, x0=np.zeros(6), P0=np.eye(6) * 1e-4,
                                angles=(2,), **guard)


def test_the_chi_square_quantile_of_the_guard_is_exact():
    from cvdrake.estimation import chi_square_quantile

    for dof in (1, 2, 3, 6, 11):
        for p in (0.05, 0.5, 0.999, 0.99999):
            assert chi_square_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-10)


def test_the_divergence_guard_stops_on_a_persistent_nis_a_bad_covariance_or_a_bad_estimate():
    from cvdrake.estimation import EKFDiverged

    ekf = _car_filter(nis_window=3, state_bounds={3: (-1.0, 1.0)})
    x, P = np.zeros(6), np.eye(6) * 1e-4
    assert ekf.nis_bound == pytest.approx(chi2.ppf(0.999, 3))
    count = 0
    for _ in range(2):
        count = ekf.check(x, P, 100.0, count, t=0.1)
    assert count == 2 and ekf.check(x, P, 1.0, count) == 0  # a consistent update resets it
    count = 0
    with pytest.raises(EKFDiverged, match=r"^EKF diverged at t = 0\.3 s: NIS above 16\.3 .* "
                                          r"for 3 consecutive updates"):
        for _ in range(3):
            count = ekf.check(x, P, 100.0, count, t=0.3)
    with pytest.raises(EKFDiverged, match="covariance or the NIS is not finite"):
        ekf.check(x, P * np.nan, 1.0, 0)
    with pytest.raises(EKFDiverged, match="not positive definite"):
        ekf.check(x, -P, 1.0, 0)
    with pytest.raises(EKFDiverged, match=r"variance of state 2 is 1e\+03, beyond its bound"):
        ekf.check(x, np.diag([1e-4, 1e3, 1e-4, 1e-4, 1e-4, 1e-4]), 1.0, 0)
    with pytest.raises(EKFDiverged, match=r"estimate of state 4 left its range \[-1, 1\]: -1\.2"):
        ekf.check(np.array([0, 0, 0, -1.2, 0, 0]), P, 1.0, 0)


def test_a_filter_fed_measurements_of_another_motion_is_stopped_in_the_simulation():
    """The car filter told it stands still while the measured pose runs away: one line."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    ekf = builder.AddSystem(_car_filter())
    u = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    y = builder.AddSystem(ConstantVectorSource([0.5, 0.0, 0.0]))  # 0.5 m from the estimate
    builder.Connect(u.get_output_port(), ekf.GetInputPort("u"))
    builder.Connect(y.get_output_port(), ekf.GetInputPort("y"))
    sim = Simulator(builder.Build())
    with pytest.raises(ValueError, match=r"^EKF diverged at t = 0\.\d+ s: NIS above 16\.3"):
        sim.AdvanceTo(1.0)
    assert sim.get_context().get_time() < 0.2


def test_the_first_update_corrects_the_initial_estimate_without_a_prediction():
    """x0 describes the state at the first sample: measured there, the estimate stays put
    (a prediction over a period that has not passed would move it 3 mm ahead and a filter
    trusting a 10 um sensor would read that as a stopped car)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    x0 = np.array([1.0, 2.0, 0.4, 0.0, 0.0, 0.0])
    builder = DiagramBuilder()
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    ekf = builder.AddSystem(ExtendedKalmanFilter(
        model, lambda x: x[:3], period=0.01, Q=np.eye(6) * 1e-9, R=np.eye(3) * 1e-10, x0=x0,
        P0=np.diag([1e-10, 1e-10, 1e-10, 1e-2, 1e-4, 1e-4]), angles=(2,), offset=1e-4))
    u = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    y = builder.AddSystem(ConstantVectorSource(x0[:3]))  # the pose at the first sample
    builder.Connect(u.get_output_port(), ekf.GetInputPort("u"))
    builder.Connect(y.get_output_port(), ekf.GetInputPort("y"))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.005)  # after the first update only
    ctx = ekf.GetMyContextFromRoot(sim.get_context())
    assert np.allclose(ekf.GetOutputPort("estimate").Eval(ctx), x0, atol=1e-15)
    assert ekf.GetOutputPort("nis").Eval(ctx)[0] == 0.0
    assert np.array_equal(ekf.GetOutputPort("innovation").Eval(ctx), np.zeros(3))
    sim.AdvanceTo(0.015)  # the second update predicts 3 mm along the heading first
    gap = -ekf.GetOutputPort("innovation").Eval(ctx)[:2]
    assert np.allclose(gap, 0.003 * np.array([np.cos(0.4), np.sin(0.4)]), rtol=1e-6)


def _stopped_car_filter(limit=0.4, substeps=3):
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    return ExtendedKalmanFilter(model, lambda x: x[:3], period=0.01, Q=np.eye(6) * 1e-8,
                                R=np.eye(3) * 1e-6, x0=np.zeros(6), P0=np.eye(6) * 1e-4,
                                angles=(2,), substeps=substeps,
                                stops={3: (1, -limit, limit)})


def _stopped_truth(x, u, limit, span, steps=4000):
    """The car with its steering stop integrated finely (small RK4 steps with the stop as
    the reference plant has it: no steering rate outwards at the stop)."""
    plant = extend(CarPlant(limit_steering=True, params=None), [2, 0], [0.3, 0.0])
    ctx = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(ctx, u)

    def f(z):
        z = z.copy()
        z[3] = np.clip(z[3], -limit, limit)
        ctx.SetContinuousState(z)
        return plant.EvalTimeDerivatives(ctx).CopyToVector()

    h, z = span / steps, np.asarray(x, float).copy()
    for _ in range(steps):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z[3] = np.clip(z[3], -limit, limit)
    return z


@pytest.mark.parametrize("x4, rate", [(0.1, 100.0), (-0.2, -7.0), (0.4, 5.0), (0.4, -5.0),
                                      (0.0, 1e4), (0.3, 0.5)])
def test_a_prediction_splits_at_the_steering_stop_and_its_jacobian_is_exact(x4, rate):
    """The split steps agree with a fine integration of the stopped car (the stop reached
    mid-step, already at it pushing outwards or inwards, or not reached), and F with
    central differences of the prediction (the saltation matrix where the stop is hit)."""
    from cvdrake.params import CarParams

    limit = np.radians(CarParams().max_steering_deg)
    ekf = _stopped_car_filter(limit)
    x = np.array([0.3, -0.2, 0.7, min(x4, limit), 0.05, -0.3])
    u = np.array([0.8, rate])
    z, F = ekf.predict(x, u)
    assert abs(z[3]) <= limit + 1e-15
    assert np.allclose(z, _stopped_truth(x, u, limit, ekf.period), atol=2e-7)
    eps = 1e-7
    numeric = np.column_stack([(ekf.predict(x + eps * e, u)[0] - ekf.predict(x - eps * e, u)[0])
                               / (2 * eps) for e in np.eye(6)])
    if abs(abs(x[3]) - limit) > 1e-6 or rate * np.sign(x[3]) < 0:  # away from the kink
        assert np.allclose(F, numeric, atol=1e-6), np.abs(F - numeric).max()
    reached = abs(z[3]) == limit
    assert (np.abs(F[3]).max() == 0.0) == reached  # at the stop x4 forgets where it began


def test_stops_are_checked_by_name():
    model = extend(CarPlant(), [2, 0], [0.3, 0.0])
    base = dict(period=0.01, Q=np.eye(6) * 1e-8, R=np.eye(3) * 1e-6, x0=np.zeros(6),
                P0=np.eye(6) * 1e-4)
    with pytest.raises(ValueError, match=r"stops\[2\] needs the model's x2' = u1"):
        ExtendedKalmanFilter(model, lambda x: x[:3], stops={2: (1, -1.0, 1.0)}, **base)
    with pytest.raises(ValueError, match=r"stops\[3\] must name a state .* and lo < hi"):
        ExtendedKalmanFilter(model, lambda x: x[:3], stops={3: (1, 1.0, -1.0)}, **base)
    with pytest.raises(ValueError, match=r"x0\[3\] = 0.5 is outside its stop"):
        ExtendedKalmanFilter(model, lambda x: x[:3], stops={3: (1, -0.4, 0.4)},
                             **{**base, "x0": np.array([0, 0, 0, 0.5, 0, 0])})
