"""Paths: the one path concept of the project, `Path` — a regular curve of Definition 4.2.1
(plane or space) with its parameterisation `sigma`, implicit form `s`, closest point, arc
length, and the virtual outputs as formulas for the transverse feedback linearisation
engine (`cvdrake.tfl`).

The planar paths of the thesis (`Path.circle`, `Path.line`, `Path.sinusoid`) also carry the
closed forms the §7.2 outer loop evaluates on every scalar type (float, AutoDiffXd, Jet):
`Path.functions(x, y)` gives a transversal function alpha1 (zero exactly on the path, unit
gradient on it for the circle and the line) and a tangential function alpha2 (the position
along it), each with its gradient and Hessian:

* circle of radius r about c: alpha1 = (|p - c|^2 - r^2) / (2 r), alpha2 = r atan2 (the arc
  length; singular at the centre, where the gradients are dependent);
* line through p0 along d: alpha1 = n.(p - p0) (n = d turned by +pi/2), alpha2 = d.(p - p0);
* sinusoid y = a cos(b x): alpha1 = y - a cos(b x), alpha2 = x.

`make_path(kind, ...)` builds one of them from plain numbers (the config tables of the
scenarios), refusing unknown kinds with the list of known ones (`PATH_KINDS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.symbolic import Expression, Jacobian, Variable, if_then_else

from cvdrake.compiled import compile_batch, compile_expressions
from cvdrake.kernels import glue_sources
from cvdrake.scalar import Jet, atan2, cos, is_symbolic, sin, sqrt, value_of

__all__ = ["Path", "PathCoordinate", "TangentialOutput", "CoordinateKernel", "make_path",
           "PATH_KINDS", "SPLINE_COEFFICIENTS"]


@dataclass(frozen=True)
class PathCoordinate:
    """A coordinate z(y) of the output space known numerically and by its differential:
    `value(y, known)` [known: values of the coordinates listed before it], and `gradient(y)`,
    the formulas dz/dy_k in the symbols `y` and the `symbol`s of the coordinates."""

    symbol: Variable
    value: Callable
    gradient: Callable


@dataclass(frozen=True)
class CoordinateKernel:
    """How a numba kernel computes path coordinates without Python: `functions` ((name,
    formulas, variables) for `cvdrake.kernels.kernel_module`), `glue` (sources) and
    `constants` (structure: sizes, whether the curve is closed) defining
    `path_coordinates(y, data)` -> the coordinates' values at the float point y, the
    numbers `PathCoordinate.value` gives; `data`: the float vector it reads (the path's
    numbers, its grid and arc-length table, its grid's points and domain), an input of
    the kernel, so another path of the same kind compiles nothing."""

    functions: tuple
    glue: tuple
    constants: dict
    data: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class TangentialOutput:
    """The tangential function as a formula `expr` in y and the `coordinates`' symbols;
    `kernel`: a CoordinateKernel for the coordinates, where the path has one."""

    expr: object
    coordinates: tuple = ()
    kernel: CoordinateKernel | None = None


def newton_step(c, y, dim):
    """The Newton step on <sigma - y, sigma'> = 0 from c = (sigma, sigma', sigma'') stacked
    (3 dim entries, or rows of them for a row of points y): <sigma - y, sigma'> over
    |sigma'|^2 + <sigma - y, sigma''>, or over |sigma'|^2 alone where that is not
    positive. Every closest-point search of a path takes its steps here."""
    g = curvature = speed2 = 0.0
    for k in range(dim):
        r = c[k] - y[k]
        g = g + r * c[dim + k]
        speed2 = speed2 + c[dim + k] * c[dim + k]
        curvature = curvature + r * c[2 * dim + k]
    dg = speed2 + curvature
    return g / (dg * (dg > 0) + speed2 * (dg <= 0))


def arclength_at(lam, data):
    """Kernel glue: `Path.arclength` (the table, then the Gauss-Legendre rule) on the path's
    data (`CoordinateKernel.data`)."""
    grid = data[PATH_NQ:PATH_NQ + PATH_NG]
    k = min(max(int(np.searchsorted(grid, lam)) - 1, 0), PATH_NG - 2)
    ab = np.empty(2 + PATH_NQ)
    ab[0] = grid[k]
    ab[1] = lam
    ab[2:] = data[:PATH_NQ]
    return data[PATH_NQ + PATH_NG + k] + path_segment(ab)[0]


def arclength_at_parameter(y, data):
    """Kernel glue: the arc length at the parameter map's value."""
    z = np.empty(PATH_DIM + PATH_NQ)
    z[:PATH_DIM] = y
    z[PATH_DIM:] = data[:PATH_NQ]
    out = np.empty(1)
    out[0] = arclength_at(path_parameter(z)[0], data)
    return out


