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

with A and B from four forward passes of `Jet`s (time along the flow, then each direction
of Omega), for any scalar type: float, AutoDiffXd and Expression (its symbolic form, which
the fast engine compiles). On g = 0 the attitude obeys a first-order system (`reduced_rates`):
Omega = Omega(R, R_d, Omega_d) solved from g = 0, e.g. for (2) Omega = E^T Omega_d - log E:
the body rate of E is then -log E, so d/dt log E = -log E exactly and log E decays as e^-t
for any reference.

`check_A2(name)` samples the neighbourhood and reports where det B vanishes: (5) fails A2
at the identity itself (B = trace(I - R^T R_d) I = 0 at R = R_d).
"""

from __future__ import annotations

from dataclasses import dataclass

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import inv
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.attitude import closed_loop_jets
from cvdrake.controllers.laws import AttitudeController, AttitudeLaw, register_law
from cvdrake.declarations import Key
from cvdrake.scalar import Jet, is_symbolic, value_of
from cvdrake.so3 import distance, hat, log, vee

__all__ = ["FRO_EXAMPLES", "fro_function", "FROmegaController", "FROmegaController_",
           "check_A2", "A2Report", "flow_derivatives", "FRO_PARAMETERS"]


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


def _jets(X, dX):
    """The Jets X + dX s (entry by entry, second derivative 0) of an array and its rate."""
    X, dX = np.asarray(X, dtype=object), np.asarray(dX, dtype=object)
    out = np.empty(X.shape, dtype=object)
    for index in np.ndindex(X.shape):
        out[index] = Jet(X[index], dX[index], 0.0 * dX[index])
    return out


def flow_derivatives(g, R, R_d, W, W_d, u_d, a=1.0):
    """(g, A, B) at one state of any scalar type: g, its rate A along the flow with
    Omega' = 0, and B = dg/dOmega (3 x 3), from four passes of Jets (module doc)."""
    R, R_d = np.asarray(R), np.asarray(R_d)
    W, W_d, u_d = np.asarray(W), np.asarray(W_d), np.asarray(u_d)
    z33, z3 = 0.0 * R, 0.0 * W
    flow = g(_jets(R, R @ hat(W)), _jets(R_d, R_d @ hat(W_d)), _jets(W, z3), _jets(W_d, u_d),
             a)
    value = np.array([e.v for e in flow])
    A = np.array([e.d1 for e in flow])
    B = np.empty((3, 3), dtype=value.dtype)
    for k in range(3):
        turned = g(_jets(R, z33), _jets(R_d, z33), _jets(W, z3 + np.eye(3)[k]), _jets(W_d, z3),
                   a)
        B[:, k] = [e.d1 for e in turned]
    return value, A, B


def _det3(B):
    return (B[0, 0] * (B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1])
            - B[0, 1] * (B[1, 0] * B[2, 2] - B[1, 2] * B[2, 0])
            + B[0, 2] * (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0]))


