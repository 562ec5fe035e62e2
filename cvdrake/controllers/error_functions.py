"""Error functions of the family F_R (§6.4) and their exact derivatives along the flow.

An `ErrorFunction` wraps a scalar-generic `fn(R, R_d)` returning a skew matrix (or its
vector). Along `R' = R hat(Omega)`, `Omega' = u`, `R_d' = R_d hat(Omega_d)`,
`Omega_d' = u_d` its derivatives are

    f'  = A Omega + B Omega_d
    f'' = A u + B u_d + c(R, R_d, Omega, Omega_d)

with `A = d/dxi f(R exp(hat xi), R_d)`, `B = d/dxi f(R, R_d exp(hat xi))` at xi = 0, and
`c` the second derivative along `s -> (R exp(s hat Omega), R_d exp(s hat Omega_d))`. All are
computed exactly, never from the printed Propositions 6.3.8/6.3.10 (ERRATA 13): A and B u_d
by Drake's AutoDiffXd (numeric inputs), f' and c by second-order forward differentiation
(`cvdrake.scalar.Jet`, which also carries AutoDiffXd coefficients for linearisation).

`EXAMPLES` holds Examples 6.4.2, 6.4.3 and the ten functions listed after them;
`check_error_function` tests P1-P3 numerically and reports where A is invertible.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from cvdrake.scalar import Jet, is_symbolic, value_of
from cvdrake.so3 import exp, hat, log, vee

__all__ = ["ErrorFunction", "FlowDerivatives", "EXAMPLES", "error_function",
           "check_error_function", "ErrorFunctionReport"]


def _as_error_vector(out, name):
    out = np.asarray(out, dtype=object if np.asarray(out).dtype == object else float)
    if out.shape == (3,):
        return out
    if out.shape == (3, 3):
        if out.dtype != object:
            asym = np.abs(out + out.T).max()
            if asym > 1e-9 * max(1.0, np.abs(out).max()):
                raise ValueError(f"error function {name!r} returned a matrix that is not skew "
                                 f"(||f + f^T|| = {asym:.3g})")
        return vee(out)
    raise ValueError(f"error function {name!r} must return a skew 3x3 matrix or a 3-vector, "
                     f"got shape {out.shape}")


@dataclass(frozen=True)
class FlowDerivatives:
    """f (3), f' (3), A (3x3), B u_d (3) and c (3) at one point (see the module doc)."""

    f: np.ndarray
    f_dot: np.ndarray
    A: np.ndarray
    B_ud: np.ndarray
    c: np.ndarray


def _coeffs(values, attr):
    out = [getattr(e, attr) if isinstance(e, Jet) else 0.0 * e for e in values]
    if all(isinstance(e, (float, int, np.floating)) for e in out):
        return np.array(out, dtype=float)
    return np.array(out, dtype=object)


@dataclass(frozen=True)
class ErrorFunction:
    """A candidate member of F_R: `fn(R, R_d)` -> skew matrix or 3-vector (scalar-generic).

    `name` identifies it; `formula` and `domain` are text for reports and docs.
    """

    name: str
    fn: Callable
    formula: str = ""
    domain: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    def __call__(self, R, R_d):
        return _as_error_vector(self.fn(np.asarray(R), np.asarray(R_d)), self.name)

    def _along(self, R, R_d, xi, xi_d):
        """f along s -> (R exp(s hat xi), R_d exp(s hat xi_d)) as Jets in s (None: fixed)."""
        return self(_flow_jets(R, xi), _flow_jets(R_d, xi_d))

    # implements: (6.11) -- exact derivatives, ERRATA 13
    def flow_derivatives(self, R, R_d, Omega, Omega_d, u_d) -> FlowDerivatives:
        """Exact f, f', A, B u_d and c at (R, R_d, Omega, Omega_d, u_d)."""
        zero = 0.0 * Omega[0]
        flow = self._along(R, R_d, Omega, Omega_d)
        f = _coeffs(flow, "v")
        f_dot = _coeffs(flow, "d1")
        c = _coeffs(flow, "d2")
        if f.dtype == float:
            # numeric inputs: A and B u_d in one AutoDiffXd pass (4 directions)
            # to first order R exp(hat xi) = R (I + hat xi): value R, derivative R hat(e_i)
            xi = InitializeAutoDiff(np.zeros(4)).reshape(4)
            grad = ExtractGradient(self(R @ (np.eye(3) + hat(xi[0:3])),
                                        R_d @ (np.eye(3) + hat(np.array([xi[3] * w
                                                                         for w in u_d])))))
            return FlowDerivatives(f, f_dot, grad[:, 0:3], grad[:, 3], c)
        cols = []
        for i in range(3):
            e = np.array([zero, zero, zero])
            e[i] = 1.0 + zero
            cols.append(_coeffs(self._along(R, R_d, e, None), "d1"))
        A = np.column_stack(cols)
        if is_symbolic(u_d) or np.any(np.asarray(value_of(u_d)) != 0):
            B_ud = _coeffs(self._along(R, R_d, None, u_d), "d1")
        else:
            B_ud = np.array([zero, zero, zero])
        return FlowDerivatives(f, f_dot, A, B_ud, c)


