"""Rotation math on SO(3), scalar-generic (float, AutoDiffXd, Expression).

Conventions (used by the whole project):

* vectors and matrices are numpy arrays; a 9-vector rotation is read row-major;
* `hat(w) @ v == cross(w, v)`; `vee` is its inverse on skew matrices;
* body-frame kinematics `R' = R hat(Omega)` (2.3);
* Euler angles are z-y-x (yaw-pitch-roll): `R = Rz(psi) Ry(theta) Rx(phi)`,
  returned and accepted as `(phi, theta, psi)` (roll, pitch, yaw);
* `distance(R1, R2) = ||I - R1^T R2||_F`, the thesis' Lambda; for a rotation of angle
  `a` between the two it equals `2 sqrt(1 - cos a)` (0 ... 2 sqrt 2).

Functions with a branch on a value (small-angle series, the axis near pi) branch in Python
for float/AutoDiffXd and through `symbolic.if_then_else` for Expression, so AutoDiffXd
derivatives are exact everywhere, including at the identity.

Validation: `check_rotation(R, name, tol)` is the one test of "R is a rotation" (finite,
3x3, `||R^T R - I||_F <= tol`, det > 0), raising a one-line ValueError that names the
argument, its det and its orthogonality error. Maps that expect a rotation (`log`, `angle`,
`distance`, `rotation_to_euler`) call it on float input with `DRIFT_TOL`, loose enough for
an integrated attitude and tight enough to refuse reflections and scaled or sheared
matrices; `exp` and `euler_to_rotation` refuse non-finite float input. AutoDiffXd,
Expression and Jet input is not checked (it is built by the project's own systems and
analyses, and checking it would cost every derivative evaluation).
"""

import math

import numpy as np
from pydrake.symbolic import Expression, logical_and

from cvdrake.scalar import (as_matrix3, as_vector, atan2, cos, dot, is_symbolic, select, sin,
                            sqrt, value_of, value_part)

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "angle",
    "right_jacobian",
    "right_jacobian_inv",
    "adj",
    "distance",
    "project_to_so3",
    "orthogonality_error",
    "is_rotation",
    "check_rotation",
    "ROTATION_TOL",
    "DRIFT_TOL",
    "MAX_ANGLE",
    "euler_to_rotation",
    "rotation_to_euler",
    "euler_rate_map",
    "rot_x",
    "rot_y",
    "rot_z",
]

# Below this squared angle the closed forms are replaced by their Taylor series.
_SERIES_T2 = 1e-2
# `||R^T R - I||_F` accepted of a rotation given as input (a reference, an initial attitude).
ROTATION_TOL = 1e-6
# ... and of a rotation the maps below receive, often an integrated state: the plants keep
# it within the integrator's error of SO(3) (tumbling at 9.7 rad/s: 1e-10 at the default
# accuracy, 1.6e-5 with RK3 at 1e-4, 6e-3 at 1e-2); a reflection (det = -1), a matrix
# scaled by 1.01 (0.035) or a random matrix (~1) is far beyond it.
DRIFT_TOL = 1e-2
# Largest rotation angle exp accepts (float input): the float spacing of the angle there is
# 1.2e-7 rad; beyond it a rotation vector no longer determines a rotation.
MAX_ANGLE = 1e9
# Rotations whose pitch has |cos(theta)| below this are treated as the z-y-x singularity.
GIMBAL_LOCK_COS = 1e-9


def hat(w):
    """Skew matrix of a 3-vector: `hat(w) @ v = w x v`."""
    w = as_vector(w, 3, "w")
    z = 0.0 * w[0]
    return np.array([[z, -w[2], w[1]], [w[2], z, -w[0]], [-w[1], w[0], z]])


def vee(W):
    """Vector of a skew matrix (inverse of `hat`); the skew part of `W` is used."""
    W = as_matrix3(W, "W")
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


def _poly(coeffs, x):
    out = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


def _coefficient(t2, series, closed):
    """series(t2) for small t2 = angle^2, closed(angle) otherwise, scalar-generically."""
    if is_symbolic(t2):
        part = value_part(t2)
        if isinstance(part, Expression) and not part.GetVariables().size():
            # a constant angle (a zero amplitude, say): its branch alone, as for floats;
            # the closed form of a constant 0 would divide 0 by 0 symbolically
            return _poly(series, t2) if part.Evaluate() < _SERIES_T2 else closed(sqrt(t2))
        return select(part < _SERIES_T2, _poly(series, t2), closed(sqrt(t2)))
    if value_of(t2) < _SERIES_T2:
        return _poly(series, t2)
    return closed(sqrt(t2))


