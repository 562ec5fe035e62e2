"""Geometric attitude filters on SO(3) with gyro-bias estimation (beyond the thesis, §8.2.4:
the controllers closed on an estimate instead of the raw measurements).

Both filters read, every `period` (the IMU's 1 ms), the gyro rates `omega_m = Omega + b + n`
(`imu_rates`, rad/s, with an unknown slowly drifting bias b) and a measured attitude
`R_m = R exp(hat(n_a))` (`imu_attitude`), and estimate (R_hat, b_hat):

* `ComplementaryFilter` (Mahony-type, on SO(3)): with the innovation
  `e = vee(P_a(R_hat^T R_m))` (P_a the skew part),
      R_hat+ = R_hat exp(hat((w - b_hat) h)) exp(hat(k_P e h)),   b_hat+ = b_hat - k_I e h,
  e taken after the propagation;
  `k_P` [1/s] sets the attitude bandwidth, `k_I` [1/s^2] the bias's.
* `MultiplicativeEKF` (error-state EKF on SO(3) x R^3): the error `R = R_hat exp(hat(theta))`,
  `b = b_hat + db`; propagation `R_hat+ = R_hat exp(hat((w - b_hat) h))` with
  `F = [[exp(-hat(w h)), -h I], [0, I]]`, `Q = diag((sigma_w h)^2 I, sigma_b^2 h I)`; the
  update with `r = log(R_hat^T R_m)`, `H = [I 0]`, `R = sigma_a^2 I` (Joseph form), the
  correction applied multiplicatively and the covariance carried through the reset.

Both propagate over a sample with the mean of its two gyro samples, `w = (omega_m,k-1 +
omega_m,k) / 2` (the trapezoidal rule). With the last sample's rate alone (the rectangle
rule) the filter's error would depend on the body's angular acceleration (by h^2 Omega' / 2
per sample): the one path from the vehicle's motion into the error, which in the hover
cascade moves the filter-free eigenvalues by 2.8e-4 (against 1.2e-6 with the mean).

Error dynamics of the complementary filter (noise-free, at rest, per axis; theta the
attitude error before a sample, beta = b_hat - b):
    theta+ = (1 - k_P h)(theta + h beta),   beta+ = beta - k_I h (theta + h beta),
whose eigenvalues solve z^2 - (2 - k_P h - k_I h^2) z + (1 - k_P h) = 0 (`error_modes`):
stable iff 0 < k_P h < 2 and 0 < k_I h^2 < 4 - 2 k_P h. To first order these dynamics do
not depend on the vehicle's motion (up to the trapezoidal rule's error, h^3 Omega'' / 12),
so a loop closed on the filter has, linearised, its truth-fed eigenvalues plus these (a
triangular map).

Timing (Drake's sampling: an update at t_k reads its inputs before the IMU's hold takes
sample k, so it sees sample k - 1): the state holds the estimate after the previous
sample; the output is the estimate after the sample the input shows, computed from it
(direct feedthrough), and the update at t_k stores exactly what the output showed on
(t_{k-1}, t_k) (the one at t = 0 stores nothing: the input shows sample 0 until t_1). A
loop closed on the filter thus sees the measurement of the same instant as one closed on
the raw IMU (no extra sample of delay). Every estimate is brought back onto SO(3) by one Newton
step of the polar decomposition, `R (3 I - R^T R) / 2`, so ||R_hat^T R_hat - I|| stays at
rounding level (tested below 1e-12 over 1.2 10^4 steps).

Scalar types: float, AutoDiffXd (`ToAutoDiffXd()`: a loop with a filter can be linearised,
`cvdrake.analysis.cascade`) and Expression (its symbolic form, which the fast engine
compiles). An extra output ``posterior`` (the whole state after the current sample) serves
the fast engine. Ports (both): inputs ``imu_rates`` (3) [rad/s],
``imu_attitude`` (9, row-major); outputs ``attitude`` (9), ``rates`` (3: omega_m - b_hat)
[rad/s], ``bias`` (3) [rad/s]; the MEKF also ``attitude_sigma`` (3) [rad], the standard
deviations of theta.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import inv
from pydrake.symbolic import Expression, logical_and
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.scalar import as_vector, checked_number, is_symbolic, select, sqrt, value_of
from cvdrake.so3 import check_rotation, exp, hat, log, vee

__all__ = ["ComplementaryFilter", "ComplementaryFilter_", "MultiplicativeEKF",
           "MultiplicativeEKF_", "FILTER_KINDS", "make_attitude_filter", "renormalize",
           "error_modes", "steady_covariance"]

FILTER_KINDS = ("complementary", "mekf")


def _expression(value) -> Expression:
    return value if isinstance(value, Expression) else Expression(value)


def renormalize(R: np.ndarray) -> np.ndarray:
    """One Newton step of the polar decomposition, `R (3 I - R^T R) / 2`: a matrix within
    eps of SO(3) is brought to within eps^2."""
    return R @ (3.0 * np.eye(3) - R.T @ R) / 2.0


def error_modes(k_P: float, k_I: float, period: float) -> np.ndarray:
    """The two eigenvalues (per axis, per sample) of the complementary filter's error
    dynamics (module doc); gains >= 0, `period` [s] > 0."""
    k_P = checked_number(k_P, "k_P", "error_modes")
    k_I = checked_number(k_I, "k_I", "error_modes")
    h = checked_number(period, "period", "error_modes", positive=True)
    return np.roots([1.0, -(2.0 - k_P * h - k_I * h * h), 1.0 - k_P * h]).astype(complex)


def steady_covariance(gyro_sigma: float, attitude_sigma: float, bias_walk: float,
                      period: float):
    """(P, K, modes) of the MEKF at rest in its steady state: the covariance (6 x 6) of
    (theta, db) after a sample, the Kalman gain (6 x 3) and the two per-axis eigenvalues
    of its error dynamics per sample, (I - K H) F; from the discrete algebraic Riccati
    equation of one axis (F = [[1, -h], [0, 1]], H = [1, 0])."""
    from pydrake.math import DiscreteAlgebraicRiccatiEquation

    gyro_sigma, attitude_sigma, h = (
        checked_number(v, name, "steady_covariance", positive=True) for v, name in (
            (gyro_sigma, "gyro_sigma"), (attitude_sigma, "attitude_sigma"),
            (period, "period")))
    if isinstance(bias_walk, (int, float)) and not isinstance(bias_walk, bool) and \
            bias_walk == 0:
        raise ValueError("steady_covariance: bias_walk must be positive (a constant bias is "
                         "learnt for ever: its variance has no steady state)")
    bias_walk = checked_number(bias_walk, "bias_walk", "steady_covariance", positive=True)
    F, H = np.array([[1.0, -h], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    Q = np.diag([(gyro_sigma * h) ** 2, bias_walk ** 2 * h])
    prior = DiscreteAlgebraicRiccatiEquation(F.T, H.T, Q, np.array([[attitude_sigma ** 2]]))
    k = prior @ H.T / (H @ prior @ H.T + attitude_sigma ** 2)
    post = (np.eye(2) - k @ H) @ prior
    modes = np.linalg.eigvals((np.eye(2) - k @ H) @ F).astype(complex)
    return np.kron(0.5 * (post + post.T), np.eye(3)), np.kron(k, np.eye(3)), modes


def _covariance(P0) -> np.ndarray:
    """`P0` as a symmetric positive definite 6 x 6 float matrix, else a one-line ValueError
    saying what it is not."""
    try:
        P = np.array(P0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("MultiplicativeEKF: initial_covariance must be a 6 x 6 matrix of "
                         f"numbers, got {type(P0).__name__}") from None
    if P.shape != (6, 6):
        raise ValueError(f"MultiplicativeEKF: initial_covariance must be 6 x 6, got shape "
                         f"{P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("MultiplicativeEKF: initial_covariance has a non-finite entry")
    if not np.allclose(P, P.T, rtol=1e-12, atol=0.0):
        raise ValueError("MultiplicativeEKF: initial_covariance is not symmetric")
    if np.linalg.eigvalsh(P).min() <= 0:
        raise ValueError("MultiplicativeEKF: initial_covariance is not positive definite "
                         f"(smallest eigenvalue {np.linalg.eigvalsh(P).min():.3g})")
    return P


class _AttitudeFilterBase:
    """The ports, the state layout [R_hat (9), b_hat (3), omega_m of the last sample (3),
    started (1: 0 until the first sample), extra] and the sampling shared by the filters
    (a mixin for LeafSystem_[T])."""

    def _declare(self, period: float, extra: int, R0=None, b0=None):
        self.period = checked_number(period, "period", "attitude filter", positive=True)
        self.R0 = np.eye(3) if R0 is None else \
            np.array(check_rotation(R0, "attitude filter: R0"), dtype=float)
        self.b0 = np.zeros(3) if b0 is None else \
            np.asarray(as_vector(b0, 3, "attitude filter: b0"), dtype=float)
        if not np.all(np.isfinite(self.b0)):
            raise ValueError(f"attitude filter: b0 must be finite, got {self.b0.tolist()}")
        self.rates_in = self.DeclareVectorInputPort("imu_rates", 3)
        self.attitude_in = self.DeclareVectorInputPort("imu_attitude", 9)
        initial = np.concatenate([self.R0.ravel(), self.b0, np.zeros(4),
                                  self._initial_extra()])
        assert initial.size == 16 + extra
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        # the outputs depend on the state and both inputs only: declared, so that Drake
        # does not find the feedthrough by inspecting the (large) symbolic form
        self._depends = {self.xd_ticket(), self.input_port_ticket(self.rates_in.get_index()),
                         self.input_port_ticket(self.attitude_in.get_index())}
        for name, size, calc in (("attitude", 9, self._attitude), ("rates", 3, self._rates),
                                 ("bias", 3, self._bias),
                                 ("posterior", initial.size, self._posterior_output)):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=self._depends)
        self._last_key = None

    def _initial_extra(self):
        return np.zeros(0)

    def _posterior(self, context):
        """The state after the current sample, from the stored one and the inputs (on
        float, kept for the next call at the same time, state and inputs)."""
        x = context.get_discrete_state(self._state).CopyToVector()
        omega = self.rates_in.Eval(context)
        R_m = self.attitude_in.Eval(context).reshape(3, 3)
        key = None
        if x.dtype == float:
            key = (context.get_time(), x.tobytes(), omega.tobytes(), R_m.tobytes())
            if key == self._last_key:
                return self._last_value
        elif is_symbolic(x):  # the same formulas for every output port of one context
            key = (context, np.concatenate([[context.get_time()], x, omega, R_m.ravel()]))
            last = self._last_key
            if last is not None and last[0] is context and len(last[1]) == len(key[1]) \
                    and all(_expression(a).EqualTo(_expression(b))
                            for a, b in zip(last[1], key[1])):
                return self._last_value
        R, b, omega_prev, extra = x[:9].reshape(3, 3), x[9:12], x[12:15], x[16:]
        if is_symbolic(x):  # both branches, chosen by the started flag
            started = [np.concatenate([renormalize(Ri).ravel(), bi, ei]) for Ri, bi, ei in (
                self._step(R, b, omega_prev, omega, extra, R_m, first=f)
                for f in (True, False))]
            chosen = [select(x[15] == 0.0, a, c) for a, c in zip(*started)]
            value = np.concatenate([chosen[:12], omega, [1.0 + 0.0 * x[15]], chosen[12:]])
        else:
            R, b, extra = self._step(R, b, omega_prev, omega, extra, R_m,
                                     first=value_of(x[15]) == 0.0)
            value = np.concatenate([renormalize(R).ravel(), b, omega, [1.0 + 0.0 * x[15]],
                                    extra])
        if key is not None:
            self._last_key, self._last_value = key, value
        return value

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).CopyToVector()
        if is_symbolic(x):
            at_start = logical_and(x[15] == 0.0, context.get_time() < 0.5 * self.period)
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.array(
                [select(at_start, a, c) for a, c in zip(x, self._posterior(context))]))
            return
        if value_of(x[15]) == 0.0 and context.get_time() < 0.5 * self.period:
            # at t = 0 the input already shows sample 0 and shows it until the next
            # instant, whose update (reading it then) stores its estimate: storing it now
            # too would apply sample 0 twice
            discrete_state.get_mutable_vector(self._state).SetFromVector(x)
            return
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._posterior(context))

    def _posterior_output(self, context, output):
        output.SetFromVector(self._posterior(context))

    def _attitude(self, context, output):
        output.SetFromVector(self._posterior(context)[:9])

    def _rates(self, context, output):
        x = self._posterior(context)
        output.SetFromVector(x[12:15] - x[9:12])

    def _bias(self, context, output):
        output.SetFromVector(self._posterior(context)[9:12])


@TemplateSystem.define("ComplementaryFilter_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def ComplementaryFilter_(T):
    class Impl(LeafSystem_[T], _AttitudeFilterBase):
        """The complementary filter on SO(3) with bias estimation (module doc). Gains `k_P`
        [1/s] and `k_I` [1/s^2]: the defaults suit Table 4.1's sensors, whose attitude is
        far better than the integrated gyro (the steady Kalman gain of the MEKF is about
        0.1 per 1 ms sample, so k_P = 100; the bias settles in about k_P / k_I = 3 s);
        `period` [s]; initial `R0`, `b0` [rad/s]. Gains whose error dynamics are unstable
        (`error_modes` outside the unit circle) are refused unless `allow_unstable` (for a
        stability sweep)."""

        def _construct(self, *, k_P: float = 100.0, k_I: float = 30.0,
                       period: float = 0.001, R0=None, b0=None, allow_unstable=False,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            k_P = checked_number(k_P, "k_P", "ComplementaryFilter")
            k_I = checked_number(k_I, "k_I", "ComplementaryFilter")
            if k_I > 0 and k_P <= 0:
                raise ValueError("ComplementaryFilter: k_I > 0 needs k_P > 0 (without the "
                                 "attitude correction the bias loop oscillates and never "
                                 "settles)")
            period = checked_number(period, "period", "attitude filter", positive=True)
            radius = float(np.max(np.abs(error_modes(k_P, k_I, period))))
            if radius > 1.0 + 1e-12 and not allow_unstable:
                raise ValueError(
                    f"ComplementaryFilter: k_P = {k_P:g}, k_I = {k_I:g} at a period of "
                    f"{period:g} s make its error dynamics unstable (spectral radius "
                    f"{radius:.4g}; stable needs k_P h < 2 and k_I h^2 < 4 - 2 k_P h)")
            self.k_P, self.k_I, self.allow_unstable = float(k_P), float(k_I), allow_unstable
            self._declare(period, 0, R0, b0)
            self.set_name("complementary_filter")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, k_P=other.k_P, k_I=other.k_I, period=other.period,
                            R0=other.R0, b0=other.b0, allow_unstable=other.allow_unstable,
                            converter=converter)

        def _step(self, R, b, omega_prev, omega, extra, R_m, first):
            h = self.period
            if first:  # the first sample: start from the measurement
                return R_m.copy(), b, extra
            R = R @ exp((0.5 * (omega_prev + omega) - b) * h)  # propagate (module doc)
            e = vee(R.T @ R_m)  # the skew part's vector
            return R @ exp(self.k_P * h * e), b - self.k_I * h * e, extra

    return Impl


@TemplateSystem.define("MultiplicativeEKF_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def MultiplicativeEKF_(T):
    class Impl(LeafSystem_[T], _AttitudeFilterBase):
        """The multiplicative EKF on SO(3) x R^3 (module doc). Noise: `gyro_sigma` [rad/s]
        per sample, `bias_walk` [rad/s/sqrt(s)] (0: a constant bias), `attitude_sigma`
        [rad] per sample;
        initial standard deviations `sigma0_attitude` [rad] and `sigma0_bias` [rad/s], or
        the whole `initial_covariance` (6 x 6, e.g. `steady_covariance(...)[0]`: then kept
        at the first sample, which otherwise resets the attitude's to attitude_sigma^2).
        Extra output ``attitude_sigma`` (3) [rad]."""

        def _construct(self, *, gyro_sigma: float, attitude_sigma: float,
                       bias_walk: float = 1e-4, sigma0_attitude: float = 0.1,
                       sigma0_bias: float = 0.05, initial_covariance=None,
                       period: float = 0.001, R0=None, b0=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            where = "MultiplicativeEKF"
            self.gyro_sigma = checked_number(gyro_sigma, "gyro_sigma", where, positive=True)
            self.attitude_sigma = checked_number(attitude_sigma, "attitude_sigma", where,
                                          positive=True)
            self.bias_walk = checked_number(bias_walk, "bias_walk", where)  # 0: a constant bias
            self.sigma0 = (checked_number(sigma0_attitude, "sigma0_attitude", where, positive=True),
                           checked_number(sigma0_bias, "sigma0_bias", where, positive=True))
            self.initial_covariance = None
            if initial_covariance is not None:
                self.initial_covariance = _covariance(initial_covariance)
            self._declare(period, 36, R0, b0)
            self.DeclareVectorOutputPort("attitude_sigma", 3, self._sigma,
                                         prerequisites_of_calc=self._depends)
            self.set_name("mekf")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, gyro_sigma=other.gyro_sigma,
                            attitude_sigma=other.attitude_sigma, bias_walk=other.bias_walk,
                            sigma0_attitude=other.sigma0[0], sigma0_bias=other.sigma0[1],
                            initial_covariance=other.initial_covariance,
                            period=other.period, R0=other.R0, b0=other.b0,
                            converter=converter)

        def _initial_extra(self):
            if self.initial_covariance is not None:
                return self.initial_covariance.ravel()
            return np.diag([self.sigma0[0] ** 2] * 3 + [self.sigma0[1] ** 2] * 3).ravel()

        def _step(self, R, b, omega_prev, omega, extra, R_m, first):
            h = self.period
            P = extra.reshape(6, 6)
            if first and self.initial_covariance is not None:
                return R_m.copy(), b, extra
            if first:  # the first sample: start from the measurement with its uncertainty
                P = P.copy()
                P[:3, :] = P[:, :3] = 0.0
                P[:3, :3] = np.eye(3) * self.attitude_sigma ** 2
                return R_m.copy(), b, P.ravel()
            w = 0.5 * (omega_prev + omega) - b
            R = R @ exp(w * h)
            F = np.eye(6) + 0.0 * P
            F[:3, :3] = exp(-w * h)
            F[:3, 3:] = -h * np.eye(3)
            Q = np.diag([(self.gyro_sigma * h) ** 2] * 3 + [self.bias_walk ** 2 * h] * 3)
            P = F @ P @ F.T + Q
            r = log(R.T @ R_m)
            S = P[:3, :3] + np.eye(3) * self.attitude_sigma ** 2
            K = (inv(S) @ P[:3, :]).T  # P H^T S^-1, S and P symmetric
            dx = K @ r
            IKH = np.eye(6) + 0.0 * K[0, 0]
            IKH[:, :3] -= K
            P = IKH @ P @ IKH.T + self.attitude_sigma ** 2 * (K @ K.T)
            G = np.eye(6) + 0.0 * dx[0]  # the reset theta -> theta - dtheta, to first order
            G[:3, :3] = np.eye(3) - 0.5 * hat(dx[:3])
            P = G @ P @ G.T
            return R @ exp(dx[:3]), b + dx[3:], (0.5 * (P + P.T)).ravel()

        def _sigma(self, context, output):
            P = self._posterior(context)[16:].reshape(6, 6)
            if is_symbolic(P):
                output.SetFromVector(np.array([sqrt(P[i, i]) for i in range(3)]))
                return
            output.SetFromVector(np.array([sqrt(P[i, i]) if value_of(P[i, i]) > 0
                                           else 0.0 * P[i, i] for i in range(3)]))

    return Impl


ComplementaryFilter = ComplementaryFilter_[None]
MultiplicativeEKF = MultiplicativeEKF_[None]


def make_attitude_filter(kind: str, *, gyro_sigma: float, attitude_sigma: float,
                         bias_walk: float, period: float, **gains):
    """The filter `kind` (FILTER_KINDS) for the given sensor noise (per-sample standard
    deviations [rad/s], [rad]; bias random walk [rad/s/sqrt(s)]); `gains` override the
    complementary filter's k_P, k_I. ValueError for an unknown kind."""
    if kind == "complementary":
        return ComplementaryFilter(period=period, **gains)
    if kind == "mekf":
        return MultiplicativeEKF(gyro_sigma=max(gyro_sigma, 1e-6),
                                 attitude_sigma=max(attitude_sigma, 1e-7),
                                 bias_walk=max(bias_walk, 1e-7), period=period)
    raise ValueError(f"unknown attitude filter {kind!r}; known: {', '.join(FILTER_KINDS)}")
