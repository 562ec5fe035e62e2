"""Relative degrees and decoupling matrices, computed symbolically by the engine of
`cvdrake.tfl`, next to the printed formulas:

* `car()`: the car (3.5) with output (3.6) on the unit circle: {3, 3}, det D against (3.7).
* `cv_extended(path)`: the Euler model (4.5) with the thrust behind two integrators (4.13)
  and output (4.16) (alpha1, alpha2 = s o h, pi1 the arc length at the closest point,
  pi2 = psi): {4, 4, 4, 2}, det D against (4.19). Inputs are (u_t'', tau): torques, not
  rotor forces, so (4.19)'s factor l^2 cannot appear (ERRATA 22); the report gives the ratio
  of the computed det D to (4.19) without it.
* `failed_rotor()`: the quadrotor with rotor 2 off (5.4) (drag of (5.2), tau_p = (l/2)
  (u_t - tau_r/d), ERRATA 6) and output (5.6) on the path of §5.7 (ERRATA 9): {4, 4, 4},
  two internal states; the annihilator condition d(mu2) g_i = 0 of (5.8) for the printed
  and the corrected mu2 (ERRATA 7); det(dT/dx) with mu1 = x3 against (5.9).
* `xy_outer_loop()`: the x-y stage (7.18) of the path-following outer loop: {2, 2} and
  det D against (7.20), with the outer loop's own closed forms for alpha1, alpha2.

Each function returns a plain dict (JSON-ready) with the computed and printed numbers.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Jacobian
from pydrake.systems.primitives import LinearSystem

from cvdrake.compiled import compile_expressions
from cvdrake.controllers.car import car_model, on_path_state
from cvdrake.controllers.cv import cv_model
from cvdrake.controllers.fault_tolerant import ft_body, ft_model
from cvdrake.params import CarParams, QuadrotorParams, RigidBodyParams
from cvdrake.paths import SPLINE_COEFFICIENTS, Path
from cvdrake.scalar import atan2, cos, sin
from cvdrake.tfl import ControlAffineForm, TransverseFeedbackLinearization, VirtualOutput

__all__ = ["car", "car_tfl", "cv_tfl", "cv_extended", "failed_rotor", "xy_outer_loop", "SPLINE_COEFFICIENTS"]


def _ratio_stats(computed, printed):
    r = np.asarray(computed) / np.asarray(printed)
    return {"min": float(r.min()), "max": float(r.max())}


# implements: (3.5) (3.6)
def car_tfl(params=None):
    """The engine for the car (3.5) with output (3.6) on the unit circle (nominal 0.3 m/s)."""
    params = CarParams() if params is None else params
    form = ControlAffineForm.from_system(car_model(params, 0.3))
    path = Path.circle(1.0, implicit="quadratic")
    h = form.x[:2]
    return TransverseFeedbackLinearization(
        form, h, [VirtualOutput.of("pi", path.tangential_output(h)),
                  VirtualOutput("alpha", path.transversal_outputs(h)[0])],
        at=on_path_state(path, 1.0, params))


# implements: (3.7)
def car(samples=8, seed=0):
    """Relative degree and det D of the car on the unit circle (module doc)."""
    params = CarParams()
    tfl = car_tfl(params)
    rng = np.random.default_rng(seed)
    computed, printed = [], []
    for _ in range(samples):
        th = rng.uniform(0, 2 * np.pi)
        x = np.array([np.cos(th), np.sin(th), rng.uniform(-3, 3), rng.uniform(-1.2, 1.2),
                      rng.uniform(-0.2, 0.5), rng.uniform(-1, 1)])
        computed.append(np.linalg.det(tfl.decoupling_matrix(x)))
        printed.append(2 * (0.3 + x[4]) ** 2 / (params.l * np.cos(x[3]) ** 2))
    return {"relative_degree": tfl.relative_degree, "printed_relative_degree": [3, 3],
            "internal_dimension": tfl.internal_dimension,
            "det_D_ratio_to_3_7": _ratio_stats(computed, printed),
            "printed": "det D = 2 (v + x5)^2 / (l cos^2 x4)",
            "finding": "equal up to sign: det D = -2 (v + x5)^2 / (l cos^2 x4) with the rows "
                       "ordered (pi, alpha)"}


def _cv_form(body):
    return ControlAffineForm.from_system(cv_model(body))


def _cv_path(name):
    if name == "circle":
        return Path.level_circle(1.0, (0.0, 0.0, -1.0))
    if name == "spline":
        return Path.spline(SPLINE_COEFFICIENTS, 3.0, (0.0, 10.0))
    raise ValueError(f"unknown path {name!r}; available: circle, spline")


def _path_start(path, lam, hover_thrust):
    """A 14-state extended Euler state on `path` at `lam`: level, at rest in attitude,
    moving along the tangent at 0.5 m/s, with hover thrust."""
    c, c1, _ = path.sigma(lam)
    at = np.zeros(14)
    at[6:9], at[9:12], at[12] = c, 0.5 * c1 / np.linalg.norm(c1), hover_thrust
    return at


def _random_on_path(rng, path, at, hover_thrust, lam_range):
    """`at` moved to a random point of the path with random attitude, rates, speed along
    the tangent, thrust and thrust rate (where the formulas are compared)."""
    c, c1, _ = path.sigma(rng.uniform(*lam_range))
    x = at.copy()
    x[0:6] = rng.normal(scale=0.3, size=6)
    x[6:9] = c
    x[9:12] = rng.uniform(0.2, 1.5) * c1 / np.linalg.norm(c1)
    x[12] = hover_thrust * rng.uniform(0.5, 1.5)
    x[13] = rng.normal()
    return x


def _triple(path, chi, s_grad):
    """<d alpha1, d alpha2 x sigma'> at chi (sigma' the unit tangent at the closest point)."""
    lam = path.closest_parameter(chi)
    t = path.sigma(lam)[1]
    t = t / np.linalg.norm(t)
    g = s_grad(chi)
    return float(g[0] @ np.cross(g[1], t))


# implements: (4.13) (4.16)
def cv_tfl(path_name="circle", body=None):
    """(engine, path, a state on the path) for (4.13) with output (4.16)."""
    body = RigidBodyParams() if body is None else body
    form = _cv_form(body)
    path = _cv_path(path_name)
    h = form.x[6:9]
    s = path.transversal_outputs(h)
    at = _path_start(path, 0.5 * (path.domain[0] + path.domain[1]), body.m * body.g)
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput("alpha1", s[0]), VirtualOutput("alpha2", s[1]),
                  VirtualOutput.of("pi1", path.tangential_output(h)),
                  VirtualOutput("pi2", form.x[2])], at=at)
    return tfl, path, at


# implements: (4.19) -- without l^2, ERRATA 22
def cv_extended(path_name="circle", samples=6, seed=0, body=None):
    """Relative degree and det D of (4.13) with output (4.16) (module doc)."""
    body = RigidBodyParams() if body is None else body
    tfl, path, at = cv_tfl(path_name, body)
    form = tfl.form
    h = form.x[6:9]
    s = path.transversal_outputs(h)
    grad = compile_expressions(Jacobian(s, h), list(form.x[6:9]), name="ds")
    Jx, Jy, Jz = np.diag(body.J)
    rng = np.random.default_rng(seed)
    computed, printed = [], []
    for _ in range(samples):
        x = _random_on_path(rng, path, at, body.m * body.g, path.domain)
        computed.append(np.linalg.det(tfl.decoupling_matrix(x)))
        printed.append(x[12] ** 2 * np.cos(x[0]) / (Jx * Jy * Jz * body.m ** 3 * np.cos(x[1]))
                       * _triple(path, x[6:9], grad))
    return {"path": path.name, "relative_degree": tfl.relative_degree,
            "printed_relative_degree": [4, 4, 4, 2],
            "internal_dimension": tfl.internal_dimension,
            "det_D_ratio_to_4_19_without_l2": _ratio_stats(computed, printed),
            "printed": "det D = l^2 x13^2 cos x1 / (Ix Iy Iz m^3 cos x2) (d pi2/d x3) "
                       "<d alpha1, d alpha2 x sigma'>",
            "finding": "det D = -x13^2 cos x1 / (Ix Iy Iz m^3 cos x2) <d alpha1, d alpha2 x "
                       "sigma'>: no l^2 (torque inputs), opposite sign"}


def _failed_rotor_form(quad):
    body = ft_body(quad)
    return ControlAffineForm.from_system(ft_model(quad, body)), body


# implements: (5.4) (5.6) (5.8) (5.9) -- ERRATA 6, 7, 9
def failed_rotor(samples=6, seed=0, quad=None):
    """(5.4) with output (5.6): relative degree, annihilator of (5.8), det(dT/dx) vs (5.9)."""
    quad = QuadrotorParams() if quad is None else quad
    form, body = _failed_rotor_form(quad)
    path = Path(lambda l: [l, cos(l), sin(l) + 3.0],
                lambda y: [y[1] - cos(y[0]), y[2] - sin(y[0]) - 3.0],
                domain=(0.0, 10.0), parameter=lambda y: y[0],
                name="§5.7: (l, cos l, sin l + 3)")
    x = form.x
    h = x[6:9]
    s = path.transversal_outputs(h)
    at = _path_start(path, 5.0, body.m * body.g)
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput("alpha1", s[0]), VirtualOutput("alpha2", s[1]),
                  VirtualOutput.of("pi", path.tangential_output(h))], at=at)
    Jx, Jz, l, d = body.J[0, 0], body.J[2, 2], quad.l, quad.d
    mu2_printed = -(-x[3]) / Jz - l * x[5] / (2 * Jx * d)
    mu2_fixed = x[3] / Jz + l * x[5] / (2 * Jx * d)
    G = form.G

    def annihilator(mu):
        dmu = Jacobian(np.array([mu]), x)[0]
        fn = compile_expressions(dmu @ G, list(x), name="annihilator")
        return float(np.max(np.abs(fn(at))))

    # dT/dx with T = (chains, mu1 = x3, mu2)
    chains = [e for chain in tfl.chains for e in chain]
    coords = [c.symbol for c in tfl.coordinates]
    T_exprs = np.array(chains + [x[2] + 0.0 * x[0], mu2_fixed])
    dT = Jacobian(T_exprs, list(x) + coords)
    dT_fn = compile_expressions(dT, tfl.variables, name="dT")
    gz_fn = compile_expressions(np.array([list(cc.gradient(h)) for cc in tfl.coordinates]),
                                tfl.variables, name="dz")
    grad = compile_expressions(Jacobian(s, h), list(x[6:9]), name="ds")
    rng = np.random.default_rng(seed)
    computed, printed = [], []
    for _ in range(samples):
        xs = _random_on_path(rng, path, at, body.m * body.g, (1.0, 9.0))
        full = tfl.point(xs)
        J_full = dT_fn(full)
        dz_dy = gz_fn(full)  # (n_coords, 3)
        J = J_full[:, :14].copy()
        for k in range(len(coords)):  # z_k depends on x through y = chi (x7..x9); its
            dz_dx = np.zeros(14)          # gradient formula is already the total dz/dy
            dz_dx[6:9] = dz_dy[k]
            J += np.outer(J_full[:, 14 + k], dz_dx)
        computed.append(np.linalg.det(J))
        printed.append(-l * xs[12] ** 4 * np.cos(xs[0]) / (2 * Jx * body.m ** 6 * d)
                       * _triple(path, xs[6:9], grad))
    return {"path": path.name, "relative_degree": tfl.relative_degree,
            "printed_relative_degree": [4, 4, 4],
            "internal_dimension": tfl.internal_dimension,
            "annihilator_printed_mu2": annihilator(mu2_printed),
            "annihilator_corrected_mu2": annihilator(mu2_fixed),
            "corrected_mu2": "x4 / Jz + l x6 / (2 Jx d)",
            "det_dT_ratio_to_5_9": _ratio_stats(computed, printed),
            "printed": "det dT/dx = -l x13^4 C1 / (2 Jx m^6 d) <d alpha1, d alpha2 x sigma'>",
            "finding": "the printed mu2 is not in the annihilator of span{g_i}; with the "
                       "corrected mu2 det dT/dx is a constant multiple of (5.9) (the multiple "
                       "set by the scales of mu2 and of sigma', |sigma'| = sqrt 2 here), so it "
                       "vanishes exactly where (5.9) does: C1 = 0"}


# implements: (7.18)-(7.20)
def xy_outer_loop(u_t=16.17, m=1.65, samples=8, seed=0, radius=1.3):
    """(7.18) with the §7.2 outer loop's circle functions: {2, 2} and det D vs (7.20)."""
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 4))]])
    B = np.vstack([np.zeros((2, 2)), (u_t / m) * np.eye(2)])
    form = ControlAffineForm.from_system(LinearSystem(A, B, np.eye(4), np.zeros((4, 2))))
    p, q = form.x[0], form.x[1]
    r = radius
    alpha1 = ((p * p + q * q) - r * r) / (2 * r)
    alpha2 = r * atan2(q, p)
    tfl = TransverseFeedbackLinearization(form, form.x[:2],
                                          [VirtualOutput("alpha1", alpha1),
                                           VirtualOutput("alpha2", alpha2)],
                                          at=[r, 0.0, 0.0, 1.0])
    planar = Path.circle(r)
    rng = np.random.default_rng(seed)
    computed, printed = [], []
    for _ in range(samples):
        xy = rng.uniform(-2, 2, 2)
        x = np.concatenate([xy, rng.normal(size=2)])
        computed.append(np.linalg.det(tfl.decoupling_matrix(x)))
        _, g1, _, _, g2, _ = planar.functions(*xy)
        printed.append((u_t / m) ** 2 * (g1[0] * g2[1] - g1[1] * g2[0]))  # <g1, (g2)_-pi/2>
    return {"relative_degree": tfl.relative_degree, "printed_relative_degree": [2, 2],
            "det_D_ratio_to_7_20": _ratio_stats(computed, printed),
            "printed": "det D = (u_t/m)^2 <d alpha1, (d alpha2)_(-pi/2)>",
            "finding": "equal, with the outer loop's closed-form alpha1, alpha2 of the circle"}