def closest_point_coordinates(y, data):
    """Kernel glue: (varpi(y), the arc length there), as `Path.closest_parameter` finds it
    (the nearest grid point, then Newton on <sigma - y, sigma'> = 0)."""
    at = PATH_NQ + 2 * PATH_NG  # the grid's points, then the domain (lo, hi)
    best, nearest = 0, np.inf
    for i in range(PATH_NG):
        d = 0.0
        for k in range(PATH_DIM):
            e = data[at + i * PATH_DIM + k] - y[k]
            d += e * e
        if d < nearest:
            best, nearest = i, d
    lam = data[PATH_NQ + best]
    z = np.empty(1 + PATH_NQ)
    z[1:] = data[:PATH_NQ]
    for _ in range(30):
        z[0] = lam
        step = newton_step(path_curve(z), y, PATH_DIM)
        lam -= step
        if abs(step) < 1e-13:
            break
    if PATH_CLOSED:
        lo, hi = data[at + PATH_NG * PATH_DIM], data[at + PATH_NG * PATH_DIM + 1]
        lam = lo + (lam - lo) % (hi - lo)
    out = np.empty(2)
    out[0] = lam
    out[1] = arclength_at(lam, data)
    return out


_GLUE_PARAMETER = glue_sources([arclength_at, arclength_at_parameter]) + (
    "def path_coordinates(y, data):\n    return arclength_at_parameter(y, data)\n",)
_GLUE_CLOSEST = glue_sources([newton_step, arclength_at, closest_point_coordinates]) + (
    "def path_coordinates(y, data):\n    return closest_point_coordinates(y, data)\n",)
_GRID_POINTS = 401  # the grid of the closest-point search and of the arc-length table


