"""A discrete-time extended Kalman filter for any Drake system with continuous state.

The process model is the system itself: its state is carried over one sample period under
the held input by fixed-step RK4 (`substeps` per period), and the exact Jacobian F of that
discrete map comes with it (RK4 on the variational equation, stage Jacobians by
AutoDiffXd). A state driven by one input alone (x_i' = u_j, a servo's position, say) may
have a stop, [lo, hi], that the true system holds it in (`stops`): under the held input
x_i moves linearly, so an RK4 step splits exactly where it reaches its stop, and from there
runs with u_j = 0 (likewise from the start of a step at the stop, pushing outwards). At
the split, F takes the jump of the flow's derivative (its saltation matrix): Phi+ = Phi- -
(f- - f+) (e_i^T Phi-) / u_j, with f-, f+ the rates before and after; for x_i' = u_j alone
it zeroes row i, since a state at its stop no longer depends on where it started. A model that supports symbolic Expression is evaluated through its compiled
form (`cvdrake.compiled`), which is the same function at a third of the cost. The
measurement function `h(x)` (or a matrix C) is differentiated the same way. Q is the
covariance of the process noise added per period, R that of one measurement.

Update at each sample `k` (the measurement y_k of the state at t_k, the input u_{k-1} held
over the period before it):
    x- = phi(x_{k-1}, u_{k-1}),  P- = F P F^T + Q   (k > 0; at k = 0, x- = x0, P- = P0)
    nu = y_k - h(x-) (wrapped into (-pi, pi] where marked as an angle),  S = H P- H^T + R
    K = P- H^T S^-1,  x = x- + K nu,  P = (I - K H) P- (I - K H)^T + K R K^T (Joseph form)
    (x_i wrapped into [-T_i/2, T_i/2) for states the model is T_i-periodic in, `state_periods`)
    NIS = nu^T S^-1 nu (chi-square with p degrees of freedom when the filter is consistent).
The initial estimate (x0, P0) is of the state at the first sample, so the first update is a
correction only: no period has passed before it. (Predicting over one would move the
estimate a period ahead of its measurement, and a filter trusting a precise sensor would
explain that gap with a wrong velocity.)

Divergence guard: the filter stops the run (ValueError, one line "EKF diverged at t = ...:
...") when the NIS stays above its chi-square bound (`nis_probability`, 99.9 % by default)
for `nis_window` consecutive updates, when the covariance becomes non-finite, not
positive definite, or has a variance beyond `covariance_bound` (default 1e6 times the
largest initial variance), or when an estimate leaves its range in `state_bounds` (e.g.
near an angle the model is singular at): the estimate no longer describes the state, and a
controller fed by it would act on nothing.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.framework import LeafSystem

from cvdrake.compiled import compile_system
from cvdrake.sampled import (EKF_NOT_FINITE, EKF_NOT_POSITIVE, EKF_OK, EKF_OUT_OF_RANGE,
                             EKF_VARIANCE, bind)

__all__ = ["ExtendedKalmanFilter", "EKFDiverged", "chi_square_quantile"]


def _chi_square_upper_tail(x: float, dof: int) -> float:
    """P(X > x) for X chi-square with an integer `dof` (closed forms: a Poisson sum for even
    dof, the normal tail and a finite series for odd dof)."""
    import math

    if dof % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, dof // 2):
            term *= (x / 2.0) / i
            total += term
        return math.exp(-x / 2.0) * total
    r = math.sqrt(x)
    tail = math.erfc(r / math.sqrt(2.0))  # 2 Q_N(sqrt x)
    phi = math.exp(-x / 2.0) / math.sqrt(2.0 * math.pi)
    term, total = r, 0.0
    for k in range(1, (dof - 1) // 2 + 1):
        total += term
        term *= x / (2 * k + 1)
    return tail + 2.0 * phi * total


def chi_square_quantile(probability: float, dof: int) -> float:
    """The `probability` quantile of the chi-square distribution with an integer `dof`
    degrees of freedom (bisection on its closed-form distribution function)."""
    if not (0.0 < probability < 1.0) or int(dof) != dof or dof < 1:
        raise ValueError(f"chi_square_quantile: need 0 < probability < 1 and an integer dof "
                         f">= 1, got {probability}, {dof}")
    lo, hi = 0.0, float(dof)
    while 1.0 - _chi_square_upper_tail(hi, int(dof)) < probability:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 1.0 - _chi_square_upper_tail(mid, int(dof)) < probability:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _spd(M, n, name):
    M = np.atleast_2d(np.asarray(M, float))
    if M.shape == (1, n) or M.shape == (n, 1):
        M = np.diag(M.reshape(-1))
    if M.shape != (n, n) or not np.allclose(M, M.T) or np.min(np.linalg.eigvalsh(M)) < 0:
        raise ValueError(f"ExtendedKalmanFilter: {name} must be a symmetric positive "
                         f"semi-definite {n}x{n} matrix (or its diagonal)")
    return M


class EKFDiverged(ValueError):
    """The filter's divergence guard fired (module doc); the message is one line."""


