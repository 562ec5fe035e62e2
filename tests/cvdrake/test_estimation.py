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
