import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.symbolic import Evaluate, MakeVectorVariable
from scipy.spatial.transform import Rotation

from cvdrake import so3

RNG = np.random.default_rng(20261213)


def random_rotvecs(n, rng=RNG):
    """n rotation vectors: a third uniform, a third within 1e-6 of angle 0, a third within
    1e-6 of angle pi (and a few exactly at 0 and pi)."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    uniform = Rotation.random(n, random_state=rng).as_rotvec()
    small = axes * 10.0 ** rng.uniform(-12, -6, size=(n, 1))
    near_pi = axes * (np.pi - 10.0 ** rng.uniform(-12, -6, size=(n, 1)))
    out = np.concatenate([uniform, small, near_pi])[:n]
    k = n // 3
    out[k:2 * k] = small[: k]
    out[2 * k:] = near_pi[: n - 2 * k]
    return out


def ad_vector(x):
    return InitializeAutoDiff(np.asarray(x, dtype=float)).reshape(-1)


def jacobian(f, x):
    y = np.asarray(f(ad_vector(x)), dtype=object).reshape(-1)
    return ExtractGradient(y)


def numeric_jacobian(f, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)).reshape(-1) - np.asarray(f(x - e)).reshape(-1)) / (2 * h))
    return np.column_stack(cols)


# --- hat / vee / adj ------------------------------------------------------------------

def test_hat_is_cross_product_and_vee_inverts_it():
    for _ in range(100):
        w, v = RNG.normal(size=3), RNG.normal(size=3)
        assert np.allclose(so3.hat(w) @ v, np.cross(w, v), atol=1e-15)
        assert np.allclose(so3.vee(so3.hat(w)), w, atol=0)
        assert np.allclose(so3.hat(w), -so3.hat(w).T)


# checks: (2.5)
def test_adjoint_maps_body_to_spatial_rates():
    for R in Rotation.random(50, random_state=RNG).as_matrix():
        w = RNG.normal(size=3)
        assert np.allclose(so3.adj(R, so3.hat(w)), so3.hat(so3.adj(R, w)), atol=1e-14)
        assert np.allclose(so3.adj(R, w), R @ w)


def test_bad_shapes_are_refused_with_the_argument_name():
    with pytest.raises(ValueError, match="w: expected a vector of length 3"):
        so3.hat([1.0, 2.0])
    with pytest.raises(ValueError, match="R: expected a 3x3 matrix"):
        so3.log(np.eye(2))
    with pytest.raises(ValueError, match="adj"):
        so3.adj(np.eye(3), np.zeros(4))


# --- exp / log against scipy on 10^4 rotations ------------------------------------------

def test_exp_log_euler_agree_with_scipy_on_ten_thousand_rotations():
    rotvecs = random_rotvecs(10_002)
    ref = Rotation.from_rotvec(rotvecs)
    mats = ref.as_matrix()
    ref_euler = ref.as_euler("ZYX")[:, ::-1]  # (phi, theta, psi)
    worst_exp = worst_log = worst_euler = worst_rt = 0.0
    for phi, R, e in zip(rotvecs, mats, ref_euler):
        worst_exp = max(worst_exp, np.abs(so3.exp(phi) - R).max())
        worst_log = max(worst_log, np.abs(so3.log(R) - phi).max())
        worst_euler = max(worst_euler, np.abs(so3.euler_to_rotation(e) - R).max())
        worst_rt = max(worst_rt, np.abs(so3.exp(so3.log(R)) - R).max())
    assert worst_exp < 1e-14
    # near pi the rotation vector is conditioned by the input's rounding (1e-16 / |pi - a|
    # is not amplified: the axis comes from the symmetric part of R)
    assert worst_log < 1e-9
    assert worst_euler < 1e-14
    assert worst_rt < 1e-14


def test_log_is_exact_near_identity_and_near_pi():
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    for a in [1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 0.05, 0.2]:
        phi = so3.log(Rotation.from_rotvec(a * axis).as_matrix())
        assert np.allclose(phi, a * axis, rtol=1e-12, atol=0)
    for delta in [1e-12, 1e-9, 1e-6, 1e-3]:
        a = np.pi - delta
        phi = so3.log(so3.exp(a * axis))
        assert np.linalg.norm(phi) == pytest.approx(a, abs=1e-9)
        assert np.allclose(phi / np.linalg.norm(phi), axis, atol=1e-9)


def test_log_at_exactly_pi_has_a_documented_sign():
    for axis in np.eye(3).tolist() + [[0.6, 0.8, 0.0], [0.0, -0.6, 0.8], [-1, -1, -1]]:
        axis = np.array(axis, dtype=float) / np.linalg.norm(axis)
        R = 2.0 * np.outer(axis, axis) - np.eye(3)  # rotation by pi
        phi = so3.log(R)
        assert np.linalg.norm(phi) == pytest.approx(np.pi, abs=1e-15)
        assert np.allclose(so3.exp(phi), R, atol=1e-14)
        assert phi[np.argmax(np.abs(phi))] > 0  # the component of largest magnitude is > 0


angles = st.one_of(
    st.floats(0.0, np.pi),
    st.floats(0.0, 1e-6),
    st.floats(np.pi - 1e-6, np.pi),
)
unit_axes = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)


@settings(max_examples=400, deadline=None)
@given(angles, unit_axes)
def test_exp_log_round_trip_property(a, axis):
    axis = np.array(axis) / np.linalg.norm(axis)
    R = Rotation.from_rotvec(a * axis).as_matrix()
    phi = so3.log(R)
    assert np.linalg.norm(phi) <= np.pi + 1e-15
    assert np.allclose(so3.exp(phi), R, atol=1e-14)
    if a < np.pi - 1e-6:  # away from pi the logarithm is unique
        assert np.allclose(phi, a * axis, atol=1e-10)


# --- derivatives (AutoDiffXd) ---------------------------------------------------------

@pytest.mark.parametrize("scale", [0.0, 1e-8, 1e-3, 0.7, 2.0, 3.0, np.pi - 1e-4])
def test_autodiff_derivative_of_exp_is_the_right_jacobian(scale):
    axis = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    phi = scale * axis
    # d/d(eps) exp(phi + eps) = exp(phi) hat(Jr(phi) eps)
    J_ad = jacobian(lambda p: so3.exp(p), phi)  # 9 x 3
    R = so3.exp(phi)
    Jr = so3.right_jacobian(phi)
    expected = np.column_stack([(R @ so3.hat(Jr[:, i])).reshape(9) for i in range(3)])
    assert np.allclose(J_ad, expected, atol=1e-12)
    if scale > 1e-6:
        assert np.allclose(J_ad, numeric_jacobian(so3.exp, phi), atol=1e-8)


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-4, 0.5, 1.7, 2.9, np.pi - 1e-5])
def test_autodiff_derivative_of_log_is_the_inverse_right_jacobian(scale):
    axis = np.array([-0.2, 0.9, 0.4]) / np.linalg.norm([-0.2, 0.9, 0.4])
    phi = scale * axis
    R = so3.exp(phi)
    # d/d(eps) log(R exp(eps)) at eps = 0 is Jr(phi)^-1 (the law phi' = Jr^-1 Omega)
    J_ad = jacobian(lambda e: so3.log(R @ so3.exp(e)), np.zeros(3))
    assert np.allclose(J_ad, so3.right_jacobian_inv(phi), atol=1e-10)
    assert np.allclose(so3.right_jacobian_inv(phi) @ so3.right_jacobian(phi), np.eye(3),
                       atol=1e-12)
    fd = numeric_jacobian(lambda e: so3.log(R @ so3.exp(e)), np.zeros(3), h=1e-7)
    assert np.allclose(J_ad, fd, atol=1e-6)


def test_log_derivative_in_the_matrix_entries_matches_finite_differences():
    R0 = Rotation.from_rotvec([0.4, -1.1, 2.0]).as_matrix()
    J_ad = jacobian(lambda r: so3.log(r.reshape(3, 3)), R0.reshape(9))
    fd = numeric_jacobian(lambda r: so3.log(r.reshape(3, 3)), R0.reshape(9))
    assert np.allclose(J_ad, fd, atol=1e-7)


# --- Expression -----------------------------------------------------------------------

def test_exp_and_log_evaluate_symbolically():
    p = MakeVectorVariable(3, "p")
    R_sym = so3.exp(p)
    for phi in [np.array([0.3, -0.2, 1.1]), np.array([1e-5, 0.0, 2e-5])]:
        env = {p[i]: phi[i] for i in range(3)}
        R_num = np.array([[e.Evaluate(env) for e in row] for row in R_sym])
        assert np.allclose(R_num, so3.exp(phi), atol=1e-15)
    r = MakeVectorVariable(9, "r")
    log_sym = so3.log(r.reshape(3, 3))
    for phi in [np.array([0.3, -0.2, 1.1]), np.array([1e-5, 0.0, 2e-5])]:
        Rn = so3.exp(phi).reshape(9)
        env = {r[i]: Rn[i] for i in range(9)}
        assert np.allclose([e.Evaluate(env) for e in log_sym], phi, atol=1e-12)


# --- distance, projection -------------------------------------------------------------

# checks: (6.5)
def test_distance_is_the_thesis_lambda():
    for a in np.linspace(0, np.pi, 13):
        R = so3.exp([0.0, a, 0.0])
        assert so3.distance(np.eye(3), R) == pytest.approx(2 * np.sqrt(1 - np.cos(a)), abs=1e-14)
        assert so3.angle(R) == pytest.approx(a, abs=1e-12)
    assert so3.distance(np.eye(3), so3.exp([np.pi / 2, 0, 0])) == pytest.approx(2.0)


def test_projection_to_so3_is_nearest_and_differentiable():
    R = Rotation.from_rotvec([0.2, 0.3, -0.4]).as_matrix()
    M = R + 1e-3 * RNG.normal(size=(3, 3))
    P = so3.project_to_so3(M)
    assert so3.is_rotation(P, 1e-14)
    # nearest: no rotation nearby is closer (sample)
    for _ in range(200):
        Q = P @ so3.exp(1e-3 * RNG.normal(size=3))
        assert np.linalg.norm(M - P) <= np.linalg.norm(M - Q) + 1e-15
    # AutoDiff path (Newton polar iteration) agrees and its derivative matches FD
    P_ad = so3.project_to_so3(InitializeAutoDiff(M.reshape(9)).reshape(3, 3))
    assert np.allclose(ExtractValue(P_ad.reshape(9)).reshape(3, 3), P, atol=1e-14)
    fd = numeric_jacobian(lambda m: so3.project_to_so3(m.reshape(3, 3)), M.reshape(9))
    assert np.allclose(ExtractGradient(P_ad.reshape(9)), fd, atol=1e-7)
    # a reflection goes to the nearest rotation, not to the reflection
    assert so3.is_rotation(so3.project_to_so3(np.diag([1.0, 1.0, -1.0])))
    with pytest.raises(ValueError, match="rank"):
        so3.project_to_so3(np.zeros((3, 3)))


def test_check_rotation_names_the_argument_its_det_and_its_orthogonality_error():
    assert np.allclose(so3.check_rotation(np.eye(3)), np.eye(3))
    assert so3.check_rotation(np.eye(3).reshape(9)).shape == (3, 3)
    with pytest.raises(ValueError, match=r"^R_d: not a rotation matrix \(det = 8, "
                                         r"\|\|R\^T R - I\|\| = 5.2; tolerance 1e-06\)$"):
        so3.check_rotation(2 * np.eye(3), "R_d")
    with pytest.raises(ValueError, match=r"^R: not a rotation matrix \(a reflection, det = -1, "
                                         r"\|\|R\^T R - I\|\| = 0;"):
        so3.check_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="^R: non-finite entries"):
        so3.check_rotation(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"^R0: expected a 3x3 matrix, got shape \(4,\)$"):
        so3.check_rotation(np.zeros(4), "R0")
    with pytest.raises(ValueError, match="^R0: expected a 3x3 matrix of numbers"):
        so3.check_rotation([["a", "b", "c"]] * 3, "R0")
    # the value of an AutoDiffXd matrix is checked and the matrix comes back unchanged
    R_ad = InitializeAutoDiff(so3.exp([0.1, 0.2, 0.3]).reshape(9)).reshape(3, 3)
    assert so3.check_rotation(R_ad) is not None and so3.check_rotation(R_ad).dtype == object
    with pytest.raises(ValueError, match="det = -1"):
        so3.check_rotation(-R_ad)
    with pytest.raises(TypeError, match="symbolic"):
        so3.check_rotation(MakeVectorVariable(9, "r"))


@pytest.mark.parametrize("call", [
    lambda R: so3.log(R), lambda R: so3.angle(R), lambda R: so3.rotation_to_euler(R),
    lambda R: so3.distance(np.eye(3), R), lambda R: so3.distance(R, np.eye(3)),
], ids=["log", "angle", "rotation_to_euler", "distance_R2", "distance_R1"])
def test_maps_expecting_a_rotation_refuse_reflections_and_far_matrices(call):
    R = so3.exp([0.4, -0.3, 1.2])
    for bad in (-R, R @ np.diag([1.0, -1.0, 1.0]), 1.1 * R, R + 0.2 * np.triu(np.ones((3, 3))),
                np.zeros((3, 3))):
        with pytest.raises(ValueError, match=r"not a rotation matrix \(.*det = "):
            call(bad)
    with pytest.raises(ValueError, match="non-finite"):
        call(np.where(np.eye(3) > 0, np.inf, R))
    # an integrated attitude drifts off SO(3) by the integrator's error: still accepted
    drifted = R + 1e-4 * RNG.normal(size=(3, 3))
    assert np.all(np.isfinite(np.asarray(call(drifted), dtype=float)))
    # AutoDiffXd passes unchecked (the derivative paths are not slowed)
    call(InitializeAutoDiff(R.reshape(9)).reshape(3, 3))


def test_log_refuses_reflections():
    # diag(1, 1, -1) has trace 1 and a zero skew part: the formulas alone would return the
    # rotation vector of a quarter turn or zero
    with pytest.raises(ValueError, match="^log: R: not a rotation matrix \\(a reflection"):
        so3.log(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="^log: R: not a rotation matrix"):
        so3.log(-np.eye(3))


def test_exp_and_euler_maps_refuse_non_finite_input():
    for f, name in ((so3.exp, "phi"), (so3.euler_to_rotation, "euler"),
                    (so3.euler_rate_map, "euler")):
        for bad in ([np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]):
            with pytest.raises(ValueError, match=f"^{name}: non-finite entries"):
                f(bad)
    with pytest.raises(ValueError, match="non-finite"):
        so3.project_to_so3(np.full((3, 3), np.nan))


# --- Euler angles ---------------------------------------------------------------------

def test_euler_round_trips_and_gimbal_lock_convention():
    for e in Rotation.random(500, random_state=RNG).as_euler("ZYX")[:, ::-1]:
        R = so3.euler_to_rotation(e)
        assert np.allclose(so3.rotation_to_euler(R), e, atol=1e-12)
    for theta in [np.pi / 2, -np.pi / 2]:
        R = so3.euler_to_rotation([0.7, theta, -0.4])
        e = so3.rotation_to_euler(R)
        assert e[2] == 0.0 and e[1] == pytest.approx(theta)
        assert np.allclose(so3.euler_to_rotation(e), R, atol=1e-15)


# checks: (4.4)
def test_errata_4_and_5_rotation_entries():
    phi, theta, psi = 0.3, -0.5, 1.2
    R = so3.euler_to_rotation([phi, theta, psi])
    assert np.allclose(R, so3.rot_z(psi) @ so3.rot_y(theta) @ so3.rot_x(phi))
    assert so3.rot_x(phi)[2].tolist() == pytest.approx([0.0, np.sin(phi), np.cos(phi)])
    assert R[2, 2] == pytest.approx(np.cos(theta) * np.cos(phi))


# checks: (4.1) (4.2)
def test_rate_map_is_the_derivative_of_the_euler_chart():
    for _ in range(50):
        e = RNG.uniform([-3, -1.4, -3], [3, 1.4, 3])
        Omega = RNG.normal(size=3)
        R = so3.euler_to_rotation(e)
        # d/dt Phi(R exp(t hat Omega)) at t = 0 by AutoDiff
        t = AutoDiffXd(0.0, [1.0])
        Phi_t = so3.rotation_to_euler(R @ so3.exp(np.array([t * w for w in Omega])))
        rates = np.array([p.derivatives()[0] for p in Phi_t])
        assert np.allclose(rates, so3.euler_rate_map(e) @ Omega, atol=1e-10)


def test_rate_map_refuses_the_singularity():
    with pytest.raises(ValueError, match="singularity"):
        so3.euler_rate_map([0.1, np.pi / 2, 0.0])


def test_euler_functions_are_symbolic():
    v = MakeVectorVariable(3, "e")
    M = so3.euler_rate_map(v)
    R = so3.euler_to_rotation(v)
    e = np.array([0.2, 0.4, -0.9])
    env = {v[i]: e[i] for i in range(3)}
    assert np.allclose(Evaluate(M, env), so3.euler_rate_map(e))
    assert np.allclose(Evaluate(R, env), so3.euler_to_rotation(e))