class Path:
    """A regular curve `sigma: D -> R^n` (n = 2 or 3) with an implicit form `s: R^n ->
    R^(n-1)`, `s(sigma(lambda)) = 0` with 0 a regular value (Definition 4.2.1), and a
    tangential function: the arc length at the closest point (varpi of (4.15), followed by
    the arc length), or a closed form of it.

    Arguments: `sigma(lam)` and `s(y)`, written with `cvdrake.scalar`/`pydrake.math`
    functions so they accept symbolic input; `domain` (lo, hi) of lambda [for a closed
    curve one period, else the stretch that is checked and searched]; `closed`;
    `tangential(y)` (optional closed form of the arc length at the closest point);
    `parameter(y)` (optional closed form of a parameter map near the curve, e.g. y1 for a
    graph over y1: then the tangential function is the arc length at that parameter, which
    agrees with the closest point's on the curve and keeps the formulas small); `name`;
    `numbers` (optional: the path's numbers, a float vector; then `sigma`, `s`,
    `tangential` and `parameter` take them as a second argument, and the formulas for
    the engine may keep them as variables, `number_variables`, whose values a kernel takes
    as data); `planar` (optional closed forms of the §7.2 outer loop, see `functions`: their
    factory `make(numbers)` -> fn(x, y) over the path's `numbers`; the thesis' planar paths
    have them); `kind` (what the path is: "circle", "line", "sinusoid" or "curve");
    `distance(y)` (optional closed form of the distance for a float point y, signed by s_1
    for a planar path).
    Construction checks regularity, `s o sigma = 0` and rank(ds) = n - 1 on 200 points of
    the domain and refuses the path with a one-line reason otherwise.
    """

    def __init__(self, sigma, s, *, domain, closed=False, tangential=None, parameter=None,
                 name="path", numbers=None, planar=None, kind="curve", distance=None):
        lo, hi = (float(d) for d in domain)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f"{name}: domain must be a finite interval (lo < hi), got {domain}")
        self.name, self.domain, self.closed = name, (lo, hi), bool(closed)
        self.kind = str(kind)
        self._track = None  # compiled on the first `distance_check`
        self._batch = None  # compiled on the first `distances`
        if numbers is None:  # the functions of one argument: a path without numbers
            numbers = ()
            sigma, s, tangential, parameter = (
                None if fn is None else (lambda arg, q, fn=fn: fn(arg))
                for fn in (sigma, s, tangential, parameter))
        self.numbers = np.asarray(numbers, float).reshape(-1)
        self.number_variables = np.array([Variable(f"path{k + 1}")
                                          for k in range(self.numbers.size)], dtype=object)
        self._sigma_of, self._s_of = sigma, s
        self._tangential_of, self._parameter_of = tangential, parameter
        self._planar_of = planar
        self._planar = None if planar is None else planar(self.numbers)
        self._distance_fn = distance
        lam = Variable("lambda")
        sig = np.array([_expr(e) for e in np.atleast_1d(sigma(lam, self.numbers))])
        self.dim = len(sig)
        if self.dim not in (2, 3):
            raise ValueError(f"{name}: sigma must map into R^2 or R^3, got {self.dim} entries")
        y = np.array([Variable(f"y{k + 1}") for k in range(self.dim)])
        s_expr = np.array([_expr(e) for e in np.atleast_1d(s(y, self.numbers))])
        if len(s_expr) != self.dim - 1:
            raise ValueError(f"{name}: s must have {self.dim - 1} entries for a curve in "
                             f"R^{self.dim}, got {len(s_expr)}")
        self._lam, self._sig, self._y = lam, sig, y
        d1 = np.array([e.Differentiate(lam) for e in sig])
        d2 = np.array([e.Differentiate(lam) for e in d1])
        self._d1, self._d2 = d1, d2
        self._curve = compile_expressions(np.vstack([sig, d1, d2]), [lam], name="curve")
        self._s = compile_expressions(s_expr, list(y), name="s")
        self._s_expr = s_expr
        self._ds = compile_expressions(Jacobian(s_expr, y), list(y), name="ds")
        # the curve with its numbers as variables: the kernel forms' formulas
        q = list(self.number_variables)
        sig_q = self._curve_of(lam, self.number_variables)
        d1_q = np.array([e.Differentiate(lam) for e in sig_q])
        self._curve_formula = (np.concatenate([sig_q, d1_q, np.array(
            [e.Differentiate(lam) for e in d1_q])]), [lam, *q])
        # the 16-point Gauss-Legendre rule of the arc length over [a, b] as one formula
        a, b = Variable("a"), Variable("b")
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        speed = sqrt(d1_q @ d1_q)
        self._segment_formula = (np.array([half * sum(
            float(w) * speed.Substitute({lam: mid + half * float(node)})
            for node, w in zip(_GL_NODES, _GL_WEIGHTS))]), [a, b, *q])
        self._gauss = compile_expressions(*self._segment_formula, name="segment")
        self._grid = np.linspace(*self.domain, _GRID_POINTS)
        self._grid_pts = np.array([self._curve([g])[0] for g in self._grid])
        self._grid_arc = np.concatenate([[0.0], np.cumsum(
            [self._segment(a, b) for a, b in zip(self._grid[:-1], self._grid[1:])])])
        self._check()

    def _curve_of(self, lam, numbers):
        """sigma(lam) as formulas, with `numbers` (floats or variables) for the path's."""
        return np.array([_expr(e) for e in np.atleast_1d(self._sigma_of(lam, numbers))])

    # numeric functions ------------------------------------------------------------------
    def sigma(self, lam):
        """sigma(lam), sigma'(lam), sigma''(lam) (3, n) at one parameter value."""
        return self._curve([lam])

    def s(self, y):
        """The implicit form (n - 1,) at a point y."""
        return self._s(y)

    def arclength(self, lam):
        """Arc length [m] from the start of the domain to `lam` (negative before it): a
        table on 400 intervals plus a 16-point Gauss-Legendre rule on the rest."""
        lo, hi = self.domain
        k = int(np.clip(np.searchsorted(self._grid, lam) - 1, 0, len(self._grid) - 2))
        return float(self._grid_arc[k] + self._segment(self._grid[k], lam))

    def _segment(self, a, b):
        return float(self._gauss([a, b, *self.numbers])[0])

    # implements: (4.15) -- varpi
    def closest_parameter(self, y):
        """varpi(y) of (4.15): the parameter of the closest point of the curve (the nearest
        of 401 points of the domain, then Newton on <sigma - y, sigma'> = 0)."""
        y = np.asarray(y, float)
        lam = float(self._grid[np.argmin(np.sum((self._grid_pts - y) ** 2, axis=1))])
        lam = self._newton(y.tolist(), lam, 30)
        if self.closed:
            lo, hi = self.domain
            lam = lo + (lam - lo) % (hi - lo)
        return lam

    def _newton(self, point, lam, iterations):
        """`lam` after at most `iterations` Newton steps on <sigma - point, sigma'> = 0
        (fewer once a step is below 1e-13)."""
        n = self.dim
        for _ in range(iterations):  # on floats, summed in the order the kernel form sums
            step = newton_step(self._curve([lam]).ravel().tolist(), point, n)
            lam -= step
            if abs(step) < 1e-13:
                break
        return lam

    def distances(self, points) -> np.ndarray:
        """`distance` of each row of `points` (N, n) [m] in one pass: the nearest of the
        401 grid points, then the same Newton steps for all rows at once (numpy's
        functions, so a last digit can differ from `distance`'s). For scoring a run."""
        points = np.asarray(points, float).reshape(-1, self.dim)
        if self._distance_fn is not None:
            return np.array([float(self._distance_fn(y)) for y in points])
        if self._batch is None:
            self._batch = (compile_batch(np.vstack([self._sig, self._d1, self._d2]),
                                         [self._lam], name="curves"),
                           compile_batch(self._s_expr, list(self._y), name="s_rows"))
        curves, s_rows = self._batch
        lam = np.empty(len(points))
        for start in range(0, len(points), 512):  # (512, 401, n) at a time
            chunk = points[start:start + 512]
            near = np.sum((self._grid_pts[None, :, :] - chunk[:, None, :]) ** 2, axis=2)
            lam[start:start + 512] = self._grid[np.argmin(near, axis=1)]
        n, active = self.dim, np.arange(len(points))
        for _ in range(30):  # `newton_step` on the rows still moving
            if not active.size:
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                step = newton_step(curves(lam[active][None, :]), points[active].T, n)
            lam[active] -= step
            active = active[~(np.abs(step) < 1e-13)]
        if self.closed:
            lo, hi = self.domain
            lam = lo + (lam - lo) % (hi - lo)
        d = np.sqrt(np.sum((points.T - curves(lam[None, :])[:n]) ** 2, axis=0))
        if self.dim == 3:
            return d
        return np.where(s_rows(points.T)[0] >= 0, d, -d)

    def distance_check(self, limit: float):
        """fn(y) -> float for a divergence bound of `limit` [m] on |distance(y)|: the
        distance itself where it exceeds `limit`; below it, the distance to the curve's
        point one Gauss-Newton step on from the one the last call found, an upper bound
        that needs no search. The verdict (above `limit` or not) is the distance's, at one
        evaluation of a generated formula per call while the body stays near the curve.
        One per run: it keeps the last parameter."""
        if self._distance_fn is not None:
            return lambda y: abs(self.distance(y))
        if self._track is None:
            # (lambda', |y - sigma(lambda')|) with lambda' = lambda - <sigma - y, sigma'> /
            # |sigma'|^2: any lambda' gives a point of the curve, so an upper bound
            y = np.array([Variable(f"y{k + 1}") for k in range(self.dim)])
            gap = self._sig - y
            step = self._lam - (gap @ self._d1) / (self._d1 @ self._d1)
            moved = np.array([e.Substitute({self._lam: step}) for e in gap])
            self._track = compile_expressions(np.array([step, sqrt(moved @ moved)]),
                                              [self._lam, *y], name="track")
        track, last = self._track, [None]

        def check(y):
            y = np.asarray(y, float)
            if last[0] is not None:
                lam, upper = track(np.concatenate([[last[0]], y]))
                if upper <= limit:
                    last[0] = float(lam)
                    return float(upper)
            last[0] = self.closest_parameter(y)  # `distance` without the sign
            return float(np.linalg.norm(y - self._curve([last[0]])[0]))
        return check

    def distance(self, y):
        """Distance [m] from y to the curve, signed by s_1 in the plane (the closed form
        where the path has one)."""
        if self._distance_fn is not None:
            return float(self._distance_fn(np.asarray(y, float)))
        y = np.asarray(y, float)
        d = float(np.linalg.norm(y - self._curve([self.closest_parameter(y)])[0]))
        return d if self.dim == 3 or self.s(y)[0] >= 0 else -d

    # closed forms for the outer loop of §7.2 ---------------------------------------------------
    @property
    def has_closed_forms(self) -> bool:
        """Whether `functions` is available (planar paths built by circle, line, sinusoid)."""
        return self._planar is not None

    def functions(self, x, y, numbers=None):
        """(alpha1, grad1, hess1, alpha2, grad2, hess2) at (x, y) (module doc), scalar-generic;
        grads (2,), hessians (2, 2) as nested tuples; with `numbers` (any scalar type) in
        place of the path's `numbers` (the circle's radius and centre, the line's point,
        unit direction and domain start, the sinusoid's amplitude, wavenumber and centre).
        ValueError for a path without them."""
        if self._planar is None:
            raise ValueError(f"{self.name}: no closed-form transversal and tangential functions "
                             "(build the path with Path.circle, Path.line or Path.sinusoid)")
        if numbers is None:
            return self._planar(x, y)
        return self._planar_of(numbers)(x, y)

    def tangent_gain(self, x, y, numbers=None):
        """grad(alpha2) . t at (x, y), t the unit tangent (grad alpha1 turned by -pi/2) with
        the sign that makes alpha2 grow: the rate of alpha2 per metre travelled (`numbers`
        as in `functions`)."""
        _, g1, _, _, g2, _ = self.functions(x, y, numbers)
        n = sqrt(g1[0] * g1[0] + g1[1] * g1[1])
        t = (g1[1] / n, -g1[0] / n)
        dot = g2[0] * t[0] + g2[1] * t[1]
        if is_symbolic(dot):
            value = dot.v if isinstance(dot, Jet) else dot
            return dot * if_then_else(value >= 0, 1.0, -1.0)
        return dot if value_of(dot) >= 0 else -dot

    def check_point(self, x: float, y: float, name: str = "position"):
        """ValueError where the decoupling matrix [grad alpha1; grad alpha2] of the closed
        forms is singular (for the circle: its centre)."""
        _, g1, _, _, g2, _ = self.functions(float(x), float(y))
        det = g1[0] * g2[1] - g1[1] * g2[0]
        if not np.isfinite(det) or abs(det) < 1e-9:
            raise ValueError(f"{self.name}: the gradients of alpha1 and alpha2 are dependent at "
                             f"{name} ({x:.4g}, {y:.4g}): the decoupling matrix (7.19) is "
                             "singular there")

    def points(self, count=600):
        """`count` points of the curve over its domain (count, n), e.g. for a figure."""
        return np.array([self.sigma(lam)[0] for lam in np.linspace(*self.domain, count)])

    # formulas for the engine ----------------------------------------------------------------
    def transversal_outputs(self, y, numbers=None):
        """s(y) for symbolic y: the transversal virtual outputs alpha = s o h; with
        `numbers` (e.g. `number_variables`) in place of the path's."""
        numbers = self.numbers if numbers is None else numbers
        return np.array([_expr(e) for e in np.atleast_1d(self._s_of(np.asarray(y), numbers))])

    def tangential_output(self, y, numbers=None) -> TangentialOutput:
        """The arc length at the closest point for symbolic y: the closed form if the path
        has one, else through the coordinates lambda = varpi(y) (gradient
        sigma'^T / (|sigma'|^2 - <y - sigma, sigma''>), by differentiating
        <sigma(lambda) - y, sigma'(lambda)> = 0) and S = arclength(lambda); with `numbers`
        (e.g. `number_variables`) in place of the path's in the formulas. The coordinates'
        kernel form takes the path's numbers as data either way."""
        y = np.asarray(y)
        numbers = self.numbers if numbers is None else numbers
        if self._tangential_of is not None:
            return TangentialOutput(_expr(self._tangential_of(y, numbers)))
        q = self.number_variables
        if self._parameter_of is not None:
            arc = Variable("arclength")
            lam_y = _expr(self._parameter_of(self._y, numbers))  # in the path's own y1..yn
            lam_fn = compile_expressions([_expr(self._parameter_of(self._y, self.numbers))],
                                         list(self._y), name="parameter")
            speed = sqrt(sum(e.Differentiate(self._lam) ** 2
                             for e in self._curve_of(self._lam, numbers)))
            own = [speed.Substitute({self._lam: lam_y}) * lam_y.Differentiate(v)
                   for v in self._y]

            def darc(yy):
                sub = {v: _expr(e) for v, e in zip(self._y, yy)}
                return np.array([g.Substitute(sub) for g in own])

            kernel = CoordinateKernel(
                (("path_parameter", np.array([_expr(self._parameter_of(self._y, q))]),
                  [*self._y, *q]), ("path_segment", *self._segment_formula)),
                _GLUE_PARAMETER, self._kernel_constants(),
                np.concatenate([self.numbers, self._grid, self._grid_arc]))
            return TangentialOutput(arc, (PathCoordinate(
                arc, lambda yv, known: self.arclength(float(lam_fn(yv)[0])), darc),), kernel)
        lam, arc = Variable("varpi"), Variable("arclength")
        sig = self._curve_of(lam, numbers)
        d1 = np.array([e.Differentiate(lam) for e in sig])
        d2 = np.array([e.Differentiate(lam) for e in d1])

        def dlam(yy):
            r = np.asarray(yy) - sig
            return d1 / (d1 @ d1 - r @ d2)

        def darc(yy):
            return sqrt(d1 @ d1) * dlam(yy)

        kernel = CoordinateKernel(
            (("path_curve", *self._curve_formula), ("path_segment", *self._segment_formula)),
            _GLUE_CLOSEST, self._kernel_constants(),
            np.concatenate([self.numbers, self._grid, self._grid_arc, self._grid_pts.ravel(),
                            self.domain]))
        return TangentialOutput(arc, (
            PathCoordinate(lam, lambda yv, known: self.closest_parameter(yv), dlam),
            PathCoordinate(arc, lambda yv, known: self.arclength(known[0]), darc)), kernel)

    def _kernel_constants(self) -> dict:
        """The structure the coordinates' kernel glue reads (`CoordinateKernel.constants`)."""
        return {"PATH_NQ": self.numbers.size, "PATH_NG": _GRID_POINTS, "PATH_DIM": self.dim,
                "PATH_CLOSED": self.closed}

    # construction checks ------------------------------------------------------------------
    def _check(self):
        lo, hi = self.domain
        grid = np.linspace(lo, hi, 200, endpoint=not self.closed)
        scale = max(1.0, max(np.max(np.abs(self._curve([g])[0])) for g in grid))

        def speed(lam):
            return float(np.linalg.norm(self._curve([lam])[1]))

        def rank_margin(lam):
            return float(np.linalg.svd(np.atleast_2d(self._ds(self._curve([lam])[0])),
                                       compute_uv=False).min())

        for lam in grid:
            res = np.max(np.abs(self._s(self._curve([lam])[0])))
            if res > 1e-8 * scale:
                raise ValueError(f"{self.name}: s does not vanish on sigma: "
                                 f"|s(sigma({lam:.4g}))| = {res:.3g}")
        lam, value = _refined_min(speed, grid)
        if value < 1e-9:
            raise ValueError(f"{self.name}: not regular, sigma'({lam:.4g}) = 0")
        lam, value = _refined_min(rank_margin, grid)
        if value < 1e-9:
            raise ValueError(f"{self.name}: 0 is not a regular value of s: ds has rank < "
                             f"{self.dim - 1} at sigma({lam:.4g})")
        if self.closed:
            a, b = self._curve([lo])[0], self._curve([hi])[0]
            if np.linalg.norm(a - b) > 1e-9 * scale:
                raise ValueError(f"{self.name}: closed, but sigma(lo) != sigma(hi)")

    # the paths of the thesis ------------------------------------------------------------------
    @classmethod
    def circle(cls, radius=1.0, center=(0.0, 0.0), implicit="distance"):
        """Circle of `radius` [m] about `center` in the plane, by arc length
        (counter-clockwise), tangential r atan2 (the closest point in closed form).
        `implicit`: "distance", s = |y - c| - r (the signed distance), or "quadratic",
        s = |y - c|^2 - r^2 (the thesis' x1^2 + x2^2 - 1). Both have the circle as regular
        zero set; linear laws on s are then linear in the distance, or in its square, which
        asks for far more steering far from the path."""
        if implicit not in ("distance", "quadratic"):
            raise ValueError(f"circle path: implicit must be 'distance' or 'quadratic', got "
                             f"{implicit!r}")
        quadratic = implicit == "quadratic"
        r, c = float(radius), np.asarray(center, float)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"circle path: radius must be > 0, got {radius}")
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"circle path: center must be a finite 2-vector, got {center!r}")

        def s(y, q):
            dx, dy = y[0] - q[1], y[1] - q[2]
            return [dx ** 2 + dy ** 2 - q[0] * q[0] if quadratic
                    else sqrt(dx ** 2 + dy ** 2) - q[0]]

        path = cls(lambda l, q: [q[1] + q[0] * cos(l / q[0]), q[2] + q[0] * sin(l / q[0])], s,
                   domain=(0.0, 2 * np.pi * r), closed=True,
                   tangential=lambda y, q: q[0] * atan2(y[1] - q[2], y[0] - q[1]),
                   name=f"circle (r = {r:g})", numbers=[r, *c], planar=_circle_functions,
                   kind="circle",
                   distance=lambda y: math.hypot(y[0] - c[0], y[1] - c[1]) - r)
        path.radius, path.center = r, c
        return path

    @classmethod
    def line(cls, point=(0.0, 0.0), direction=(1.0, 0.0), domain=(-10.0, 10.0)):
        """Straight line through `point` along `direction` in the plane, by arc length from
        the start of `domain` (numbers: the point, the unit direction, the domain's start)."""
        p, d = np.asarray(point, float), np.asarray(direction, float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"line path: point must be a finite 2-vector, got {point!r}")
        if d.shape != (2,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
            raise ValueError(f"line path: direction must be a non-zero 2-vector, got "
                             f"{direction!r}")
        d = d / np.linalg.norm(d)
        path = cls(lambda l, q: [q[0] + l * q[2], q[1] + l * q[3]],
                   lambda y, q: [q[2] * (y[1] - q[1]) - q[3] * (y[0] - q[0])],
                   domain=domain, tangential=lambda y, q: q[2] * (y[0] - q[0])
                   + q[3] * (y[1] - q[1]) - q[4], name="line",
                   numbers=[*p, *d, float(domain[0])], planar=_line_functions, kind="line",
                   distance=lambda y: d[0] * (y[1] - p[1]) - d[1] * (y[0] - p[0]))
        path.point, path.direction = p, d
        return path

    @classmethod
    def sinusoid(cls, amplitude=0.8, wavenumber=1.0, domain=(-2.0, 12.0), center=(0.0, 0.0)):
        """(c1 + lambda, c2 + a cos(b lambda)), s = y2 - c2 - a cos(b (y1 - c1)) (§3.3.2: a =
        0.8, b = 1, c = 0); the closest point has no closed form. Numbers: a, b, c."""
        a, b = float(amplitude), float(wavenumber)
        c = np.asarray(center, float)
        if not (np.isfinite(a) and np.isfinite(b)):
            raise ValueError("sinusoid path: amplitude and wavenumber must be finite")
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"sinusoid path: center must be a finite 2-vector, got {center!r}")
        path = cls(lambda l, q: [q[2] + l, q[3] + q[0] * cos(q[1] * l)],
                   lambda y, q: [y[1] - q[3] - q[0] * cos(q[1] * (y[0] - q[2]))],
                   domain=domain, name=f"sinusoid ({a:g} cos {b:g} lambda)",
                   numbers=[a, b, *c], planar=_sinusoid_functions, kind="sinusoid")
        path.amplitude, path.wavenumber, path.center = a, b, c
        return path

    @classmethod
    def level_circle(cls, radius=1.0, center=(0.0, 0.0, -10.0)):
        """Circle of `radius` [m] about `center` in the horizontal plane z = center[2] (z
        down: -10 is 10 m up), by arc length (counter-clockwise seen from above z), s =
        (|(y1, y2) - c|^2 - r^2, y3 - c3) (the thesis' x1^2 + x2^2 - 1: polynomial, so its
        fourth Lie derivatives stay small, where the distance's square root makes them
        explode), tangential r atan2 (the closest point in closed form). The circle of
        §4.6. Numbers: r, c."""
        r, c = float(radius), np.asarray(center, float)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"level circle path: radius must be > 0, got {radius}")
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"level circle path: center must be a finite 3-vector, got "
                             f"{center!r}")
        path = cls(lambda l, q: [q[1] + q[0] * cos(l / q[0]), q[2] + q[0] * sin(l / q[0]),
                                 q[3] + 0.0 * l],
                   lambda y, q: [(y[0] - q[1]) ** 2 + (y[1] - q[2]) ** 2 - q[0] * q[0],
                                 y[2] - q[3]],
                   domain=(0.0, 2 * np.pi * r), closed=True,
                   tangential=lambda y, q: q[0] * atan2(y[1] - q[2], y[0] - q[1]),
                   name=f"level circle (r = {r:g}, z = {c[2]:g})", numbers=[r, *c],
                   kind="level-circle",
                   distance=lambda y: math.hypot(math.hypot(y[0] - c[0], y[1] - c[1]) - r,
                                                 y[2] - c[2]))
        path.radius, path.center = r, c
        return path

    @classmethod
    def spline(cls, coefficients, height=3.0, domain=(0.0, 10.0)):
        """The space curve (lambda, p(lambda), height) with p(q) = a0 + a1 q + ... + a4 q^4
        (`coefficients` = (a0, ..., a4)), s = (y2 - p(y1), y3 - height) (§4.5, ERRATA 8);
        the tangential function is the arc length at the parameter lambda = y1. Numbers:
        a0..a4, height."""
        a = np.asarray(coefficients, float)
        if a.shape != (5,) or not np.all(np.isfinite(a)):
            raise ValueError(f"spline path: need five finite coefficients a0..a4, got "
                             f"{coefficients!r}")
        z = float(height)
        if not np.isfinite(z):
            raise ValueError(f"spline path: height must be finite, got {height}")

        def poly(v, n):
            return n[0] + v * (n[1] + v * (n[2] + v * (n[3] + v * n[4])))

        path = cls.graph(poly, lambda v, n: n[5] + 0.0 * v, domain,
                         name=f"spline (degree {int(np.max(np.nonzero(a)[0], initial=0))}, "
                              f"z = {z:g})", kind="spline", numbers=[*a, z])
        path.coefficients, path.height = a, z
        return path

    @classmethod
    def graph(cls, y_of, z_of, domain, *, name="graph", kind="curve", numbers=None):
        """The space curve (lambda, y_of(lambda), z_of(lambda)) over `domain`, s = (y2 -
        y_of(y1), y3 - z_of(y1)); the tangential function is the arc length at the
        parameter lambda = y1. `y_of`, `z_of` written with `cvdrake.scalar` functions (they
        take symbolic input); with `numbers`, they take them as a second argument (see
        `Path`). §5.7: `Path.graph(cos, lambda q: sin(q) + 3, ...)` (ERRATA 9)."""
        if numbers is None:  # functions of lambda alone: a graph without numbers
            y_alone, z_alone = y_of, z_of
            y_of, z_of, numbers = (lambda q, n: y_alone(q)), (lambda q, n: z_alone(q)), ()
        return cls(lambda q, n: [q, y_of(q, n), z_of(q, n)],
                   lambda y, n: [y[1] - y_of(y[0], n), y[2] - z_of(y[0], n)],
                   domain=domain, parameter=lambda y, n: y[0], name=name, kind=kind,
                   numbers=numbers)