# Taylor coefficients in t2 = angle^2 of the functions used by exp and the Jacobians.
_SIN_T = [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880]  # sin t / t
_ONE_MINUS_COS_T2 = [1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800]  # (1-cos t)/t^2
_T_MINUS_SIN_T3 = [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800]  # (t-sin t)/t^3
_JR_INV_D = [1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160]  # 1/t^2 - cot(t/2)/(2t)


def exp(phi):
    """Rotation `exp(hat(phi))` of the rotation vector `phi` (Rodrigues' formula). Float
    `phi` must be finite with `|phi| <= MAX_ANGLE` (ValueError otherwise)."""
    phi = as_vector(phi, 3, "phi")
    if phi.dtype != object:
        _check_finite(phi, "phi")
        if math.hypot(*phi.tolist()) > MAX_ANGLE:
            raise ValueError(f"phi: rotation angle |phi| = {math.hypot(*phi.tolist()):.3g} "
                             f"rad is beyond {MAX_ANGLE:g} rad, where its float spacing "
                             "exceeds 1e-7 rad")
    K = hat(phi)
    t2 = dot(phi, phi)
    a = _coefficient(t2, _SIN_T, lambda t: sin(t) / t)
    b = _coefficient(t2, _ONE_MINUS_COS_T2, lambda t: 2.0 * sin(0.5 * t) ** 2 / (t * t))
    return np.eye(3) + a * K + b * (K @ K)


def log(R):
    """Principal logarithm as a rotation vector `phi` with `|phi| <= pi`, `exp(phi) = R`.

    Exact near the identity (series of asin(s)/s) and near pi (axis from the symmetric
    part of R). At a rotation of exactly pi both `+pi a` and `-pi a` are logarithms; the
    one returned has its component of largest magnitude positive. For Expression input the
    result is the closed form with the small-angle series as an `if_then_else` branch; it is
    accurate away from pi. A float `R` that is not a rotation (`check_rotation` with
    `DRIFT_TOL`: a reflection, a non-orthogonal or non-finite matrix) raises ValueError.
    """
    R = _expect_rotation(R, "log: R")
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    s2 = dot(w, w)
    asin_s_over_s = [1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152]
    if is_symbolic(R):
        near_zero = logical_and(value_part(s2) < 1e-6, value_part(c) > 0)
        s = sqrt(s2)
        factor = select(near_zero, _poly(asin_s_over_s, s2), atan2(s, c) / s)
        return w * factor
    cv, s2v = value_of(c), value_of(s2)
    if cv > 0:
        if s2v < 1e-6:
            return w * _poly(asin_s_over_s, s2)
        s = sqrt(s2)
        return w * (atan2(s, c) / s)
    # angle >= pi/2: the symmetric part (R + R^T)/2 - c I = (1 - c) a a^T gives the axis.
    B = 0.5 * (R + R.T) - c * np.eye(3)
    k = int(np.argmax(value_of(np.diag(B))))
    axis = B[:, k] / sqrt(B[k, k] * (1.0 - c))
    if value_of(dot(w, axis)) < 0:
        axis = -axis
    return atan2(dot(w, axis), c) * axis


def angle(R):
    """Rotation angle of `R` in [0, pi] (float or AutoDiffXd)."""
    R = _expect_rotation(R, "angle: R")
    w = vee(R)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    return atan2(sqrt(dot(w, w)), c)


def right_jacobian(phi):
    """Right Jacobian `Jr(phi)`: `exp(phi + d) = exp(phi) exp(hat(Jr(phi) d) + O(d^2))`."""
    phi = as_vector(phi, 3, "phi")
    K = hat(phi)
    t2 = dot(phi, phi)
    b = _coefficient(t2, _ONE_MINUS_COS_T2, lambda t: 2.0 * sin(0.5 * t) ** 2 / (t * t))
    c = _coefficient(t2, _T_MINUS_SIN_T3, lambda t: (t - sin(t)) / (t * t * t))
    return np.eye(3) - b * K + c * (K @ K)


def right_jacobian_inv(phi):
    """Inverse right Jacobian: with `phi = log(R)` and `R' = R hat(Omega)`,
    `phi' = right_jacobian_inv(phi) @ Omega` (|phi| < 2 pi)."""
    phi = as_vector(phi, 3, "phi")
    K = hat(phi)
    t2 = dot(phi, phi)
    d = _coefficient(
        t2, _JR_INV_D, lambda t: 1.0 / (t * t) - cos(0.5 * t) / (2.0 * t * sin(0.5 * t))
    )
    return np.eye(3) + 0.5 * K + d * (K @ K)


