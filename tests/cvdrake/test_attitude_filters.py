"""The attitude filters on SO(3): they stay on SO(3), find a drifting gyro bias, average
the attitude noise (the MEKF to a third of the raw error under Table 4.1's noise), add no
sample of delay, and refuse bad parameters."""

import numpy as np
import pytest

from cvdrake.attitude_filters import (
    ComplementaryFilter,
    MultiplicativeEKF,
    error_modes,
    make_attitude_filter,
    renormalize,
    steady_covariance,
)
from cvdrake.so3 import exp, log, orthogonality_error

H = 1e-3
GYRO_SIGMA, ATTITUDE_SIGMA = 0.02, np.radians(0.01)  # Table 4.1: body rates, IMU angles
BIAS0, WALK = np.array([0.01, -0.02, 0.015]), 1e-4


def measurements(n, seed=0, bias0=BIAS0, walk=WALK):
    """A tumbling body's true attitudes and the IMU's gyro (biased, noisy) and attitude."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    omega = np.column_stack([0.5 * np.sin(t), 0.3 * np.cos(2 * t), 0.2 + 0 * t])
    R = [np.eye(3)]
    for k in range(n - 1):
        R.append(R[-1] @ exp(0.5 * (omega[k] + omega[k + 1]) * H))
    bias = bias0 + np.cumsum(rng.normal(0.0, walk * np.sqrt(H), (n, 3)), axis=0)
    gyro = omega + bias + rng.normal(0.0, GYRO_SIGMA, (n, 3))
    R_m = [Rk @ exp(rng.normal(0.0, ATTITUDE_SIGMA, 3)) for Rk in R]
    return t, np.array(R), bias, gyro, np.array(R_m)


def step(filt, context, k, gyro, R_m):
    """Sample k as Drake runs it: the update at t_k reads the hold's previous sample (k - 1;
    sample 0 at t = 0), then the hold shows sample k."""
    context.SetTime(k * H)
    j = max(k - 1, 0)
    filt.rates_in.FixValue(context, gyro[j])
    filt.attitude_in.FixValue(context, R_m[j].ravel())
    context.SetDiscreteState(filt.EvalUniquePeriodicDiscreteUpdate(context)
                             .get_vector().get_value())
    filt.rates_in.FixValue(context, gyro[k])
    filt.attitude_in.FixValue(context, R_m[k].ravel())


def run(filt, gyro, R_m):
    context = filt.CreateDefaultContext()
    R_hat, b_hat = [], []
    for k in range(len(gyro)):
        step(filt, context, k, gyro, R_m)
        R_hat.append(np.array(filt.GetOutputPort("attitude").Eval(context)).reshape(3, 3))
        b_hat.append(np.array(filt.GetOutputPort("bias").Eval(context)))
    return np.array(R_hat), np.array(b_hat)


def errors(R, R_hat):
    return np.array([np.linalg.norm(log(a.T @ b)) for a, b in zip(R, R_hat)])


FILTERS = {"complementary": lambda: ComplementaryFilter(),
           "mekf": lambda: MultiplicativeEKF(gyro_sigma=GYRO_SIGMA,
                                             attitude_sigma=ATTITUDE_SIGMA, bias_walk=WALK)}


@pytest.fixture(scope="module")
def data():
    return measurements(12000)


@pytest.mark.parametrize("kind", sorted(FILTERS))
@pytest.mark.slow
def test_the_filter_stays_on_so3_finds_the_bias_and_averages_the_noise(kind, data):
    t, R, bias, gyro, R_m = data
    R_hat, b_hat = run(FILTERS[kind](), gyro, R_m)
    assert max(orthogonality_error(x) for x in R_hat) < 1e-12
    assert all(np.linalg.det(x) > 0 for x in R_hat[::500])
    late = t >= 8.0
    assert np.abs(b_hat[-1] - bias[-1]).max() < 2e-3  # 0.1 deg/s, from a 1.1 deg/s bias
    raw = np.sqrt(np.mean(errors(R, R_m)[late] ** 2))
    est = np.sqrt(np.mean(errors(R, R_hat)[late] ** 2))
    assert est <= 0.5 * raw, (est, raw)  # about a third for both with these gains


@pytest.mark.slow
def test_the_mekf_covariance_tells_its_error(data):
    t, R, bias, gyro, R_m = data
    filt = FILTERS["mekf"]()
    context = filt.CreateDefaultContext()
    sigmas, errs = [], []
    for k in range(6000):
        step(filt, context, k, gyro, R_m)
        R_hat = np.array(filt.GetOutputPort("attitude").Eval(context)).reshape(3, 3)
        sigmas.append(np.array(filt.GetOutputPort("attitude_sigma").Eval(context)))
        errs.append(log(R[k].T @ R_hat))
    late = slice(3000, None)
    ratio = np.std(np.array(errs)[late], axis=0) / np.mean(np.array(sigmas)[late], axis=0)
    assert np.all((0.7 < ratio) & (ratio < 1.4)), ratio  # consistent, per axis


def test_the_estimate_of_a_sample_uses_that_sample():
    """Direct feedthrough: changing the current measurement changes the current output (a
    loop on the filter sees the same instant as a loop on the raw IMU)."""
    for make in FILTERS.values():
        filt = make()
        context = filt.CreateDefaultContext()
        filt.rates_in.FixValue(context, np.zeros(3))
        filt.attitude_in.FixValue(context, np.eye(3).ravel())
        context.SetDiscreteState(filt.EvalUniquePeriodicDiscreteUpdate(context)
                                 .get_vector().get_value())
        context.SetTime(H)
        before = np.array(filt.GetOutputPort("attitude").Eval(context))
        filt.attitude_in.FixValue(context, exp([0.01, 0.0, 0.0]).ravel())
        after = np.array(filt.GetOutputPort("attitude").Eval(context))
        assert np.abs(after - before).max() > 1e-4


def test_the_closed_form_error_modes_are_the_filters_own():
    """The complementary filter's error dynamics (module doc), from AutoDiffXd through one
    sample of the filter itself: the Jacobian of (theta, beta) after a sample with respect
    to them before has the eigenvalues `error_modes` gives, on the stable side and beyond
    the boundary (built with allow_unstable)."""
    from pydrake.autodiffutils import AutoDiffXd

    for k_P, k_I in ((100.0, 30.0), (1500.0, 5e5), (100.0, 3.9e6)):
        filt = ComplementaryFilter(k_P=k_P, k_I=k_I, allow_unstable=True).ToAutoDiffXd()
        context = filt.CreateDefaultContext()
        seed = [AutoDiffXd(0.0, np.eye(6)[i]) for i in range(6)]
        theta, beta = np.array(seed[:3]), np.array(seed[3:])
        # started, at rest: R_hat = exp(-theta) against R_m = I, b_hat = beta (b = 0)
        x = np.concatenate([exp(-theta).ravel(), beta, np.zeros(3), [1.0]])
        context.SetDiscreteState(np.array([e if isinstance(e, AutoDiffXd) else AutoDiffXd(e)
                                           for e in x]))
        context.SetTime(H)
        filt.rates_in.FixValue(context, np.array([AutoDiffXd(0.0)] * 3))
        filt.attitude_in.FixValue(context, np.array([AutoDiffXd(v) for v in np.eye(3).ravel()]))
        out = filt.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
        R_hat = out[:9].reshape(3, 3)
        theta1 = -vee_of(R_hat)
        jac = np.array([[e.derivatives()[j] for j in range(6)]
                        for e in list(theta1) + list(out[9:12])])
        got = np.sort_complex(np.linalg.eigvals(jac).astype(complex))
        want = np.sort_complex(np.repeat(error_modes(k_P, k_I, H), 3))
        assert np.allclose(got, want, atol=1e-9), (k_P, k_I, got, want)


def test_the_mekf_started_at_its_riccati_covariance_stays_there():
    """`steady_covariance` (Drake's DARE on one axis) is a fixed point of the filter's own
    covariance recursion at rest, and an initial covariance that is not SPD is refused."""
    P0, K, modes = steady_covariance(GYRO_SIGMA, ATTITUDE_SIGMA, WALK, H)
    filt = MultiplicativeEKF(gyro_sigma=GYRO_SIGMA, attitude_sigma=ATTITUDE_SIGMA,
                             bias_walk=WALK, initial_covariance=P0)
    n = 200
    P = last_covariance(filt, np.zeros((n, 3)), np.array([np.eye(3)] * n))
    assert np.abs(P - P0).max() < 1e-9 * np.abs(P0).max()
    assert np.all(np.abs(modes) < 1) and K[0, 0] == pytest.approx(0.108, abs=1e-3)
    for bad, match in ((-P0, "not positive definite"), (P0[:3, :3], "must be 6 x 6"),
                       ("P", "6 x 6 matrix of numbers"), (P0 + np.triu(P0, 1), "not symmetric")):
        with pytest.raises(ValueError, match=match):
            MultiplicativeEKF(gyro_sigma=GYRO_SIGMA, attitude_sigma=ATTITUDE_SIGMA,
                              initial_covariance=bad)


def last_covariance(filt, gyro, R_m):
    """The MEKF's stored covariance (6 x 6) after the samples."""
    context = filt.CreateDefaultContext()
    for k in range(len(gyro)):
        step(filt, context, k, gyro, R_m)
    return np.array(context.get_discrete_state(0).get_value()[16:]).reshape(6, 6)


def vee_of(R):
    return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) * 0.5