def _flow_jets(R, xi):
    """R exp(s hat xi) as a 3x3 array of Jets in s: value R, R hat xi, R hat xi^2 (exact
    to second order, which is all a Jet carries)."""
    if xi is None:
        return R
    W = hat(xi)
    R1 = R @ W
    R2 = R1 @ W
    return np.array([[Jet(R[i, j], R1[i, j], R2[i, j]) for j in range(3)] for i in range(3)],
                    dtype=object)


def _skew(M):
    return M - M.T


_EX = [
    ErrorFunction("6.4.2", lambda R, Rd: log(Rd.T @ R), "log(R_d^T R)", "trace(R_d^T R) != -1"),
    ErrorFunction("6.4.3", lambda R, Rd: _skew(Rd.T @ R), "R_d^T R - R^T R_d",
                  "Lambda(R, R_d) < 2"),
    ErrorFunction("1", lambda R, Rd: 2.0 * _skew(Rd.T @ R), "a (R_d^T R - R^T R_d), a = 2",
                  "Lambda < 2"),
    ErrorFunction("2", lambda R, Rd: _skew(R.T @ Rd), "R^T R_d - R_d^T R", "Lambda < 2"),
    ErrorFunction("3", lambda R, Rd: _skew(R @ Rd.T), "R R_d^T - R_d R^T", "Lambda < 2"),
    ErrorFunction("4", lambda R, Rd: _skew(Rd @ R.T), "R_d R^T - R R_d^T", "Lambda < 2"),
    ErrorFunction("5", lambda R, Rd: log(Rd.T @ R), "log(R_d^T R)", "trace(R_d^T R) != -1"),
    ErrorFunction("6", lambda R, Rd: -2.0 * log(R.T @ Rd), "a log(R^T R_d), a = -2",
                  "trace != -1"),
    ErrorFunction("7", lambda R, Rd: log(R @ Rd.T), "log(R R_d^T)", "trace != -1"),
    ErrorFunction("8", lambda R, Rd: log(Rd @ R.T), "log(R_d R^T)", "trace != -1"),
    ErrorFunction("9", lambda R, Rd: log(R) - log(Rd), "log(R) - log(R_d)",
                  "R, R_d away from rotations by pi"),
    ErrorFunction("10", lambda R, Rd: (3.0 - (R.T @ Rd).trace()) * _skew(Rd.T @ R),
                  "trace(I - R^T R_d)(R_d^T R - R^T R_d)", "(fails P3 at R = R_d)"),
]
EXAMPLES = {e.name: e for e in _EX}


def error_function(name_or_fn, name: str | None = None) -> ErrorFunction:
    """An example by name (`EXAMPLES`), an ErrorFunction, or a user function fn(R, R_d)."""
    if isinstance(name_or_fn, ErrorFunction):
        return name_or_fn
    if isinstance(name_or_fn, str):
        try:
            return EXAMPLES[name_or_fn]
        except KeyError:
            raise ValueError(f"unknown error function {name_or_fn!r}; examples: "
                             f"{', '.join(EXAMPLES)}") from None
    if callable(name_or_fn):
        return ErrorFunction(name or getattr(name_or_fn, "__name__", "user"), name_or_fn,
                             "user-defined")
    raise ValueError("error function must be an example name, an ErrorFunction or a callable")