# implements: (2.5)
def adj(R, X):
    """Adjoint map (2.5): `R X R^T` for a skew 3x3 `X`, or `R x` for a 3-vector `x`.

    Both forms agree: `adj(R, hat(x)) = hat(adj(R, x))` (body to spatial rates).
    """
    R = as_matrix3(R, "R")
    X = np.asarray(X)
    if X.shape == (3,):
        return R @ X
    if X.shape == (3, 3):
        return R @ X @ R.T
    raise ValueError(f"adj: X must be a 3-vector or a 3x3 skew matrix, got shape {X.shape}")


# implements: (6.5) -- Lambda
def distance(R1, R2):
    """The thesis' Lambda: `||I - R1^T R2||_F` (0 for equal rotations, 2 sqrt 2 at pi).

    Float arguments that are not rotations (`check_rotation`, `DRIFT_TOL`) raise ValueError.
    """
    E = np.eye(3) - _expect_rotation(R1, "distance: R1").T @ _expect_rotation(R2, "distance: R2")
    return sqrt(np.sum(E * E))


def orthogonality_error(R):
    """`||R^T R - I||_F`, zero exactly on O(3)."""
    R = as_matrix3(R, "R")
    E = R.T @ R - np.eye(3)
    return sqrt(np.sum(E * E))


def _check_finite(x, name):
    """ValueError naming `name` if the float array `x` has a NaN or an infinite entry."""
    if not all(math.isfinite(e) for e in x.flat):
        raise ValueError(f"{name}: non-finite entries {_short(x)}")


def _short(arr):
    """An array's values on one short line (for error messages)."""
    return np.array2string(np.asarray(arr), precision=4, separator=", ", threshold=12,
                           max_line_width=10**6).replace("\n", "")


