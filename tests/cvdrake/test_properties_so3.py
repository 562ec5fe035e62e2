"""Property tests (hypothesis) of the SO(3) maps, with scipy's Rotation as the oracle.

Rotations are drawn Haar-uniformly (scipy's `Rotation.random` from a drawn seed) and from
the hard corners: angles near pi, exactly pi, near the identity, 1e-12 and 0.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cvdrake import so3

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

seeds = st.integers(0, 2**32 - 1)
axes = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array).filter(
    lambda a: np.linalg.norm(a) > 1e-2).map(lambda a: a / np.linalg.norm(a))
corner_angles = st.one_of(
    st.just(0.0), st.just(1e-12), st.just(np.pi),
    st.floats(1e-15, 1e-6),                          # near the identity
    st.floats(-12.0, -4.0).map(lambda k: np.pi - 10.0 ** k),  # near pi
    st.floats(0.0, np.pi),
)


@st.composite
def rotvecs(draw):
    """A rotation vector with |phi| <= pi: Haar-uniform or at one of the corners."""
    if draw(st.booleans()):
        return Rotation.random(random_state=draw(seeds)).as_rotvec()
    return draw(corner_angles) * draw(axes)


def haar(seed, n=None):
    return Rotation.random(n, random_state=seed).as_matrix()


def one_line(err):
    message = str(err.value)
    assert message and "\n" not in message and len(message) < 300
    return message


# --- exp and log ----------------------------------------------------------------------

@FAST
@given(rotvecs())
def test_exp_agrees_with_scipy_and_is_a_rotation(phi):
    R = so3.exp(phi)
    assert np.abs(R - Rotation.from_rotvec(phi).as_matrix()).max() < 1e-14
    assert so3.is_rotation(R, 1e-14)


@FAST
@given(rotvecs())
def test_log_is_the_principal_branch_and_inverts_exp(phi):
    R = Rotation.from_rotvec(phi).as_matrix()
    log_R = so3.log(R)
    a = np.linalg.norm(phi)
    assert np.linalg.norm(log_R) <= np.pi + 1e-15
    assert np.abs(so3.exp(log_R) - R).max() < 1e-14
    if a < np.pi - 1e-6:  # away from pi the logarithm is unique
        assert np.allclose(log_R, phi, rtol=1e-9, atol=1e-15)
        assert np.allclose(log_R, Rotation.from_matrix(R).as_rotvec(), rtol=1e-9, atol=1e-15)
    else:  # near pi, +-pi a are both logarithms up to rounding: same axis line and angle
        assert np.linalg.norm(log_R) == pytest.approx(a, abs=1e-9)
        assert abs(abs(log_R @ phi) - a * a) < 1e-8


@FAST
@given(axes)
def test_log_at_exactly_pi_returns_the_documented_sign(axis):
    R = 2.0 * np.outer(axis, axis) - np.eye(3)  # the rotation by pi about axis
    phi = so3.log(R)
    assert np.linalg.norm(phi) == pytest.approx(np.pi, abs=1e-12)
    assert np.abs(so3.exp(phi) - R).max() < 1e-12
    assert abs(abs(phi @ axis) - np.pi) < 1e-12
    assert phi[np.argmax(np.abs(phi))] > 0


@FAST
@given(st.floats(-15.0, -6.0), axes)
def test_log_is_exact_for_tiny_angles(k, axis):
    phi = 10.0 ** k * axis
    error = so3.log(Rotation.from_rotvec(phi).as_matrix()) - phi
    assert np.linalg.norm(error) <= 1e-12 * np.linalg.norm(phi)


@FAST
@given(rotvecs())
def test_angle_is_the_norm_of_the_logarithm(phi):
    R = Rotation.from_rotvec(phi).as_matrix()
    assert so3.angle(R) == pytest.approx(Rotation.from_matrix(R).magnitude(), abs=1e-9)


# --- distance (the thesis' Lambda) ----------------------------------------------------

# checks: (6.5)
@FAST
@given(seeds, rotvecs())
def test_distance_is_two_sqrt_one_minus_cos_of_the_relative_angle(seed, phi):
    R1 = haar(seed)
    R2 = R1 @ Rotation.from_rotvec(phi).as_matrix()
    a = Rotation.from_matrix(R1.T @ R2).magnitude()
    # 2 sqrt(1 - cos a) = 2 sqrt(2) sin(a / 2), the form without cancellation at small a
    assert so3.distance(R1, R2) == pytest.approx(2.0 * np.sqrt(2.0) * np.sin(a / 2), abs=1e-12)
    if a > 1e-4:
        assert so3.distance(R1, R2) == pytest.approx(2.0 * np.sqrt(1.0 - np.cos(a)), rel=1e-9)
    assert so3.distance(R1, R2) == pytest.approx(so3.distance(R2, R1), abs=1e-14)
    assert 0.0 <= so3.distance(R1, R2) <= 2.0 * np.sqrt(2.0) + 1e-14


# --- hat and vee ----------------------------------------------------------------------

vectors = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).map(np.array)


@FAST
@given(vectors, vectors, seeds)
def test_hat_is_the_cross_product_and_vee_inverts_it(w, v, seed):
    W = so3.hat(w)
    assert np.allclose(W @ v, np.cross(w, v), rtol=1e-12, atol=1e-9)
    assert np.array_equal(W, -W.T)
    assert np.array_equal(so3.vee(W), w)
    R = haar(seed)
    assert np.allclose(so3.hat(R @ w), R @ W @ R.T, atol=1e-9 * (1 + np.abs(w).max()))


# --- Euler angles ---------------------------------------------------------------------

# checks: (4.4)
@FAST
@given(st.floats(-np.pi + 1e-9, np.pi), st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3),
       st.floats(-np.pi + 1e-9, np.pi))
def test_euler_round_trip_away_from_gimbal_lock(phi, theta, psi):
    R = so3.euler_to_rotation([phi, theta, psi])
    oracle = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    assert np.abs(R - oracle).max() < 1e-14
    e = so3.rotation_to_euler(R)

    def gap(a, b):  # angles equal modulo 2 pi (+-pi are one roll angle)
        return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi).max()

    assert gap(e, [phi, theta, psi]) <= 1e-9
    assert gap(e[::-1], Rotation.from_matrix(R).as_euler("ZYX")) <= 1e-9


@FAST
@given(seeds)
def test_euler_angles_of_any_rotation_rebuild_it(seed):
    R = haar(seed)
    assert np.abs(so3.euler_to_rotation(so3.rotation_to_euler(R)) - R).max() < 1e-13


# --- orthonormalisation ---------------------------------------------------------------

@FAST
@given(seeds, st.floats(1e-12, 0.3))
def test_projection_is_the_orthogonal_polar_factor(seed, scale):
    rng = np.random.default_rng(seed)
    R = haar(seed)
    M = R + scale * rng.normal(size=(3, 3))
    assume(np.linalg.det(M) > 1e-3)
    P = so3.project_to_so3(M)
    assert so3.is_rotation(P, 1e-13)
    S = P.T @ M  # M = P S with S symmetric positive definite: P is the nearest rotation
    assert np.allclose(S, S.T, atol=1e-12 * (1 + np.abs(M).max()))
    assert np.all(np.linalg.eigvalsh(0.5 * (S + S.T)) > 0)
    assert np.linalg.norm(M - P) <= np.linalg.norm(M - R) + 1e-12


# --- what is not a rotation is refused, in one line -----------------------------------

MAPS_OF_A_ROTATION = {
    "log": lambda R: so3.log(R),
    "angle": lambda R: so3.angle(R),
    "distance": lambda R: so3.distance(np.eye(3), R),
    "rotation_to_euler": lambda R: so3.rotation_to_euler(R),
    "check_rotation": lambda R: so3.check_rotation(R, "check_rotation: R"),
}


@FAST
@given(seeds, st.sampled_from(sorted(MAPS_OF_A_ROTATION)), st.integers(0, 2))
def test_reflections_are_refused(seed, name, mirrored_axis):
    mirror = np.eye(3)
    mirror[mirrored_axis, mirrored_axis] = -1.0
    with pytest.raises(ValueError) as err:
        MAPS_OF_A_ROTATION[name](haar(seed) @ mirror)
    message = one_line(err)
    assert message.startswith(f"{name}: R") and "a reflection, det = -1," in message


@FAST
@given(seeds, st.sampled_from(sorted(MAPS_OF_A_ROTATION)), st.floats(0.05, 10.0))
def test_matrices_far_from_so3_are_refused(seed, name, size):
    rng = np.random.default_rng(seed)
    M = haar(seed) + size * rng.normal(size=(3, 3)) / 3.0
    assume(so3.orthogonality_error(M) > 2 * so3.DRIFT_TOL)
    with pytest.raises(ValueError) as err:
        MAPS_OF_A_ROTATION[name](M)
    message = one_line(err)
    assert "not a rotation matrix (" in message and "det = " in message
    assert "||R^T R - I|| = " in message


@FAST
@given(seeds, st.sampled_from(sorted(MAPS_OF_A_ROTATION)), st.integers(0, 8),
       st.sampled_from([np.nan, np.inf, -np.inf]))
def test_non_finite_matrices_are_refused(seed, name, index, bad):
    M = haar(seed).reshape(9)
    M[index] = bad
    with pytest.raises(ValueError) as err:
        MAPS_OF_A_ROTATION[name](M.reshape(3, 3))
    assert "non-finite entries" in one_line(err)


@FAST
@given(st.sampled_from([so3.exp, so3.euler_to_rotation, so3.euler_rate_map]),
       st.integers(0, 2), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_non_finite_vectors_are_refused(fn, index, bad):
    v = np.array([0.1, 0.2, 0.3])
    v[index] = bad
    with pytest.raises(ValueError) as err:
        fn(v)
    assert "non-finite entries" in one_line(err)


@FAST
@given(st.floats(1e9 * (1 + 1e-12), 1e308), axes)
def test_rotation_vectors_too_long_to_mean_a_rotation_are_refused(a, axis):
    with pytest.raises(ValueError) as err:
        so3.exp(a * axis)
    assert "beyond 1e+09 rad" in one_line(err)


@FAST
@given(st.floats(0.0, 0.999999e9), axes)  # |a axis| may round up past 1e9 at the bound
def test_long_rotation_vectors_wrap_like_the_oracle(a, axis):
    tolerance = 1e-14 + 4e-16 * a  # the float spacing of a
    assert np.abs(so3.exp(a * axis) - Rotation.from_rotvec(a * axis).as_matrix()).max() \
        <= tolerance


shapes = st.lists(st.integers(0, 4), min_size=0, max_size=3).map(tuple).filter(
    lambda s: s not in ((3, 3), (9,)))
ALL_MAPS = dict(MAPS_OF_A_ROTATION, project_to_so3=so3.project_to_so3, vee=so3.vee,
                exp=so3.exp, hat=so3.hat, euler_to_rotation=so3.euler_to_rotation)


@FAST
@given(shapes, st.sampled_from(sorted(ALL_MAPS)))
def test_wrong_shapes_are_refused(shape, name):
    vector_map = name in ("exp", "hat", "euler_to_rotation")
    assume(not (vector_map and (shape == (3,) or shape in ((1, 3), (3, 1)))))
    with pytest.raises(ValueError) as err:
        ALL_MAPS[name](np.zeros(shape))
    assert "expected a" in one_line(err)


@FAST
@given(st.sampled_from(sorted(ALL_MAPS)),
       st.sampled_from(["abc", None, [[1.0, 2.0], [3.0]], {"R": 1}, [["x"] * 3] * 3]))
def test_non_numeric_input_is_refused(name, junk):
    with pytest.raises(ValueError) as err:
        ALL_MAPS[name](junk)
    assert "expected a" in one_line(err)