class ExtendedKalmanFilter(LeafSystem):
    """EKF around `model` (module doc).

    Input ports ``u`` (the model's input size): the input held over the last period;
    ``y`` (p): the measurement. Output ports ``estimate`` (n), ``covariance`` (n*n,
    row-major), ``innovation`` (p), ``nis`` (1). Discrete state: the same, updated every
    `period` s at `offset`.

    Arguments: `model` (a Drake system with one vector input port and n continuous
    states, convertible to AutoDiffXd); `measurement` (fn(x) -> p values, written to
    accept AutoDiffXd arrays, or a p x n matrix); `period` [s]; `Q` (n x n, per period),
    `R` (p x p); `x0`, `P0` (the initial estimate and covariance); `angles` (indices of
    measurement entries that are angles); `substeps` (RK4 steps per period); the guard's
    `nis_probability`, `nis_window` (updates), `covariance_bound` and `state_bounds`
    ({index: (lo, hi)}, the ranges estimates must stay in) (module doc; a `nis_window` of 0
    turns the NIS test off); `state_periods` ({index: T}: the model is T-periodic in that
    state, whose estimate is kept in [-T/2, T/2)); `stops` ({state index i: (input index
    j, lo, hi)}: x_i' = u_j and the true system holds x_i in [lo, hi], module doc);
    `state_names` (n, for messages).

    Attributes `model` (the model system as given) and `measurement` (fn(x) -> p values)
    are what the filter computes with, for other engines of the same filter.

    Float only (a plain LeafSystem): the filter differentiates its model internally with
    AutoDiffXd; a Diagram holding it is simulated, not linearised through it.
    """

    def __init__(self, model, measurement, *, period, Q, R, x0, P0, angles=(), substeps=4,
                 offset=0.0, nis_probability=0.999, nis_window=10, covariance_bound=None,
                 state_bounds=None, state_periods=None, stops=None, state_names=None):
        super().__init__()
        if model.num_input_ports() != 1:
            raise ValueError("ExtendedKalmanFilter: the model needs exactly one input port")
        self.model = model
        try:
            core = compile_system(model)
        except ValueError:  # no symbolic form: evaluate the system itself
            core = model
        self._model = core.ToAutoDiffXd()
        self._ctx = self._model.CreateDefaultContext()
        self._fixed_input = None  # the input fixed on self._ctx
        self.n = self._ctx.num_continuous_states()
        self.m = self._model.get_input_port(0).size()
        if self.n == 0:
            raise ValueError("ExtendedKalmanFilter: the model has no continuous state")
        if callable(measurement):
            self.measurement = measurement
            self.p = len(np.atleast_1d(measurement(np.zeros(self.n))))
        else:
            C = np.atleast_2d(np.asarray(measurement, float))
            if C.shape[1] != self.n:
                raise ValueError(f"ExtendedKalmanFilter: measurement matrix must have {self.n} "
                                 f"columns, got shape {C.shape}")
            self.measurement = lambda x, C=C: C @ x
            self.p = C.shape[0]
        if not (period > 0 and 0 <= offset < period):
            raise ValueError("ExtendedKalmanFilter: need period > 0 and 0 <= offset < period")
        if int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"ExtendedKalmanFilter: substeps must be an integer >= 1, got "
                             f"{substeps}")
        if int(nis_window) != nis_window or nis_window < 0:
            raise ValueError(f"ExtendedKalmanFilter: nis_window must be an integer >= 0, got "
                             f"{nis_window}")
        self.period, self.substeps = float(period), int(substeps)
        self.Q, self.R = _spd(Q, self.n, "Q"), _spd(R, self.p, "R")
        self.angles = tuple(int(i) for i in angles)
        x0 = np.asarray(x0, float)
        if x0.shape != (self.n,):
            raise ValueError(f"ExtendedKalmanFilter: x0 must have {self.n} entries")
        P0 = _spd(P0, self.n, "P0")
        self.x0, self.P0 = x0, P0
        self.nis_window, self.nis_probability = int(nis_window), float(nis_probability)
        self.nis_bound = chi_square_quantile(self.nis_probability, self.p)
        self.covariance_bound = (1e6 * float(np.max(np.diag(P0) + np.diag(self.Q)))
                                 if covariance_bound is None else float(covariance_bound))
        if not (self.covariance_bound > 0 and np.isfinite(self.covariance_bound)):
            raise ValueError("ExtendedKalmanFilter: covariance_bound must be a positive number")
        self.state_names = ([f"state {k + 1}" for k in range(self.n)] if state_names is None
                            else [str(s) for s in state_names])
        if len(self.state_names) != self.n:
            raise ValueError(f"ExtendedKalmanFilter: state_names must have {self.n} entries")
        self.state_periods = {int(i): float(T) for i, T in (state_periods or {}).items()}
        for i, T in self.state_periods.items():
            if not (0 <= i < self.n and T > 0 and np.isfinite(T)):
                raise ValueError(f"ExtendedKalmanFilter: state_periods[{i}] must name a state "
                                 f"(0..{self.n - 1}) and a positive period, got {T}")
        self.state_bounds = {int(i): (float(lo), float(hi))
                             for i, (lo, hi) in (state_bounds or {}).items()}
        for i, (lo, hi) in self.state_bounds.items():
            if not (0 <= i < self.n and lo < hi):
                raise ValueError(f"ExtendedKalmanFilter: state_bounds[{i}] must name a state "
                                 f"(0..{self.n - 1}) and a range lo < hi, got {(lo, hi)}")
            if not lo <= x0[i] <= hi:
                raise ValueError(f"ExtendedKalmanFilter: x0[{i}] = {x0[i]} is outside its "
                                 f"state_bounds {(lo, hi)}")
        self.stops = self._check_stops(stops or {})
        self._bind()
        self.DeclareVectorInputPort("u", self.m)
        self.DeclareVectorInputPort("y", self.p)
        n, p = self.n, self.p
        self._layout = {"estimate": (0, n), "covariance": (n, n * n),
                        "innovation": (n + n * n, p), "nis": (n + n * n + p, 1)}
        # the state ends with the count of consecutive updates whose NIS was beyond its bound
        # and whether the first update (a correction only) has been made
        self.DeclareDiscreteState(np.concatenate([x0, P0.reshape(-1), np.zeros(p + 3)]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        for name, (lo, size) in self._layout.items():
            self.DeclareVectorOutputPort(name, size, self._output(lo, size),
                                         prerequisites_of_calc={self.all_state_ticket()})

    def _output(self, lo, size):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state_vector().CopyToVector()[
                lo:lo + size])
        return calc

    def set_initial(self, context, x0, P0=None):
        """Set the estimate and covariance (default: the constructor's P0) in this filter's
        (sub)context."""
        P0 = self.P0 if P0 is None else P0
        state = np.concatenate([np.asarray(x0, float), _spd(P0, self.n, "P0").reshape(-1),
                                np.zeros(self.p + 3)])
        context.get_mutable_discrete_state_vector().SetFromVector(state)

    def _check_stops(self, stops):
        """{i: (j, lo, hi)} checked: indices in range, lo < hi, x0_i inside, and x_i' = u_j
        (the gradient of x_i' at x0, in x and u, is that of u_j)."""
        out = {}
        for i, spec in stops.items():
            i = int(i)
            j, lo, hi = int(spec[0]), float(spec[1]), float(spec[2])
            if not (0 <= i < self.n and 0 <= j < self.m and lo < hi):
                raise ValueError(f"ExtendedKalmanFilter: stops[{i}] must name a state (0.."
                                 f"{self.n - 1}), an input (0..{self.m - 1}) and lo < hi, got "
                                 f"{tuple(spec)}")
            if not lo <= self.x0[i] <= hi:
                raise ValueError(f"ExtendedKalmanFilter: x0[{i}] = {self.x0[i]} is outside its "
                                 f"stop [{lo}, {hi}]")
            ctx = self._model.CreateDefaultContext()
            xu = InitializeAutoDiff(np.concatenate([self.x0, np.zeros(self.m)])).reshape(-1)
            ctx.SetContinuousState(xu[:self.n])
            self._model.get_input_port(0).FixValue(ctx, xu[self.n:])
            rate = self._model.EvalTimeDerivatives(ctx).CopyToVector()[i]
            expected = np.zeros(self.n + self.m)
            expected[self.n + j] = 1.0
            if not np.allclose(rate.derivatives(), expected, atol=1e-12):
                raise ValueError(f"ExtendedKalmanFilter: stops[{i}] needs the model's "
                                 f"x{i}' = u{j}, a rate set by that input alone")
            out[i] = (j, lo, hi)
        return out

    # the filter as plain functions: `cvdrake.sampled`'s, bound to this model -----------------
    def _bind(self):
        """The shared EKF algorithms (`cvdrake.sampled`) with this filter's slots: the model's
        rate and Jacobian by AutoDiffXd, the measurement's by AutoDiffXd, numpy's product."""
        self._stop_rows = np.array([[i, j, lo, hi] for i, (j, lo, hi) in
                                    sorted(self.stops.items())], float).reshape(-1, 4)
        # `state_bounds` as rows (state, lo, hi), in order: `ekf_verdict`'s `ranges`
        self.range_rows = np.array([[i, lo, hi] for i, (lo, hi) in self.state_bounds.items()],
                                   float).reshape(-1, 3)
        periods = np.array([self.state_periods.get(i, 0.0) for i in range(self.n)])
        self._algorithms = bind(
            ("ekf_predict", "ekf_step", "ekf_verdict"), model_rate=self._rate,
            measurement_jacobian=self._measurement_jacobian, matmul=np.matmul,
            NE=self.n, NP=self.p, EKF_PERIOD=self.period,
            EKF_ANGLES=np.isin(np.arange(self.p), self.angles).astype(float),
            EKF_STATE_PERIODS=periods)

    def predict(self, x, u):
        """(phi(x, u), F): the state one period later under the held input and its Jacobian.

        RK4 on the state and, with the stage Jacobians A = df/dx from AutoDiffXd, on the
        variational equation Phi' = A Phi: the exact derivative of the RK4 map; steps split
        at the `stops` (module doc; `cvdrake.sampled.ekf_predict`)."""
        return self._algorithms.ekf_predict(np.array(x, float), np.asarray(u, float),
                                            self._stop_rows, self.substeps)

    def _rate(self, z, u):
        """f and df/dx at the state z under the input u (one AutoDiffXd evaluation of the
        model)."""
        if self._fixed_input is None or not np.array_equal(self._fixed_input, u):
            self._fixed_input = np.array(u, float)
            self._model.get_input_port(0).FixValue(
                self._ctx, np.array([AutoDiffXd(float(v), np.zeros(self.n)) for v in u]))
        self._ctx.SetContinuousState(InitializeAutoDiff(z).reshape(-1))
        d = self._model.EvalTimeDerivatives(self._ctx).CopyToVector()
        return ExtractValue(d).reshape(-1), ExtractGradient(d).reshape(self.n, self.n)

    def _measurement_jacobian(self, x):
        """h and dh/dx at the state x (the measurement on AutoDiffXd)."""
        hz = np.atleast_1d(self.measurement(InitializeAutoDiff(x).reshape(-1)))
        value = np.array([float(e.value()) for e in hz])
        H = np.array([e.derivatives() if e.derivatives().size else np.zeros(self.n)
                      for e in hz]).reshape(self.p, self.n)
        return value, H

    def step(self, x, P, u, y, predict=True):
        """One filter update: (x, P, innovation, NIS) from the previous estimate (x, P),
        the input u held over the period and the new measurement y; with `predict` False
        (the first update) a correction of (x, P) by y alone (`cvdrake.sampled.ekf_step`).
        ValueError where the innovation covariance is singular or the estimate not finite."""
        x_new, P_new, nu, nis, det = self._algorithms.ekf_step(
            np.array(x, float), np.array(P, float), np.asarray(u, float),
            np.asarray(y, float), bool(predict), self.Q, self.R, self._stop_rows,
            self.substeps)
        if det == 0.0:
            raise ValueError("the innovation covariance is singular")
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(P_new))):
            raise ValueError("the estimate became non-finite")
        return x_new, P_new, nu, float(nis)

    def check(self, x, P, nis, beyond, t=None):
        """The divergence guard (module doc) after an update to the estimate x with
        covariance P and the given NIS; `beyond`: the count of consecutive NIS values above
        the bound before it. Returns the new count; raises EKFDiverged with a one-line
        reason."""
        verdict, index, beyond = self._algorithms.ekf_verdict(
            np.asarray(x, float), np.asarray(P, float), float(nis), int(beyond),
            self.range_rows, self.covariance_bound, self.nis_bound, self.nis_window)
        self.raise_verdict(verdict, index, x, P, nis, beyond, t)
        return beyond

    def raise_verdict(self, verdict, index, x, P, nis, beyond, t=None):
        """EKFDiverged with the one-line reason of `cvdrake.sampled.ekf_verdict`'s
        (verdict, index) after the update to (x, P) with its NIS and count `beyond`; nothing
        for EKF_OK."""
        if verdict == EKF_OK:
            return
        when = "" if t is None else f" at t = {t:.6g} s"
        if verdict == EKF_OUT_OF_RANGE:
            i, lo, hi = self.range_rows[index]
            i = int(i)
            reason = (f"the estimate of {self.state_names[i]} left its range "
                      f"[{lo:.4g}, {hi:.4g}]: {x[i]:.4g}")
        elif verdict == EKF_NOT_FINITE:
            reason = "the covariance or the NIS is not finite"
        elif verdict == EKF_NOT_POSITIVE:
            reason = ("the covariance is not positive definite (smallest eigenvalue "
                      f"{np.linalg.eigvalsh(P)[0]:.3g})")
        elif verdict == EKF_VARIANCE:
            reason = (f"the variance of {self.state_names[index]} is {P[index, index]:.3g}, "
                      f"beyond its bound {self.covariance_bound:.3g}")
        else:
            reason = (f"NIS above {self.nis_bound:.3g} (chi-square, {self.p} dof, "
                      f"{100 * self.nis_probability:g} %) for {beyond} consecutive updates "
                      f"(last {nis:.3g}): the measurements contradict the model")
        raise EKFDiverged(f"EKF diverged{when}: {reason}")

    @staticmethod
    def diverged(t, reason):
        """The EKFDiverged error of an update at time `t` [s] that failed for `reason`."""
        return EKFDiverged(f"EKF diverged at t = {t:.6g} s: {reason}")

    def _update(self, context, discrete_state):
        s = context.get_discrete_state_vector().CopyToVector()
        n = self.n
        x, P = s[:n], s[n:n + n * n].reshape(n, n)
        t = context.get_time()
        try:
            x, P, nu, nis = self.step(x, P, self.get_input_port(0).Eval(context),
                                      self.get_input_port(1).Eval(context),
                                      predict=bool(s[-1]))
        except ValueError as err:
            raise self.diverged(t, str(err)) from None
        beyond = self.check(x, P, nis, int(s[-2]), t)
        discrete_state.get_mutable_vector().SetFromVector(
            np.concatenate([x, P.reshape(-1), nu, [nis, beyond, 1.0]]))