def _rotation_defects(R):
    """(det, ||R^T R - I||_F) of a finite float 3x3 array, in plain float arithmetic."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    # entries of R^T R - I (symmetric: three diagonal and three off-diagonal terms)
    n11, n22, n33 = a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0, \
        c * c + f * f + i * i - 1.0
    n12, n13, n23 = a * b + d * e + g * h, a * c + d * f + g * i, b * c + e * f + h * i
    err = math.sqrt(n11 * n11 + n22 * n22 + n33 * n33 + 2.0 * (n12 * n12 + n13 * n13 + n23 * n23))
    return det, err


def check_rotation(R, name: str = "R", tol: float = ROTATION_TOL):
    """Return `R` as a 3x3 array (a 9-vector is read row-major; float stays float,
    AutoDiffXd stays AutoDiffXd) if its value is a rotation: finite, `||R^T R - I||_F <= tol`
    and det > 0. Otherwise raise ValueError with one line naming `name`, e.g.
    ``R0: not a rotation matrix (det = -1, ||R^T R - I|| = 0; tolerance 1e-06)``.
    Symbolic input has no value to check: TypeError."""
    arr = as_matrix3(R, name)
    if arr.dtype == object:
        if is_symbolic(arr):
            raise TypeError(f"{name}: a symbolic matrix cannot be checked to be a rotation")
        values = value_of(arr)
    else:
        values = arr
    _check_finite(values, name)
    det, err = _rotation_defects(values)
    if err > tol or det <= 0:
        what = "a reflection, " if det < 0 and err <= tol else ""
        raise ValueError(f"{name}: not a rotation matrix ({what}det = {det:.6g}, "
                         f"||R^T R - I|| = {err:.3g}; tolerance {tol:g})")
    return arr


def _expect_rotation(R, name, tol=DRIFT_TOL):
    """`R` as a 3x3 array; a float `R` is checked by `check_rotation` (other scalar types
    pass through unchecked)."""
    R = as_matrix3(R, name)
    if R.dtype != object:
        check_rotation(R, name, tol)
    return R


def is_rotation(R, tol: float = 1e-9) -> bool:
    """True if the numeric 3x3 `R` (or 9-vector) is a rotation to `tol` (`check_rotation`)."""
    try:
        check_rotation(R, "R", tol)
    except (ValueError, TypeError):
        return False
    return True


def project_to_so3(M):
    """Nearest rotation to the 3x3 `M` in the Frobenius norm.

    float: SVD, `U diag(1, 1, det(U V^T)) V^T` (defined for any M of rank >= 2).
    AutoDiffXd: the orthogonal polar factor by Newton's iteration `X <- (X + X^-T)/2`
    (needs det M > 0), so derivatives propagate. Expression: not available (iterative).
    """
    M = as_matrix3(M, "M")
    if is_symbolic(M):
        raise TypeError("project_to_so3: not available for symbolic Expression input")
    if M.dtype != object:
        _check_finite(M, "project_to_so3: M")
        U, sv, Vt = np.linalg.svd(M)
        if sv[1] <= 1e-12 * max(sv[0], 1e-300):
            raise ValueError(f"project_to_so3: matrix has rank < 2 (singular values {sv})")
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        return U @ D @ Vt
    from pydrake.math import inv

    if np.linalg.det(value_of(M)) <= 0:
        raise ValueError("project_to_so3: AutoDiffXd input needs det(M) > 0")
    X = M
    for _ in range(60):
        X_next = 0.5 * (X + inv(X).T)
        step = np.max(np.abs(value_of(X_next) - value_of(X)))
        X = X_next
        if step < 1e-15:
            break
    return X


def rot_x(a):
    """Rotation by angle `a` about e1."""
    c, s = cos(a), sin(a)
    z, o = 0.0 * c, 1.0 + 0.0 * c
    return np.array([[o, z, z], [z, c, -s], [z, s, c]])


def rot_y(a):
    """Rotation by angle `a` about e2."""
    c, s = cos(a), sin(a)
    z, o = 0.0 * c, 1.0 + 0.0 * c
    return np.array([[c, z, s], [z, o, z], [-s, z, c]])


def rot_z(a):
    """Rotation by angle `a` about e3."""
    c, s = cos(a), sin(a)
    z, o = 0.0 * c, 1.0 + 0.0 * c
    return np.array([[c, -s, z], [s, c, z], [z, z, o]])


# implements: (4.4) -- z-y-x, ERRATA 3, 4, 5
def euler_to_rotation(euler):
    """`R = Rz(psi) Ry(theta) Rx(phi)` from `euler = (phi, theta, psi)` (rad), as in (4.4)
    with ERRATA 4-5 applied (`R[2,2] = cos(theta) cos(phi)`)."""
    euler = as_vector(euler, 3, "euler")
    if euler.dtype != object:
        _check_finite(euler, "euler")
    phi, theta, psi = euler
    cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    return np.array(
        [
            [ct * cp, cp * st * sf - cf * sp, cf * cp * st + sf * sp],
            [ct * sp, sp * st * sf + cf * cp, cf * sp * st - sf * cp],
            [-st, ct * sf, ct * cf],
        ]
    )


def rotation_to_euler(R):
    """z-y-x angles `(phi, theta, psi)` of `R` with phi, psi in (-pi, pi], theta in
    [-pi/2, pi/2]. At the singularity (|cos theta| < GIMBAL_LOCK_COS) psi = 0 is chosen
    for numeric input and phi carries the whole rotation about the vertical. A float `R`
    that is not a rotation (`check_rotation`, `DRIFT_TOL`) raises ValueError."""
    R = _expect_rotation(R, "rotation_to_euler: R")
    c_theta = sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0])
    theta = atan2(-R[2, 0], c_theta)
    if not is_symbolic(R) and value_of(c_theta) < GIMBAL_LOCK_COS:
        zero = 0.0 * R[0, 0]
        if value_of(R[2, 0]) < 0:  # theta = +pi/2: R[0,1] = sin(phi - psi), R[1,1] = cos
            phi = atan2(R[0, 1], R[1, 1])
        else:  # theta = -pi/2: R[0,1] = -sin(phi + psi), R[1,1] = cos(phi + psi)
            phi = atan2(-R[0, 1], R[1, 1])
        return np.array([phi, theta, zero])
    return np.array([atan2(R[2, 1], R[2, 2]), theta, atan2(R[1, 0], R[0, 0])])


# implements: (4.1) (4.2)
def euler_rate_map(euler):
    """M(Phi) of (4.2): `Phi' = M(Phi) Omega` for z-y-x angles and body rates Omega.

    Singular at theta = +-pi/2; numeric input there raises ValueError.
    """
    euler = as_vector(euler, 3, "euler")
    if euler.dtype != object:
        _check_finite(euler, "euler")
    phi, theta, _ = euler
    ct = cos(theta)
    if not is_symbolic(theta) and abs(value_of(ct)) < GIMBAL_LOCK_COS:
        raise ValueError(
            f"euler_rate_map: pitch theta = {value_of(theta):.12g} rad is at the z-y-x "
            "chart singularity (cos theta = 0)"
        )
    sf, cf, st = sin(phi), cos(phi), sin(theta)
    z, o = 0.0 * ct, 1.0 + 0.0 * ct
    return np.array(
        [[o, sf * st / ct, cf * st / ct], [z, cf, -sf], [z, sf / ct, cf / ct]]
    )
