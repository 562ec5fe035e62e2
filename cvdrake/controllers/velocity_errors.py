"""The family F_{R,Omega} of §8.2.1 (beyond the thesis: it proposes the family and no
controller) and a first controller of it.

A function f(R, R_d, Omega, Omega_d) -> so(3) of positions and velocities belongs to
F_{R,Omega} where (A1) it is C^1 and (A2) its differential with respect to Omega is
non-singular near (I, I, 0, 0). The five examples of §8.2.1, as vectors g = vee(f), with
E = R_d^T R and Adj_X(hat(w)) = X hat(w) X^T = hat(X w); in 2, 3 and 5 the desired rate
is carried into the body frame by Adj_{R^T R_d}, i.e. E^T Omega_d (ERRATA 24: the printed
Adj_{R_d^T R} leaves the reduced dynamics below off their first-order form):

    1: g = Omega_d - Omega + log(R^T R_d)
    2: g = Omega - E^T Omega_d + log(E)
    3: g = Omega - E^T Omega_d + vee(E - E^T)
    4: g = Omega - Omega_d + a vee(E - E^T)        (a = `a`, 1 by default)
    5: g = trace(I - R^T R_d) (Omega - E^T Omega_d + log(E))

The controller of relative degree one (`FROmegaController`): along R' = R hat(Omega),
R_d' = R_d hat(Omega_d), Omega_d' = u_d,

    g' = A(x) + B(x) Omega',   B = dg/dOmega (A2: invertible),

and the torque makes g' = -K g exactly:

    Omega'* = B^-1 (-K g - A),   tau = J Omega'* + Omega x J Omega,

with A and B from one forward pass of AutoDiffXd (4 directions: time along the flow and
the three of Omega). On g = 0 the attitude obeys a first-order system (`reduced_rates`):
Omega = Omega(R, R_d, Omega_d) solved from g = 0, e.g. for (2) Omega = E^T Omega_d - log E:
the body rate of E is then -log E, so d/dt log E = -log E exactly and log E decays as e^-t
for any reference.

`check_A2(name)` samples the neighbourhood and reports where det B vanishes: (5) fails A2
at the identity itself (B = trace(I - R^T R_d) I = 0 at R = R_d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector, LeafSystem

from cvdrake.so3 import distance, hat, log, vee

__all__ = ["FRO_EXAMPLES", "fro_function", "FROmegaController", "check_A2", "A2Report",
           "flow_derivatives"]


def _E(R, R_d):
    return R_d.T @ R


def _g1(R, R_d, W, W_d, a):
    return W_d - W + log(R.T @ R_d)


def _g2(R, R_d, W, W_d, a):
    E = _E(R, R_d)
    return W - E.T @ W_d + log(E)


def _g3(R, R_d, W, W_d, a):
    E = _E(R, R_d)
    return W - E.T @ W_d + vee(E - E.T)


def _g4(R, R_d, W, W_d, a):
    E = _E(R, R_d)
    return W - W_d + a * vee(E - E.T)


def _g5(R, R_d, W, W_d, a):
    E = _E(R, R_d)
    trace = 3.0 - (R.T @ R_d).trace()
    return trace * (W - E.T @ W_d + log(E))


FRO_EXAMPLES = {"1": _g1, "2": _g2, "3": _g3, "4": _g4, "5": _g5}
"""The five examples of §8.2.1 as g(R, R_d, Omega, Omega_d, a) = vee(f) (module doc)."""


def fro_function(name: str):
    """The example `name` ("1".."5") of FRO_EXAMPLES; ValueError naming the known ones."""
    try:
        return FRO_EXAMPLES[str(name)]
    except KeyError:
        raise ValueError(f"unknown F_R,Omega function {name!r}; known: "
                         f"{', '.join(FRO_EXAMPLES)}") from None


def flow_derivatives(g, R, R_d, W, W_d, u_d, a=1.0):
    """(g, A, B) at one float state: g, its rate A along the flow with Omega' = 0, and
    B = dg/dOmega (3 x 3), from one AutoDiffXd pass (module doc)."""
    def ad(value, grad):
        return AutoDiffXd(float(value), np.asarray(grad, float))

    R_dot, Rd_dot = R @ hat(W), R_d @ hat(W_d)
    Rj = np.array([[ad(R[i, j], [R_dot[i, j], 0, 0, 0]) for j in range(3)] for i in range(3)])
    Rdj = np.array([[ad(R_d[i, j], [Rd_dot[i, j], 0, 0, 0]) for j in range(3)]
                    for i in range(3)])
    Wj = np.array([ad(W[k], np.eye(4)[k + 1]) for k in range(3)])
    Wdj = np.array([ad(W_d[k], [u_d[k], 0, 0, 0]) for k in range(3)])
    out = g(Rj, Rdj, Wj, Wdj, a)
    value = np.array([e.value() for e in out])
    grads = np.array([e.derivatives() if e.derivatives().size else np.zeros(4) for e in out])
    return value, grads[:, 0], grads[:, 1:4]


class FROmegaController(LeafSystem):
    """The relative-degree-one controller of a function of F_{R,Omega} (module doc): the
    torque that makes g' = -K g. Arguments: `function` ("1".."5" or g(R, R_d, W, W_d, a)),
    `J` (3 x 3 or RigidBodyParams), `K` [1/s] (a number or 3 x 3), `a` (of example 4).

    Input ports ``R`` (9), ``Omega`` (3) [rad/s], ``reference`` (15: R_d, Omega_d, u_d);
    output ports ``torque`` (3) [N m], ``f`` (3: g), ``attitude_error`` (1: Lambda),
    ``lyapunov`` (1: |g|^2 / 2), ``det_B`` (1). Float only (a plain LeafSystem): every
    evaluation already runs an AutoDiffXd pass for A and B, so an AutoDiffXd version would
    need nested derivatives. A state where |det B| falls below `min_det` raises ValueError
    naming it (A2 fails there)."""

    def __init__(self, function, *, J, K=5.0, a: float = 1.0, min_det: float = 1e-9):
        super().__init__()
        self.g = function if callable(function) else fro_function(function)
        J = getattr(J, "J", J)
        self.J = np.asarray(J, float).reshape(3, 3)
        self.K = np.eye(3) * float(K) if np.isscalar(K) else np.asarray(K, float)
        self.a, self.min_det = float(a), float(min_det)
        self.R_port = self.DeclareVectorInputPort("R", 9)
        self.Omega_port = self.DeclareVectorInputPort("Omega", 3)
        self.reference_port = self.DeclareVectorInputPort("reference", 15)
        self._memo = (None, None)
        for name, size, index in (("torque", 3, 0), ("f", 3, 1), ("attitude_error", 1, 2),
                                  ("lyapunov", 1, 3), ("det_B", 1, 4)):
            self.DeclareVectorOutputPort(name, size, self._calc(index))

    def _calc(self, index):
        def calc(context, output: BasicVector):
            output.SetFromVector(np.atleast_1d(self._evaluate(context)[index]))
        return calc

    def law(self, R, W, R_d, W_d, u_d):
        """(torque, g, det B) at one state (float arrays)."""
        g, A, B = flow_derivatives(self.g, R, R_d, W, W_d, u_d, self.a)
        det = float(np.linalg.det(B))
        if not abs(det) >= self.min_det:
            raise ValueError(f"FROmegaController: dg/dOmega is singular (|det| = {abs(det):.2e})"
                             f" at Lambda = {float(distance(R_d, R)):.4f}: A2 fails here")
        W_dot = np.linalg.solve(B, -self.K @ g - A)
        return self.J @ W_dot + np.cross(W, self.J @ W), g, det

    def check_start(self, R, R_d, Omega=np.zeros(3), Omega_d=np.zeros(3)):
        """ValueError (one line) if the start is where A2 fails (dg/dOmega singular)."""
        self.law(np.asarray(R, float), np.asarray(Omega, float), np.asarray(R_d, float),
                 np.asarray(Omega_d, float), np.zeros(3))

    def _evaluate(self, context):
        R = np.asarray(self.R_port.Eval(context), float).reshape(3, 3)
        W = np.asarray(self.Omega_port.Eval(context), float)
        ref = np.asarray(self.reference_port.Eval(context), float)
        key = (R.tobytes(), W.tobytes(), ref.tobytes())
        if self._memo[0] != key:
            R_d, W_d, u_d = ref[:9].reshape(3, 3), ref[9:12], ref[12:15]
            torque, g, det = self.law(R, W, R_d, W_d, u_d)
            self._memo = (key, (torque, g, distance(R_d, R), 0.5 * float(g @ g), det))
        return self._memo[1]


@dataclass
class A2Report:
    """`check_A2`'s findings for one function: the sampled states, the least |det B| among
    them and where (Lambda, |Omega|), and the fraction below `tol`."""

    function: str
    samples: int
    min_abs_det: float
    at_lambda: float
    at_rate: float
    singular_fraction: float
    at_identity: float


def check_A2(name: str, *, samples: int = 2000, max_angle: float = np.pi * 0.999,
             max_rate: float = 2.0, a: float = 1.0, tol: float = 1e-6, seed: int = 0):
    """A2 sampled: |det dg/dOmega| at `samples` states (R_d = I, R uniform in angle up to
    `max_angle`, Omega and Omega_d uniform in the ball of `max_rate` rad/s) and at the
    identity (I, I, 0, 0); an `A2Report`."""
    from cvdrake.so3 import exp

    g = fro_function(name)
    rng = np.random.default_rng(seed)
    dets, where = [], []
    for _ in range(samples):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = exp(axis * rng.uniform(0.0, max_angle))
        W, W_d = (rng.normal(size=3) * max_rate / 2 for _ in range(2))
        B = flow_derivatives(g, R, np.eye(3), W, W_d, np.zeros(3), a)[2]
        dets.append(abs(float(np.linalg.det(B))))
        where.append((float(distance(np.eye(3), R)), float(np.linalg.norm(W))))
    k = int(np.argmin(dets))
    B0 = flow_derivatives(g, np.eye(3), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), a)[2]
    return A2Report(str(name), samples, float(dets[k]), where[k][0], where[k][1],
                    float(np.mean(np.array(dets) < tol)), abs(float(np.linalg.det(B0))))