PATH_KINDS = ("circle", "line", "sinusoid")
# ERRATA 8: the spline of §4.5, s1 = y2 - (a4 y1^4 + ... + a0); the thesis gives no a_i:
# these make a gentle S-bend over 0 <= y1 <= 10, at the height of s2 = y3 - 3.
SPLINE_COEFFICIENTS = (0.0, 0.6, -0.09, 0.0035, 0.0)  # a0, a1, a2, a3, a4


def make_path(kind, *, radius=1.0, center=(0.0, 0.0), point=(0.0, 0.0), direction=(1.0, 0.0),
              amplitude=0.8, wavenumber=1.0, domain=None):
    """A planar path of `kind` (one of PATH_KINDS) from plain numbers: the circle (`radius`
    [m], `center`), the line (`point`, `direction`, over `domain`) or the sinusoid
    (`amplitude` [m], `wavenumber` [1/m], over `domain`, shifted by `center`); the
    parameters of the other kinds are ignored. ValueError for an unknown kind, naming the
    known ones."""
    if kind == "circle":
        return Path.circle(radius, center)
    if kind == "line":
        return Path.line(point, direction, **({} if domain is None else {"domain": domain}))
    if kind == "sinusoid":
        return Path.sinusoid(amplitude, wavenumber, center=center,
                             **({} if domain is None else {"domain": domain}))
    raise ValueError(f"unknown path kind {kind!r}; known kinds: {', '.join(PATH_KINDS)}")