def test_the_filters_run_on_autodiff_as_on_float(data):
    """ToAutoDiffXd: the same estimates, sample for sample."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractValue

    t, R, bias, gyro, R_m = data
    for make in FILTERS.values():
        filt = make()
        ad = filt.ToAutoDiffXd()
        cf, ca = filt.CreateDefaultContext(), ad.CreateDefaultContext()
        for k in range(40):
            step(filt, cf, k, gyro, R_m)
            ca.SetTime(k * H)
            j = max(k - 1, 0)
            ad.get_input_port(0).FixValue(ca, np.array([AutoDiffXd(v) for v in gyro[j]]))
            ad.get_input_port(1).FixValue(ca, np.array([AutoDiffXd(v) for v in R_m[j].ravel()]))
            ca.SetDiscreteState(ad.EvalUniquePeriodicDiscreteUpdate(ca).get_vector()
                                .CopyToVector())
            ad.get_input_port(0).FixValue(ca, np.array([AutoDiffXd(v) for v in gyro[k]]))
            ad.get_input_port(1).FixValue(ca, np.array([AutoDiffXd(v) for v in R_m[k].ravel()]))
        for port in ("attitude", "bias", "rates"):
            a = np.array(filt.GetOutputPort(port).Eval(cf))
            b = ExtractValue(ad.GetOutputPort(port).Eval(ca)).reshape(-1)
            assert np.allclose(a, b, atol=1e-14, rtol=0), port


def test_renormalize_brings_a_drifted_rotation_back():
    R = exp([0.3, -0.2, 0.9]) + 1e-7 * np.arange(9).reshape(3, 3)
    before = orthogonality_error(R)
    assert before > 1e-7
    assert orthogonality_error(renormalize(R)) < 10 * before ** 2  # quadratic: 1e-6 -> 1e-11


@pytest.mark.parametrize("make,match", [
    (lambda: ComplementaryFilter(k_P=-1.0), "k_P must be a number >= 0"),
    (lambda: ComplementaryFilter(k_P=2000.0), "error dynamics unstable .spectral radius 1"),
    (lambda: ComplementaryFilter(k_P=100.0, k_I=3.9e6), "stable needs k_P h < 2"),
    (lambda: MultiplicativeEKF(gyro_sigma=0.0, attitude_sigma=1e-4), "gyro_sigma"),
    (lambda: ComplementaryFilter(period=0.0), "period must be a positive number"),
    (lambda: ComplementaryFilter(k_P=0.0, k_I=1.0), "k_I > 0 needs k_P > 0"),
    (lambda: ComplementaryFilter(k_P=True), "k_P must be a number >= 0, got True"),
    (lambda: ComplementaryFilter(R0=2 * np.eye(3)), "R0: not a rotation matrix"),
    (lambda: MultiplicativeEKF(gyro_sigma=0.02, attitude_sigma=1e-4, b0=[1.0, 2.0]),
     "b0: expected a vector of length 3"),
    (lambda: steady_covariance(0.02, 1e-4, 0.0, 1e-3), "a constant bias is learnt for ever"),
    (lambda: error_modes(100.0, 30.0, 0.0), "error_modes: period must be a positive"),
    (lambda: steady_covariance(0.02, 0.0, 1e-4, 1e-3), "attitude_sigma must be a positive"),
    (lambda: steady_covariance(0.02, 1e-4, 1e-4, -1e-3), "period must be a positive"),
    (lambda: make_attitude_filter("kalman", gyro_sigma=0.02, attitude_sigma=1e-4,
                                  bias_walk=1e-4, period=1e-3), "unknown attitude filter"),
])
def test_bad_parameters_are_refused_in_one_line(make, match):
    with pytest.raises(ValueError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("kind", sorted(FILTERS))
def test_the_symbolic_form_is_the_filter(kind):
    """On Expression (what the fast engine compiles): the update and the posterior, at
    t = 0 and later, before and after the first sample, equal the float filter's."""
    from cvdrake.compiled import compile_expressions, symbolic_form

    filt = FILTERS[kind]()
    form = symbolic_form(filt)
    posterior = compile_expressions(form.outputs["posterior"], form.variables)
    update = compile_expressions(form.derivatives, form.variables)
    context = filt.CreateDefaultContext()
    rng = np.random.default_rng(1)
    x = context.get_discrete_state(0).get_value().copy()
    for started in (0.0, 1.0):
        x[:9], x[9:12] = exp(rng.normal(0.0, 0.1, 3)).ravel(), rng.normal(0.0, 0.01, 3)
        x[12:15], x[15] = rng.normal(0.0, 0.3, 3), started
        omega, R_m = rng.normal(0.0, 0.3, 3), exp(rng.normal(0.0, 0.1, 3)).ravel()
        for t in (0.0, 5 * H):
            context.SetTime(t)
            context.SetDiscreteState(x)
            filt.rates_in.FixValue(context, omega)
            filt.attitude_in.FixValue(context, R_m)
            z = np.concatenate([[t], x, omega, R_m])
            want = np.array(filt.GetOutputPort("posterior").Eval(context))
            assert np.abs(posterior(z) - want).max() < 1e-15
            want = filt.EvalUniquePeriodicDiscreteUpdate(context).get_vector().get_value()
            assert np.abs(update(z) - want).max() < 1e-15
