"""The sampled-data algorithms of both engines, each written once.

Every function here is plain numba-compatible Python over named slots: functions and
constants it reads as globals, which each engine binds. The fast engine compiles these
sources into its kernels (`cvdrake.kernels.kernel_module`, glue `SOURCES`), where the
slots are the generated formulas and the kernel's constants; the reference engine runs
the same sources bound to its systems' own callables (`bind`). What a user can set (gains,
noise covariances, stops) is an argument, never a slot, so a kernel takes it as data.

Algorithms and the slots each reads:

* `matmul(A, B)`, `lu_solve(A, B)` -> (X, det A): A X = B by Gaussian elimination with
  partial pivoting (det 0 where a pivot vanishes); `wrap(value, period)`: into
  [-period/2, period/2).
* `rk4(t, x, w, h, P)`: one classical Runge-Kutta step of x' = rate(t, x, w, P) under the
  held input w and the parameters P. Slot `rate`. `rk4_lagged(t, x, w, h, P)`: the
  same step where NLAG entries from LAG_AT on are first-order lags towards held targets
  (the motors), taken exactly (time constant P[LAG_TAU_AT]). Slots `rate`, NLAG, LAG_AT,
  LAG_TAU_AT.
* `advance(t, x, w, span, steps, P)`: x over `span` s by `steps` calls of
  `substep(t, x, w, h, P)`; where they come out non-finite (steps too long for a stiff
  stretch), by REFINE times as many, twice over. Slots `substep`, REFINE.
* `next_stop(x, u, left, stops)`, `stopped_step(t, x, w, h, P, stops)`: a state driven by
  one input alone (x_i' = u_j) that the system holds in [lo, hi] (`stops`: rows (i, j, lo,
  hi)) moves linearly under a held input, so a step splits exactly where it reaches its
  stop and runs on with u_j = 0 (likewise from a stop, pushing outwards). Slot `rk4`'s.
* `variational_rk4(x, Phi, u, h)`, `ekf_advance`, `ekf_predict`, `ekf_step`: the extended
  Kalman filter of `cvdrake.estimation` (RK4 on the state and on the variational equation,
  the saltation at a stop, Joseph form, wraps, NIS; the RK4 steps per period an
  argument). Slots `model_rate(x, u)` -> (f, df/dx), `measurement_jacobian(x)` -> (h,
  dh/dx), NE, NP, EKF_PERIOD, EKF_ANGLES (NP: 1 where the measurement is an angle),
  EKF_STATE_PERIODS (NE: a state's period, 0 for none). `ekf_verdict` (with
  `positive_definite`): its divergence guard, slots EKF_OK ... EKF_NIS (the verdicts).
* `tfl_command(t, z, numbers, zeta)`: the transverse-feedback-linearising law of
  `cvdrake.tfl_law.TFLController`: the linear loops on the chains, their integral terms
  `zeta` (held from sample to sample) and the solve of D w = v - b (`numbers`: the
  gains, the outputs' periods, integral gains and bounds, the sample period, the
  references' numbers).
  Slots `tfl_all(z)` -> [chains (TOTAL), b (M), D (M * M)], `references([t, the
  references' numbers])` -> per output r_j + 1 values, M, TOTAL, RELATIVE_DEGREE.
* `samples_in(end, j, block, period)`, `last_log_row(t, period)`: a kernel's schedule,
  the samples of block j before a run's end and the last log row at t.
* `backward_difference(latest, before, count, period)`: the rate of a sampled signal from
  its last two samples, 0 until there are two (Drake's `DiscreteDerivative` with its
  initial transient suppressed).
* `detector_step`, `detector_report`, `detector_residuals`: the rotor-failure detector of
  `cvdrake.fault_detection` (its motor model, persistence count, latched declaration,
  latency and false-alarm margin) over its state vector.
* `switch_zeta`, `switch_step`, `switch_command`: the supervisor of
  `cvdrake.controllers.fault_tolerant.FaultTolerantSwitch` (the chapter-5 law's thrust
  integrators carried exactly over a sample, the mode, the command it sends).

`Layout` (`cvdrake.layouts`) is the one record layout type (field -> slice) of the kernels'
states.
"""

from __future__ import annotations

import math
import types

import numpy as np

from cvdrake.kernels import glue_sources
from cvdrake.layouts import Layout