def _circle_functions(numbers):
    r, c = numbers[0], numbers[1:3]

    def functions(x, y):
        zero = 0.0 * x
        dx, dy = x - c[0], y - c[1]
        rho2 = dx * dx + dy * dy
        a1 = (rho2 - r * r) / (2.0 * r)
        g1 = (dx / r, dy / r)
        h1 = ((1.0 / r + zero, zero), (zero, 1.0 / r + zero))
        a2 = r * atan2(dy, dx)
        g2 = (-r * dy / rho2, r * dx / rho2)
        rho4 = rho2 * rho2
        h2 = ((2.0 * r * dx * dy / rho4, r * (dy * dy - dx * dx) / rho4),
              (r * (dy * dy - dx * dx) / rho4, -2.0 * r * dx * dy / rho4))
        return a1, g1, h1, a2, g2, h2
    return functions


def _line_functions(numbers):
    p, d = numbers[0:2], numbers[2:4]
    n = (-d[1], d[0])

    def functions(x, y):
        zero = 0.0 * x
        px, py = x - p[0], y - p[1]
        z2 = ((zero, zero), (zero, zero))
        return (n[0] * px + n[1] * py, (n[0] + zero, n[1] + zero), z2,
                d[0] * px + d[1] * py, (d[0] + zero, d[1] + zero), z2)
    return functions


def _sinusoid_functions(numbers):
    a, b, c = numbers[0], numbers[1], numbers[2:4]

    def functions(x, y):
        zero = 0.0 * x
        z2 = ((zero, zero), (zero, zero))
        u = x - c[0]
        return (y - c[1] - a * cos(b * u), (a * b * sin(b * u), 1.0 + zero),
                ((a * b * b * cos(b * u), zero), (zero, zero)),
                u + zero, (1.0 + zero, zero), z2)
    return functions


def _refined_min(fn, grid):
    """(argmin, min) of fn over the interval of `grid`: the best grid point refined by a
    golden-section search between its neighbours."""
    values = [fn(g) for g in grid]
    k = int(np.argmin(values))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    ratio = 0.5 * (np.sqrt(5.0) - 1.0)
    for _ in range(80):
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        if fn(c) < fn(d):
            b = d
        else:
            a = c
    best = 0.5 * (a + b)
    return (best, fn(best)) if fn(best) < values[k] else (grid[k], values[k])


# 16-point Gauss-Legendre rule on [-1, 1] for the arc length.
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(16)


def _expr(e):
    return e if isinstance(e, Expression) else Expression(float(e)) if not isinstance(
        e, Variable) else Expression(e)
