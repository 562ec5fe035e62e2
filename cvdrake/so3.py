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
"""

import numpy as np
from pydrake.symbolic import if_then_else, logical_and

from cvdrake.scalar import as_matrix3, as_vector, atan2, cos, dot, is_symbolic, sin, sqrt, value_of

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
    "euler_to_rotation",
    "rotation_to_euler",
    "euler_rate_map",
    "rot_x",
    "rot_y",
    "rot_z",
]

# Below this squared angle the closed forms are replaced by their Taylor series.
_SERIES_T2 = 1e-2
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
        return if_then_else(t2 < _SERIES_T2, _poly(series, t2), closed(sqrt(t2)))
    if value_of(t2) < _SERIES_T2:
        return _poly(series, t2)
    return closed(sqrt(t2))


# Taylor coefficients in t2 = angle^2 of the functions used by exp and the Jacobians.
_SIN_T = [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880]  # sin t / t
_ONE_MINUS_COS_T2 = [1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800]  # (1-cos t)/t^2
_T_MINUS_SIN_T3 = [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800]  # (t-sin t)/t^3
_JR_INV_D = [1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160]  # 1/t^2 - cot(t/2)/(2t)


def exp(phi):
    """Rotation `exp(hat(phi))` of the rotation vector `phi` (Rodrigues' formula)."""
    phi = as_vector(phi, 3, "phi")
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
    accurate away from pi.
    """
    R = as_matrix3(R, "R")
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    s2 = dot(w, w)
    asin_s_over_s = [1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152]
    if is_symbolic(R):
        near_zero = logical_and(s2 < 1e-6, c > 0)
        s = sqrt(s2)
        factor = if_then_else(near_zero, _poly(asin_s_over_s, s2), atan2(s, c) / s)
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
    R = as_matrix3(R, "R")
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


def distance(R1, R2):
    """The thesis' Lambda: `||I - R1^T R2||_F` (0 for equal rotations, 2 sqrt 2 at pi)."""
    E = np.eye(3) - as_matrix3(R1, "R1").T @ as_matrix3(R2, "R2")
    return sqrt(np.sum(E * E))


def orthogonality_error(R):
    """`||R^T R - I||_F`, zero exactly on O(3)."""
    R = as_matrix3(R, "R")
    E = R.T @ R - np.eye(3)
    return sqrt(np.sum(E * E))


def is_rotation(R, tol: float = 1e-9) -> bool:
    """True if the numeric 3x3 `R` is orthogonal to `tol` (Frobenius) with det > 0."""
    R = np.asarray(value_of(R))
    if R.shape == (9,):
        R = R.reshape(3, 3)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return orthogonality_error(R) <= tol and np.linalg.det(R) > 0


def check_rotation(R, name: str = "R", tol: float = 1e-6):
    """Return `R` as a float 3x3 rotation, or raise ValueError saying what is wrong."""
    arr = np.asarray(R, dtype=float)
    if arr.shape == (9,):
        arr = arr.reshape(3, 3)
    if arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 rotation matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: rotation matrix has non-finite entries")
    err = orthogonality_error(arr)
    if err > tol:
        raise ValueError(f"{name}: not a rotation matrix (||R^T R - I|| = {err:.3g} > {tol:g})")
    if np.linalg.det(arr) <= 0:
        raise ValueError(f"{name}: not a rotation matrix (det = {np.linalg.det(arr):.3g} <= 0)")
    return arr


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


def euler_to_rotation(euler):
    """`R = Rz(psi) Ry(theta) Rx(phi)` from `euler = (phi, theta, psi)` (rad), as in (4.4)
    with ERRATA 4-5 applied (`R[2,2] = cos(theta) cos(phi)`)."""
    phi, theta, psi = as_vector(euler, 3, "euler")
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
    for numeric input and phi carries the whole rotation about the vertical."""
    R = as_matrix3(R, "R")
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


def euler_rate_map(euler):
    """M(Phi) of (4.2): `Phi' = M(Phi) Omega` for z-y-x angles and body rates Omega.

    Singular at theta = +-pi/2; numeric input there raises ValueError.
    """
    phi, theta, _ = as_vector(euler, 3, "euler")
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