__all__ = ["matmul", "lu_solve", "wrap", "rk4", "rk4_lagged", "advance", "next_stop",
           "stopped_step",
           "variational_rk4", "ekf_advance", "ekf_predict", "ekf_step", "positive_definite",
           "ekf_verdict", "EKF_OK", "EKF_OUT_OF_RANGE", "EKF_NOT_FINITE", "EKF_NOT_POSITIVE",
           "EKF_VARIANCE", "EKF_NIS", "EKF_VERDICTS", "tfl_command",
           "samples_in", "last_log_row", "backward_difference", "detector_step",
           "detector_report", "detector_residuals", "switch_zeta", "switch_step",
           "switch_command", "ALGORITHMS", "SOURCES", "bind", "Layout", "REFINE"]

REFINE = 16  # a span's steps that come out non-finite are retried 16 and 256 times as many


def matmul(A, B):
    """A @ B written as loops (what numba compiles for small matrices without a BLAS call)."""
    C = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[k, j]
            C[i, j] = acc
    return C


def lu_solve(A, B):
    """(X, det A) with A X = B (Gaussian elimination, partial pivoting); det 0 where a pivot
    vanishes (X is then meaningless)."""
    n, k = A.shape[0], B.shape[1]
    M_ = A.copy()
    X = B.copy()
    det = 1.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M_[r, c]) > abs(M_[p, c]):
                p = r
        if p != c:
            det = -det
            for j in range(n):
                tmp = M_[c, j]
                M_[c, j] = M_[p, j]
                M_[p, j] = tmp
            for j in range(k):
                tmp = X[c, j]
                X[c, j] = X[p, j]
                X[p, j] = tmp
        pivot = M_[c, c]
        det *= pivot
        if pivot == 0.0:
            return X, 0.0
        for r in range(c + 1, n):
            f = M_[r, c] / pivot
            for j in range(c, n):
                M_[r, j] -= f * M_[c, j]
            for j in range(k):
                X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(k):
            acc = X[c, j]
            for q in range(c + 1, n):
                acc -= M_[c, q] * X[q, j]
            X[c, j] = acc / M_[c, c]
    return X, det


def wrap(value, period):
    """`value` wrapped into [-period/2, period/2)."""
    return (value + 0.5 * period) % period - 0.5 * period