@dataclass(frozen=True)
class ErrorFunctionReport:
    """Numerical check of P1-P3 for one error function.

    `p1`: derivatives finite and continuous on the samples; `p2`: f = 0 exactly at R = R_d
    and nowhere else among the samples inside the invertibility region; `p3`: A(R_d, R_d)
    non-singular. `invertible_angle` [rad] / `invertible_lambda`: A is invertible for every
    sampled relative rotation below them (pi / 2 sqrt 2 when never singular); `min_det_at`
    lists the angles where |det A| dips to zero; `notes` explains failures.
    """

    name: str
    p1: bool
    p2: bool
    p3: bool
    invertible_angle: float
    invertible_lambda: float
    singular_angles: tuple
    notes: tuple

    @property
    def member(self) -> bool:
        """Whether the function passed all three checks (P1-P3), i.e. belongs to the family
        F_R."""
        return self.p1 and self.p2 and self.p3


def check_error_function(ef, *, samples: int = 40, angles: int = 181, seed: int = 0,
                         det_tol: float = 1e-6) -> ErrorFunctionReport:
    """Check P1-P3 of `ef` on `samples` random (R_d, axis) pairs over `angles` relative
    rotation angles in [0, pi] (a sampled neighbourhood of R = R_d of every size)."""
    ef = error_function(ef)
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.0, np.pi, angles)
    notes = []
    p1 = p2 = p3 = True
    first_singular = np.pi
    singular = set()
    for _ in range(samples):
        R_d = exp(rng.normal(size=3) * rng.uniform(0, 3) / np.sqrt(3))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        Omega, Omega_d = rng.normal(size=3), rng.normal(size=3)
        det0 = None
        for k, theta in enumerate(grid):
            R = R_d @ exp(theta * axis)
            d = ef.flow_derivatives(R, R_d, Omega, Omega_d, np.zeros(3))
            A = np.asarray(d.A, dtype=float)
            if not (np.all(np.isfinite(A)) and np.all(np.isfinite(np.asarray(d.c, float)))):
                if theta < np.pi - 1e-9:
                    p1 = False
                    notes.append(f"non-finite derivative at angle {theta:.4g}")
                continue
            detA = np.linalg.det(A)
            if k == 0:
                det0 = detA
                f0 = np.asarray(d.f, dtype=float)
                if np.abs(f0).max() > 1e-12:
                    p2 = False
                    notes.append(f"f(R_d, R_d) = {f0} is not 0")
                if abs(detA) < det_tol:
                    p3 = False
                    notes.append(f"A(R_d, R_d) is singular (det {detA:.3g}): P3 fails")
                continue
            if det0 is not None and abs(det0) >= det_tol and (
                    abs(detA) < det_tol * abs(det0) or np.sign(detA) != np.sign(det0)):
                first_singular = min(first_singular, theta)
                singular.add(round(float(theta), 3))
            if theta < first_singular and np.linalg.norm(np.asarray(d.f, float)) < 1e-12:
                p2 = False
                notes.append(f"f vanishes at angle {theta:.4g} with R != R_d")
        # continuity of the derivatives (P1) at a generic interior point: compare the exact
        # second derivative with a central difference of the exact first derivative
        theta = 0.37 * min(first_singular, np.pi)
        R = R_d @ exp(theta * axis)
        h = 1e-6
        fd = [np.asarray(ef.flow_derivatives(R @ exp(sg * h * Omega), R_d @ exp(sg * h * Omega_d),
                                             Omega, Omega_d, np.zeros(3)).f_dot, float)
              for sg in (1.0, -1.0)]
        c = np.asarray(ef.flow_derivatives(R, R_d, Omega, Omega_d, np.zeros(3)).c, float)
        if np.abs(c - (fd[0] - fd[1]) / (2 * h)).max() > 1e-5 * max(1.0, np.abs(c).max()):
            p1 = False
            notes.append("second derivative does not match the derivative of the first")
    lam = 2.0 * np.sqrt(1.0 - np.cos(first_singular))
    if first_singular >= np.pi:
        notes.append("A invertible for every relative rotation below pi")
    else:
        notes.append(f"A invertible for relative rotations below {np.degrees(first_singular):.1f}"
                     f" deg (Lambda < {lam:.4f})")
    return ErrorFunctionReport(ef.name, p1, p2, p3, float(first_singular), float(lam),
                               tuple(sorted(singular)), tuple(dict.fromkeys(notes)))
