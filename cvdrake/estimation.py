"""A discrete-time extended Kalman filter for any Drake system with continuous state.

The process model is the system itself: its state is carried over one sample period under
the held input by fixed-step RK4 (`substeps` per period), and the exact Jacobian F of that
discrete map comes with it (RK4 on the variational equation, stage Jacobians by
AutoDiffXd). A model that supports symbolic Expression is evaluated through its compiled
form (`cvdrake.compiled`), which is the same function at a third of the cost. The
measurement function `h(x)` (or a matrix C) is differentiated the same way. Q is the
covariance of the process noise added per period, R that of one measurement.

Update at each sample `k` (the measurement y_k of the state at t_k, the input u_{k-1} held
over the period before it):
    x- = phi(x_{k-1}, u_{k-1}),  P- = F P F^T + Q
    nu = y_k - h(x-) (wrapped into (-pi, pi] where marked as an angle),  S = H P- H^T + R
    K = P- H^T S^-1,  x = x- + K nu,  P = (I - K H) P- (I - K H)^T + K R K^T (Joseph form)
    NIS = nu^T S^-1 nu (chi-square with p degrees of freedom when the filter is consistent).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.framework import LeafSystem

from cvdrake.compiled import compile_system

__all__ = ["ExtendedKalmanFilter"]


def _spd(M, n, name):
    M = np.atleast_2d(np.asarray(M, float))
    if M.shape == (1, n) or M.shape == (n, 1):
        M = np.diag(M.reshape(-1))
    if M.shape != (n, n) or not np.allclose(M, M.T) or np.min(np.linalg.eigvalsh(M)) < 0:
        raise ValueError(f"ExtendedKalmanFilter: {name} must be a symmetric positive "
                         f"semi-definite {n}x{n} matrix (or its diagonal)")
    return M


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
    measurement entries that are angles); `substeps` (RK4 steps per period).

    Float only (a plain LeafSystem): the filter differentiates its model internally with
    AutoDiffXd; a Diagram holding it is simulated, not linearised through it.
    """

    def __init__(self, model, measurement, *, period, Q, R, x0, P0, angles=(), substeps=4,
                 offset=0.0):
        super().__init__()
        if model.num_input_ports() != 1:
            raise ValueError("ExtendedKalmanFilter: the model needs exactly one input port")
        try:
            core = compile_system(model)
        except ValueError:  # no symbolic form: evaluate the system itself
            core = model
        self._model = core.ToAutoDiffXd()
        self._ctx = self._model.CreateDefaultContext()
        self.n = self._ctx.num_continuous_states()
        self.m = self._model.get_input_port(0).size()
        if self.n == 0:
            raise ValueError("ExtendedKalmanFilter: the model has no continuous state")
        if callable(measurement):
            self._h = measurement
            self.p = len(np.atleast_1d(measurement(np.zeros(self.n))))
        else:
            C = np.atleast_2d(np.asarray(measurement, float))
            if C.shape[1] != self.n:
                raise ValueError(f"ExtendedKalmanFilter: measurement matrix must have {self.n} "
                                 f"columns, got shape {C.shape}")
            self._h = lambda x, C=C: C @ x
            self.p = C.shape[0]
        if not (period > 0 and 0 <= offset < period):
            raise ValueError("ExtendedKalmanFilter: need period > 0 and 0 <= offset < period")
        if int(substeps) < 1:
            raise ValueError("ExtendedKalmanFilter: substeps must be >= 1")
        self.period, self.substeps = float(period), int(substeps)
        self.Q, self.R = _spd(Q, self.n, "Q"), _spd(R, self.p, "R")
        self.angles = tuple(int(i) for i in angles)
        x0 = np.asarray(x0, float)
        if x0.shape != (self.n,):
            raise ValueError(f"ExtendedKalmanFilter: x0 must have {self.n} entries")
        P0 = _spd(P0, self.n, "P0")
        self.x0, self.P0 = x0, P0
        self.DeclareVectorInputPort("u", self.m)
        self.DeclareVectorInputPort("y", self.p)
        n, p = self.n, self.p
        self._layout = {"estimate": (0, n), "covariance": (n, n * n),
                        "innovation": (n + n * n, p), "nis": (n + n * n + p, 1)}
        self.DeclareDiscreteState(np.concatenate([x0, P0.reshape(-1), np.zeros(p + 1)]))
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
                                np.zeros(self.p + 1)])
        context.get_mutable_discrete_state_vector().SetFromVector(state)

    # the filter as plain functions ------------------------------------------------------------
    def predict(self, x, u):
        """(phi(x, u), F): the state one period later under the held input and its Jacobian.

        RK4 on the state and, with the stage Jacobians A = df/dx from AutoDiffXd, on the
        variational equation Phi' = A Phi: the exact derivative of the RK4 map."""
        n = self.n
        u_ad = np.array([AutoDiffXd(float(v), np.zeros(n)) for v in np.asarray(u, float)])
        self._model.get_input_port(0).FixValue(self._ctx, u_ad)
        z, Phi = np.asarray(x, float).copy(), np.eye(n)
        h = self.period / self.substeps
        for _ in range(self.substeps):
            f1, A1 = self._rate(z)
            f2, A2 = self._rate(z + 0.5 * h * f1)
            f3, A3 = self._rate(z + 0.5 * h * f2)
            f4, A4 = self._rate(z + h * f3)
            K1 = A1 @ Phi
            K2 = A2 @ (Phi + 0.5 * h * K1)
            K3 = A3 @ (Phi + 0.5 * h * K2)
            K4 = A4 @ (Phi + h * K3)
            z = z + (h / 6.0) * (f1 + 2.0 * f2 + 2.0 * f3 + f4)
            Phi = Phi + (h / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        return z, Phi

    def _rate(self, z):
        """f and df/dx at the state z (one AutoDiffXd evaluation of the model)."""
        self._ctx.SetContinuousState(InitializeAutoDiff(z).reshape(-1))
        d = self._model.EvalTimeDerivatives(self._ctx).CopyToVector()
        return ExtractValue(d).reshape(-1), ExtractGradient(d).reshape(self.n, self.n)

    def step(self, x, P, u, y):
        """One filter update: (x, P, innovation, NIS) from the previous estimate (x, P),
        the input u held over the period and the new measurement y."""
        x_pred, F = self.predict(x, u)
        P_pred = F @ P @ F.T + self.Q
        z = InitializeAutoDiff(x_pred).reshape(-1)
        hz = np.atleast_1d(self._h(z))
        y_pred = np.array([float(e.value()) for e in hz])
        H = np.array([e.derivatives() if e.derivatives().size else np.zeros(self.n)
                      for e in hz]).reshape(self.p, self.n)
        nu = np.asarray(y, float) - y_pred
        for i in self.angles:
            nu[i] = (nu[i] + np.pi) % (2.0 * np.pi) - np.pi
        S = H @ P_pred @ H.T + self.R
        K = np.linalg.solve(S, H @ P_pred).T
        x_new = x_pred + K @ nu
        A = np.eye(self.n) - K @ H
        P_new = A @ P_pred @ A.T + K @ self.R @ K.T
        nis = float(nu @ np.linalg.solve(S, nu))
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(P_new))):
            raise ValueError("ExtendedKalmanFilter: the estimate became non-finite")
        return x_new, 0.5 * (P_new + P_new.T), nu, nis

    def _update(self, context, discrete_state):
        s = context.get_discrete_state_vector().CopyToVector()
        n = self.n
        x, P = s[:n], s[n:n + n * n].reshape(n, n)
        x, P, nu, nis = self.step(x, P, self.get_input_port(0).Eval(context),
                                  self.get_input_port(1).Eval(context))
        discrete_state.get_mutable_vector().SetFromVector(
            np.concatenate([x, P.reshape(-1), nu, [nis]]))