@TemplateSystem.define("FROmegaController_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def FROmegaController_(T):
    class Impl(LeafSystem_[T], AttitudeController):
        """The relative-degree-one controller of a function of F_{R,Omega} (module doc): the
        torque that makes g' = -K g; an `AttitudeController` (ports
        `cvdrake.controllers.laws`; its ``f`` is g, ``f_dot`` g' along the closed loop,
        ``lyapunov`` |g|^2 / 2, and it adds ``det_B`` (1)). Arguments: `function` ("1".."5"
        or g(R, R_d, W, W_d, a)), `J` (3 x 3 or RigidBodyParams), `K` [1/s] (a number or
        3 x 3), `a` (of example 4). A float state where |det B| falls below `min_det`
        raises ValueError naming it (A2 fails there); the symbolic form shows det B
        (``det_B``) for an engine to check (`SHOWN_OUTPUTS`)."""

        NUMBERS = ("J", "K", "a")
        SHOWN_OUTPUTS = ("f", "det_B")
        EXTRA_OUTPUTS = (("det_B", 1),)

        def _construct(self, function="2", *, J, K=5.0, a: float = 1.0, min_det: float = 1e-9,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.function = function
            self.g = function if callable(function) else fro_function(function)
            self.K = np.eye(3) * float(K) if np.isscalar(K) else \
                np.asarray(K, float).reshape(3, 3)
            self.a, self.min_det = float(a), float(min_det)
            self.declare_attitude_ports(J)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.function, J=other.J, K=other.K, a=other.a,
                            min_det=other.min_det, converter=converter)

        def law(self, R, W, R_d, W_d, u_d):
            """(Omega' [rad/s^2], |g|^2 / 2, g, g', det B) at one state (any scalar type; a
            float one where A2 fails raises ValueError)."""
            g, A, B = flow_derivatives(self.g, R, R_d, W, W_d, u_d, self.a)
            det = _det3(B)
            if not is_symbolic(det) and not abs(value_of(det)) >= self.min_det:
                raise ValueError(f"FROmegaController: dg/dOmega is singular (|det| = "
                                 f"{abs(value_of(det)):.2e}) at Lambda = "
                                 f"{float(value_of(distance(R_d, R))):.4f}: A2 fails here")
            W_dot = inv(B) @ (-self.K @ g - A)
            return W_dot, 0.5 * (g @ g), g, A + B @ W_dot, det

        def input_matrix(self, R, R_d):
            """B = dg/dOmega at (R, R_d) at rest (Omega = Omega_d = 0): A2 asks it
            invertible."""
            z = np.zeros(3)
            return np.asarray(flow_derivatives(self.g, R, R_d, z, z, z, self.a)[2], float)

        def error_vector(self, R, R_d, Omega=None, Omega_d=None):
            """g(R, R_d, Omega, Omega_d) (rates 0 where not given; scalar-generic)."""
            z = np.zeros(3)
            return np.asarray(self.g(R, R_d, z if Omega is None else Omega,
                                     z if Omega_d is None else Omega_d, self.a))

        def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
            """(V, dV/dt) of V = |g|^2 / 2 at one state, exactly along the closed loop: g
            evaluated on time jets of the loop under the law's own Omega' (float inputs)."""
            u = self.law(R, Omega, R_d, Omega_d, u_d)[0]
            Rj, Rdj, Wj, Wdj = closed_loop_jets(R, Omega, R_d, Omega_d, u_d, u)
            g = self.g(Rj, Rdj, Wj, Wdj, self.a)
            gv = np.array([e.v for e in g])
            g1 = np.array([e.d1 for e in g])
            return float(0.5 * gv @ gv), float(gv @ g1)

        def check_start(self, R, R_d, Omega=None, Omega_d=None, min_det=None):
            """ValueError (one line) if the start is where A2 fails (dg/dOmega singular)."""
            z = np.zeros(3)
            self.law(np.asarray(R, float), np.asarray(z if Omega is None else Omega, float),
                     np.asarray(R_d, float), np.asarray(z if Omega_d is None else Omega_d,
                                                        float), z)

    return Impl


FROmegaController = FROmegaController_[None]

FRO_PARAMETERS = {
    "function": Key("", "the example of F_R,Omega (§8.2.1, 1 to 5) whose g = vee(f) the law "
                        "drives to 0 by g' = -K g", choices=tuple(FRO_EXAMPLES), default="2"),
    "K": Key("1/s", "the rate of g' = -K g (a number, a diagonal or a 3 x 3 matrix)",
             range=(1e-6, 1e4), matrix=3, default=5.0),
    "a": Key("", "the constant a of example 4", range=(-1e3, 1e3), default=1.0),
}
"""The parameter table of the registered law "fro"."""

register_law(AttitudeLaw(
    "fro", summary="beyond the thesis (§8.2.1): g' = -K g for a function of F_R,Omega",
    parameters=FRO_PARAMETERS,
    build=lambda *, J, function, K, a: FROmegaController(function, J=J, K=K, a=a)))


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