def rk4(t, x, w, h, P):
    """x(t + h) by one classical RK4 step of x' = rate(t, x, w, P), w held."""
    n = x.shape[0]
    y = np.empty(n)
    k1 = rate(t, x, w, P)
    for i in range(n):
        y[i] = x[i] + (0.5 * h) * k1[i]
    k2 = rate(t + 0.5 * h, y, w, P)
    for i in range(n):
        y[i] = x[i] + (0.5 * h) * k2[i]
    k3 = rate(t + 0.5 * h, y, w, P)
    for i in range(n):
        y[i] = x[i] + h * k3[i]
    k4 = rate(t + h, y, w, P)
    for i in range(n):  # y is read no more: it takes the result
        y[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y


def rk4_lagged(t, x, w, h, P):
    """x(t + h) by one RK4 step of x' = rate(t, x, w, P) whose entries LAG_AT ...
    LAG_AT + NLAG - 1 are first-order lags tau y' = y_target - y with targets held over
    the step (motor speeds under a held pwm; tau = P[LAG_TAU_AT] s): those take their exact
    solution y(t + s) = y(t) + tau (1 - exp(-s / tau)) y'(t) at each stage and at the end,
    the others RK4 on the rates there (fourth order in h whatever h / tau)."""
    n = x.shape[0]
    tau = P[LAG_TAU_AT]
    half = -tau * math.expm1(-0.5 * h / tau)  # a lag's effective step to t + h/2, t + h
    full = -tau * math.expm1(-h / tau)
    y = np.empty(n)
    k1 = rate(t, x, w, P)
    for i in range(n):
        y[i] = x[i] + (0.5 * h) * k1[i]
    for i in range(LAG_AT, LAG_AT + NLAG):
        y[i] = x[i] + half * k1[i]
    k2 = rate(t + 0.5 * h, y, w, P)
    for i in range(n):
        y[i] = x[i] + (0.5 * h) * k2[i]
    for i in range(LAG_AT, LAG_AT + NLAG):
        y[i] = x[i] + half * k1[i]
    k3 = rate(t + 0.5 * h, y, w, P)
    for i in range(n):
        y[i] = x[i] + h * k3[i]
    for i in range(LAG_AT, LAG_AT + NLAG):
        y[i] = x[i] + full * k1[i]
    k4 = rate(t + h, y, w, P)
    for i in range(n):  # y is read no more: it takes the result
        y[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(LAG_AT, LAG_AT + NLAG):
        y[i] = x[i] + full * k1[i]
    return y


def advance(t, x, w, span, steps, P):
    """x over `span` s by `steps` (>= 1) substeps; where they come out non-finite (steps
    too long for a stiff stretch), by REFINE times as many, twice over. A new array (the
    substeps leave x as it is)."""
    y = x
    for attempt in range(3):
        h = span / steps
        y = x
        for i in range(steps):
            y = substep(t + i * h, y, w, h, P)
        finite = True
        for i in range(y.shape[0]):
            if not math.isfinite(y[i]):
                finite = False
                break
        if finite:
            return y
        steps *= REFINE
    return y


def next_stop(x, u, left, stops):
    """(the time within `left` s at which the first stop is reached (`left`: none), its row
    in `stops` (-1: none), the bound it reaches); an input pushing its state outwards at
    its stop is set to 0 in `u`."""
    first, hit, bound_hit = left, -1, 0.0
    for k in range(stops.shape[0]):
        i, j = int(stops[k, 0]), int(stops[k, 1])
        if u[j] == 0.0:
            continue
        bound = stops[k, 3] if u[j] > 0.0 else stops[k, 2]
        if (x[i] - bound) * u[j] >= 0.0:  # at its stop, pushing outwards
            u[j] = 0.0
            continue
        reach = (bound - x[i]) / u[j]
        if reach < first:
            first, hit, bound_hit = reach, k, bound
    return first, hit, bound_hit


def stopped_step(t, x, w, h, P, stops):
    """x(t + h) by RK4 under the held w, split where a state reaches its stop."""
    u = w.copy()
    y = x.copy()
    left = h
    while True:
        first, hit, bound = next_stop(y, u, left, stops)
        y = rk4(t + (h - left), y, u, first, P)
        if hit < 0:
            return y
        y[int(stops[hit, 0])] = bound
        u[int(stops[hit, 1])] = 0.0
        left = left - first


def variational_rk4(x, Phi, u, h):
    """One RK4 step of the state x and of the variational equation Phi' = (df/dx) Phi
    (the exact derivative of the RK4 map) under the held input u."""
    f1, A1 = model_rate(x, u)
    f2, A2 = model_rate(x + (0.5 * h) * f1, u)
    f3, A3 = model_rate(x + (0.5 * h) * f2, u)
    f4, A4 = model_rate(x + h * f3, u)
    K1 = matmul(A1, Phi)
    K2 = matmul(A2, Phi + (0.5 * h) * K1)
    K3 = matmul(A3, Phi + (0.5 * h) * K2)
    K4 = matmul(A4, Phi + h * K3)
    return (x + (h / 6.0) * (f1 + 2.0 * f2 + 2.0 * f3 + f4),
            Phi + (h / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4))


def ekf_advance(x, Phi, u, h, stops):
    """One RK4 step of (x, Phi) split at the stops; at a split Phi takes the jump of the
    flow's derivative (the saltation matrix): Phi - (f- - f+) (e_i^T Phi) / u_j."""
    u = u.copy()
    left = h
    while True:
        first, hit, bound = next_stop(x, u, left, stops)
        x, Phi = variational_rk4(x, Phi, u, first)
        if hit < 0:
            return x, Phi
        i, j = int(stops[hit, 0]), int(stops[hit, 1])
        x[i] = bound
        held = u.copy()
        held[j] = 0.0
        jump = model_rate(x, u)[0] - model_rate(x, held)[0]
        Phi = Phi - np.outer(jump, Phi[i].copy()) / u[j]
        u = held
        left = left - first


def ekf_predict(x, u, stops, substeps):
    """(phi(x, u), F): the state one period EKF_PERIOD later under the held input, by
    `substeps` split RK4 steps, and the Jacobian of that map."""
    Phi = np.eye(NE)
    h = EKF_PERIOD / substeps
    for _ in range(int(substeps)):
        x, Phi = ekf_advance(x, Phi, u, h, stops)
    return x, Phi


def ekf_step(x, P, u, y, predict, Q, R, stops, substeps):
    """(x, P, innovation, NIS, det S): one filter update from the previous estimate (x, P),
    the input u held over the period and the measurement y; with `predict` False (the
    first update) a correction of (x, P) by y alone. Q: process noise per period (NE x
    NE), R: measurement noise (NP x NP), `substeps`: RK4 steps per period. det S 0: the
    innovation covariance is singular (nothing else is meaningful)."""
    if predict:
        x_pred, F = ekf_predict(x.copy(), u, stops, substeps)
        P_pred = matmul(matmul(F, P), F.T.copy()) + Q
    else:
        x_pred, P_pred = x.copy(), P.copy()
    y_pred, H = measurement_jacobian(x_pred)
    nu = y - y_pred
    for i in range(NP):
        if EKF_ANGLES[i] > 0.0:
            nu[i] = wrap(nu[i], 2.0 * np.pi)
    HP = matmul(H, P_pred)
    S = matmul(HP, H.T.copy()) + R
    Kt, det = lu_solve(S, HP)  # K^T = S^-1 H P-
    if det == 0.0:
        return x_pred, P_pred, nu, 0.0, 0.0
    K = Kt.T.copy()
    x_new = x_pred + matmul(K, nu.reshape((NP, 1)))[:, 0]
    for i in range(NE):
        if EKF_STATE_PERIODS[i] > 0.0:
            x_new[i] = wrap(x_new[i], EKF_STATE_PERIODS[i])
    A = np.eye(NE) - matmul(K, H)
    P_new = matmul(matmul(A, P_pred), A.T.copy()) + matmul(matmul(K, R), Kt)
    Snu, _ = lu_solve(S, nu.reshape((NP, 1)))
    nis = 0.0
    for i in range(NP):
        nis += nu[i] * Snu[i, 0]
    return x_new, 0.5 * (P_new + P_new.T), nu, nis, det


def positive_definite(A):
    """Whether the symmetric A (its lower triangle read) is positive definite: Cholesky's
    factorisation runs through with positive pivots."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return True


# EKF verdicts: what `ekf_verdict` found (`cvdrake.estimation.ExtendedKalmanFilter.check`
# words them)
EKF_OK, EKF_OUT_OF_RANGE, EKF_NOT_FINITE, EKF_NOT_POSITIVE, EKF_VARIANCE, EKF_NIS = range(6)
EKF_VERDICTS = {"EKF_OK": EKF_OK, "EKF_OUT_OF_RANGE": EKF_OUT_OF_RANGE,
                "EKF_NOT_FINITE": EKF_NOT_FINITE, "EKF_NOT_POSITIVE": EKF_NOT_POSITIVE,
                "EKF_VARIANCE": EKF_VARIANCE, "EKF_NIS": EKF_NIS}  # a kernel's constants


def ekf_verdict(x, P, nis, beyond, ranges, covariance_bound, nis_bound, nis_window):
    """(verdict, index, beyond): the divergence guard after an update to the estimate x
    with covariance P and NIS `nis`, checked in this order: x[i] outside a row (i, lo, hi)
    of `ranges` (EKF_OUT_OF_RANGE, index: the row), P or the NIS not finite, P not positive
    definite, the largest variance (index: its state) above `covariance_bound`, the NIS
    above `nis_bound` for `nis_window` (> 0) consecutive updates; EKF_OK else. `beyond`:
    the count of consecutive NIS values above the bound, before and after this update."""
    for r in range(ranges.shape[0]):
        v = x[int(ranges[r, 0])]
        if not (ranges[r, 1] <= v <= ranges[r, 2]):
            return EKF_OUT_OF_RANGE, r, beyond
    if not (np.all(np.isfinite(P)) and math.isfinite(nis)):
        return EKF_NOT_FINITE, 0, beyond
    if not positive_definite(P):
        return EKF_NOT_POSITIVE, 0, beyond
    worst = 0
    for i in range(P.shape[0]):
        if P[i, i] > P[worst, worst]:
            worst = i
    if P[worst, worst] > covariance_bound:
        return EKF_VARIANCE, worst, beyond
    beyond = beyond + 1 if nis > nis_bound else 0
    if nis_window > 0 and beyond >= nis_window:
        return EKF_NIS, 0, beyond
    return EKF_OK, 0, beyond


# implements: (3.10) (3.11) (4.23) (5.11) -- w = D^-1 (-b + v)
def tfl_command(t, z, numbers, zeta):
    """(w, chains, v, det D (NaN where D is not finite), whether b is finite, the integral
    terms after this sample) of the law at time t for z = (state, path coordinates, the
    formulas' parameters), the integral terms `zeta` (M) held from the sample before, and
    `numbers`: the gains (TOTAL, output after output), the outputs' periods (M, 0 for
    none), integral gains k_I (M, 0 for none) and bounds (M), the sample period T, then
    the references' numbers: v_j = y_j^(r_j)_ref - sum_i k_ji (y_j^(i) - y_j^(i)_ref) -
    zeta_j (the error e_j of an output with a period, a closed path's, wrapped into half
    of it), w = D^-1 (v - b), zeta_j after = clip(zeta_j + T k_Ij e_j, +-bound_j)."""
    values = tfl_all(z)
    refs_at = TOTAL + 3 * M + 1
    tt = np.empty(1 + numbers.size - refs_at)
    tt[0] = t
    tt[1:] = numbers[refs_at:]
    refs = references(tt)
    gains = numbers[:TOTAL]
    periods = numbers[TOTAL:TOTAL + M]
    k_integral = numbers[TOTAL + M:TOTAL + 2 * M]
    bounds = numbers[TOTAL + 2 * M:TOTAL + 3 * M]
    T = numbers[TOTAL + 3 * M]
    v = np.empty(M)
    zeta_after = np.empty(M)
    k, r0 = 0, 0
    for j in range(M):
        r = int(RELATIVE_DEGREE[j])
        acc = refs[r0 + r] - zeta[j]
        error = 0.0
        for i in range(r):
            e = values[k + i] - refs[r0 + i]
            if i == 0:
                if periods[j] > 0.0:
                    e = wrap(e, periods[j])
                error = e
            acc -= gains[k + i] * e
        v[j] = acc
        zeta_after[j] = min(max(zeta[j] + T * k_integral[j] * error, -bounds[j]), bounds[j])
        k += r
        r0 += r + 1
    D = values[TOTAL + M:].reshape((M, M))  # lu_solve works on a copy
    rhs = np.empty((M, 1))
    for j in range(M):
        rhs[j, 0] = v[j] - values[TOTAL + j]
    solution, det = lu_solve(D, rhs)
    if not np.all(np.isfinite(D)):
        det = np.nan
    b_finite = bool(np.all(np.isfinite(values[TOTAL:TOTAL + M])))
    return solution[:, 0].copy(), values[:TOTAL].copy(), v, det, b_finite, zeta_after


def samples_in(end, j, block, period):
    """How many of the `block` samples (of `period` s) of block j start before `end` s
    (inf: no end): a fast kernel computes nothing after a run's end."""
    left = (end - j * block * period) / period
    if left >= block:
        return block
    return max(0, int(math.ceil(left - 1e-9)))


def last_log_row(t, period):
    """The index of the last multiple of `period` at or before t: the last row a log
    every `period` s holds at t."""
    last = int(math.floor(t / period))
    while last * period > t:
        last -= 1
    return last


def backward_difference(latest, before, count, period):
    """(latest - before) / period where `count` >= 2 samples have been taken, else 0."""
    if count >= 2.0:
        return (latest - before) / period
    return 0.0


# the detector's state (`cvdrake.fault_detection`): model speeds (4), counts (4), samples
# started (1), declared rotor (1), declared at (1), the largest |residual| outside the run
# that declared (1), that of the current run (1)
def detector_step(x, measured, target, t, threshold, persistence, a):
    """The rotor-failure detector's state after its sample at t: `measured` the speeds
    [rad/s] (4) of the last sample, `target` the steady speeds (4) of the pwm held since;
    |residual| beyond `threshold` for `persistence` samples declares (latched); the model
    speeds then step by a = exp(-T / tau_m)."""
    y = x.copy()
    if y[8] < 2.0:
        # the command held before the first sample is not the one the motors ran on: the
        # model starts at the second sample, from the speeds measured at the first
        y[8] += 1.0
        for i in range(4):
            y[i] = measured[i]
        if y[8] < 2.0:
            return y
    elif y[9] == 0.0:
        largest, most, worst = 0.0, 0.0, 0
        for i in range(4):
            r = abs(x[i] - measured[i])
            if r > largest:
                largest = r
            y[4 + i] = y[4 + i] + 1.0 if r > threshold else 0.0
            if y[4 + i] > most:
                most, worst = y[4 + i], i
        if most >= persistence:
            y[9] = worst + 1.0
            y[10] = t
        elif most > 0.0:  # a run of samples beyond the threshold, not yet declared
            y[12] = max(y[12], largest)
        else:  # a run that ended without declaring was a near false alarm
            y[11] = max(y[11], y[12], largest)
            y[12] = 0.0
    for i in range(4):
        y[i] = a * y[i] + (1.0 - a) * target[i]
    return y


def detector_report(x, t, latency):
    """The rotor the detector reports at t (0: none): the declared one, `latency` s on."""
    if x[9] != 0.0 and t >= x[10] + latency:
        return x[9]
    return 0.0


def detector_residuals(x, measured):
    """Model speeds less the `measured` ones (4) [rad/s], 0 before the model starts."""
    r = np.zeros(4)
    if x[8] >= 2.0:
        for i in range(4):
            r[i] = x[i] - measured[i]
    return r


# the switch's state (`cvdrake.controllers.fault_tolerant.FaultTolerantSwitch`): zeta1,
# zeta2, their time, mode (0 nominal, 1 fault tolerant), the switch's time (-1 before)
def switch_zeta(x, nominal_thrust, u_d, t):
    """(zeta1 [N], zeta2 [N/s]) at t from the sample at x[2] under the held u_d [N/s^2];
    before the switch the nominal thrust and 0."""
    z = np.empty(2)
    if x[3] == 0.0:
        z[0] = nominal_thrust
        z[1] = 0.0
        return z
    dt = t - x[2]
    z[0] = x[0] + x[1] * dt + 0.5 * u_d * dt * dt
    z[1] = x[1] + u_d * dt
    return z


def switch_step(x, nominal_thrust, u_d, rotor, t):
    """The switch's state after its sample at t, `rotor` the detector's report (0: none)."""
    y = x.copy()
    y[0:2] = switch_zeta(x, nominal_thrust, u_d, t)
    if y[3] == 0.0 and rotor != 0.0:
        y[3] = 1.0
        y[4] = t
    y[2] = t
    return y


def switch_command(x, nominal, w, input_map):
    """(u_t [N], tau [N m]) the switch sends: `nominal` (4) before it, after it
    `input_map` (4, 3) of (zeta1 at its last sample, the law's torques w[1], w[2])."""
    if x[3] == 0.0:
        return nominal.copy()
    out = np.zeros(4)
    for i in range(4):
        out[i] = input_map[i, 0] * x[0] + input_map[i, 1] * w[1] + input_map[i, 2] * w[2]
    return out


ALGORITHMS = (matmul, lu_solve, wrap, rk4, rk4_lagged, advance, next_stop, stopped_step,
              variational_rk4,
              ekf_advance, ekf_predict, ekf_step, positive_definite, ekf_verdict,
              tfl_command, samples_in, last_log_row, backward_difference,
              detector_step, detector_report, detector_residuals, switch_zeta, switch_step,
              switch_command)


SOURCES = dict(zip((fn.__name__ for fn in ALGORITHMS), glue_sources(ALGORITHMS)))
"""name -> source, read at import (the kernels are built from the code imported)."""


def bind(names, **slots) -> types.SimpleNamespace:
    """The algorithms `names` (with those they call) as plain Python functions whose slots
    are `slots` (functions and constants, module doc): the reference engine's binding.
    REFINE, the EKF verdicts and the shared helpers are there unless given."""
    namespace = {"np": np, "math": math, "REFINE": REFINE, **EKF_VERDICTS}
    namespace.update(slots)
    for name, source in SOURCES.items():
        if name not in slots:
            exec(compile(source, f"<cvdrake.sampled.{name}>", "exec"), namespace)
    unknown = set(names) - set(SOURCES)
    if unknown:
        raise ValueError(f"bind: no algorithm {sorted(unknown)}")
    return types.SimpleNamespace(**{name: namespace[name] for name in names})
