"""docs/ERRATA.md: every item's resolution checked by an independent route, and the document
kept whole (every 'ERRATA n' cited in the repository exists in it; every test, module and
function it names exists)."""

import os
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Expression, Variable, cos, sin
from scipy.spatial.transform import Rotation

from cvdrake import so3
from cvdrake.params import QuadrotorParams, RigidBodyParams
from cvdrake.plants import EulerRigidBodyPlant, RigidBodyPlant, rigid_body_state
from cvdrake.scalar import Jet

ROOT = Path(__file__).resolve().parents[1]
ERRATA = ROOT / "docs" / "ERRATA.md"
RNG = np.random.default_rng(22)


def expr(e):
    return e if isinstance(e, Expression) else Expression(e)


def expands_to_zero(e):
    return expr(e).Expand().EqualTo(Expression(0.0))


def numeric(M, env):
    return np.array([[expr(e).Evaluate(env) for e in row] for row in np.atleast_2d(M)])


# --- 1, 2, 23: frame, thrust, the Euler model ----------------------------------------

def _symbolic_derivatives(plant, n):
    sym = plant.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    x = np.array([Variable(f"x{i}") for i in range(n)])
    u = np.array([Variable(f"u{i}") for i in range(4)])
    ctx.SetContinuousState(x)
    sym.get_input_port().FixValue(ctx, u)
    return x, u, sym.EvalTimeDerivatives(ctx).CopyToVector()


# checks: (2.7) (7.2) (7.3) (7.4) (7.7) (7.8) -- z down, ERRATA 1
def test_01_frame_is_z_down_with_thrust_along_minus_R_e3():
    p = RigidBodyParams()
    x, u, f = _symbolic_derivatives(RigidBodyPlant(p), 18)
    R = x[0:9].reshape(3, 3)
    expected = np.array([0.0, 0.0, p.g]) - (u[0] / p.m) * R[:, 2]  # (2.7), z down
    assert all(expands_to_zero(f[15 + i] - expected[i]) for i in range(3))
    # chapter 7 in the same frame: hovering needs T = -g e3, hence u_t = m g, b3d = e3
    from cvdrake.controllers.position import extract_thrust_attitude

    thrust_per_mass, R_d = extract_thrust_attitude(np.array([0.0, 0.0, -p.g]),
                                                   np.array([0.0, -1.0, 0.0]))
    assert thrust_per_mass == pytest.approx(p.g)
    assert np.allclose(R_d[:, 2], [0.0, 0.0, 1.0])
    # more thrust than weight accelerates upwards, i.e. towards negative z
    assert RigidBodyPlant(p).dynamics(rigid_body_state(), np.array([2 * p.m * p.g, 0, 0, 0]))[17] \
        == pytest.approx(-p.g)


# checks: (2.7) (4.5) -- one thrust input, ERRATA 2
def test_02_u_t_u_f_and_tau_f_are_one_total_thrust_input():
    p = RigidBodyParams(k_t=0.2)
    rb, eu = RigidBodyPlant(p), EulerRigidBodyPlant(p)
    for _ in range(20):
        Phi = RNG.uniform([-3, -1.4, -3], [3, 1.4, 3])
        x_rb = rigid_body_state(R=so3.euler_to_rotation(Phi), Omega=RNG.normal(size=3),
                                v=RNG.normal(size=3))
        x_eu = np.r_[Phi, x_rb[9:18]]
        u0, u1 = np.zeros(4), np.array([1.0, 0, 0, 0])
        d_rb = rb.dynamics(x_rb, u1)[15:18] - rb.dynamics(x_rb, u0)[15:18]
        d_eu = eu.dynamics(x_eu, u1)[9:12] - eu.dynamics(x_eu, u0)[9:12]
        assert np.allclose(d_rb, d_eu, atol=1e-15)
        assert np.allclose(d_rb, -so3.euler_to_rotation(Phi)[:, 2] / p.m, atol=1e-15)


# checks: (4.5) -- x, y rows, ERRATA 23
def test_23_euler_model_translational_rows_follow_2_7_not_the_printed_signs():
    p = RigidBodyParams()
    x, u, f = _symbolic_derivatives(EulerRigidBodyPlant(p), 12)
    S = [None] + [sin(x[i]) for i in range(3)]
    C = [None] + [cos(x[i]) for i in range(3)]
    printed = [(1 / p.m) * (C[1] * S[2] * C[3] + S[1] * S[3]) * u[0],
               (1 / p.m) * (C[1] * S[2] * S[3] - S[1] * C[3]) * u[0],
               p.g - (1 / p.m) * (C[1] * C[2]) * u[0]]
    env = {x[0]: 0.3, x[1]: -0.4, x[2]: 1.1, u[0]: 20.0}
    values = [expr(e).Evaluate(env) for e in f[9:12]]
    assert values[0] == pytest.approx(-expr(printed[0]).Evaluate(env))  # sign flipped
    assert values[1] == pytest.approx(-expr(printed[1]).Evaluate(env))
    assert values[2] == pytest.approx(expr(printed[2]).Evaluate(env))  # z row as printed
    assert abs(expr(printed[0]).Evaluate(env)) > 0.1  # the difference is not vacuous


# --- 3, 4, 5: the z-y-x chart ---------------------------------------------------------

# checks: (4.4)
def test_03_04_05_zyx_chart_rx_row_and_r33():
    phi, theta, psi = Variable("phi"), Variable("theta"), Variable("psi")
    R = so3.euler_to_rotation(np.array([phi, theta, psi], dtype=object))
    product = so3.rot_z(psi) @ so3.rot_y(theta) @ so3.rot_x(phi)
    assert all(expands_to_zero(a - b) for a, b in zip(R.ravel(), product.ravel()))
    assert expands_to_zero(R[2, 2] - cos(theta) * cos(phi))  # ERRATA 5
    env = {phi: 0.7, theta: -0.3, psi: 2.0}
    oracle = Rotation.from_euler("ZYX", [2.0, -0.3, 0.7]).as_matrix()
    assert np.allclose(numeric(R, env), oracle, atol=1e-15)
    # the printed third row of R_x, (1, S, C), and the printed R33 = C_theta S_phi are not
    # rotations
    Rx_printed = np.array([[1, 0, 0], [0, np.cos(0.7), -np.sin(0.7)], [1, np.sin(0.7),
                                                                       np.cos(0.7)]])
    assert so3.orthogonality_error(Rx_printed) > 0.5
    R_printed = oracle.copy()
    R_printed[2, 2] = np.cos(-0.3) * np.sin(0.7)
    assert so3.orthogonality_error(R_printed) > 0.1
    assert np.array_equal(so3.rot_x(0.7)[2], [0.0, np.sin(0.7), np.cos(0.7)])


# --- 6, 7: the failed rotor -----------------------------------------------------------

# checks: (2.6) (5.1) (5.2) -- ERRATA 6
def test_06_failed_rotor_roll_torque_and_the_gyroscopic_term():
    from cvdrake.vehicles.models import quadrotor_matrix

    l, d = Variable("l"), Variable("d")
    f1, f3, f4 = Variable("f1"), Variable("f3"), Variable("f4")
    u_t, tau_x, _, tau_z = quadrotor_matrix(l, d)[:, [0, 2, 3]] @ np.array([f1, f3, f4])
    assert expands_to_zero(tau_x * d - (l / 2) * (u_t * d - tau_z))  # tau_x = (l/2)(u_t - tau_z/d)
    assert not expands_to_zero(tau_x * d - (u_t * d - tau_z))  # printed: without l/2
    # x4' = -((Jz - Jy)/Jx) x5 x6 + tau_p/Jx: the Euler equation (2.6), row 1
    p = RigidBodyParams(J=np.diag([0.177, 0.25, 0.344]))
    x, u, f = _symbolic_derivatives(RigidBodyPlant(p), 18)
    Jx, Jy, Jz = np.diag(p.J)
    assert expands_to_zero(f[9] - (-(Jz - Jy) / Jx * x[10] * x[11] + u[1] / Jx))


def test_07_mu2_annihilates_the_input_vector_fields_of_5_4():
    Jx, Jz, l, d = Variable("Jx"), Variable("Jz"), Variable("l"), Variable("d")
    x = [None] + [Variable(f"x{i}") for i in range(1, 15)]
    # input vector fields of (5.4): u_r enters x4' with -l/(2 Jx d) and x6' with 1/Jz,
    # u_q only x5', u_d only x14'
    fields = [{4: -l / (2 * Jx * d), 6: 1 / Jz}, {5: Expression(1.0)}, {14: Expression(1.0)}]

    def annihilates(mu):  # d(mu) g = 0 for every field, at random parameter values
        env = {Jx: 0.0347, Jz: 0.0605, l: 0.21, d: 0.016}
        for k in range(1, 15):
            env[x[k]] = RNG.normal()
        return all(abs(sum(mu.Differentiate(x[k]) * c for k, c in g.items()).Evaluate(env))
                   < 1e-12 for g in fields)

    assert annihilates(x[4] / Jz + l * x[6] / (2 * Jx * d))
    assert not annihilates(-(-x[4]) / Jz - l * x[6] / (2 * Jx * d))  # (5.8) as printed
    assert annihilates(Expression(x[3]))  # mu1 = x3


# --- 8, 9: the paths of §4.5 and §5.7 --------------------------------------------------

def test_08_the_chosen_spline_coefficients_are_the_stated_ones():
    from cvdrake.analysis.relative_degree import SPLINE_COEFFICIENTS

    item = _items()[8]
    stated = re.search(r"\(a0, a1, a2, a3, a4\) = \(([^)]*)\)", item).group(1)
    assert tuple(float(v) for v in stated.split(",")) == SPLINE_COEFFICIENTS
    a0, a1, a2, a3, a4 = SPLINE_COEFFICIENTS
    y1 = np.linspace(-2.0, 12.0, 200)  # a graph y2 = p(y1): regular everywhere
    slope = a1 + 2 * a2 * y1 + 3 * a3 * y1**2 + 4 * a4 * y1**3
    assert np.all(np.isfinite(slope))


def test_09_the_implicit_form_of_5_7_vanishes_on_the_curve():
    lam = Variable("lambda")
    y = [lam, cos(lam), sin(lam) + 3.0]
    assert expands_to_zero(y[1] - cos(y[0]))
    assert expands_to_zero(y[2] - sin(y[0]) - 3.0)
    assert not expands_to_zero(y[2] + sin(y[0]) - 3.0)  # printed "+ sin"


# --- 10: the tailsitter's right flap ---------------------------------------------------

# checks: (2.11) (2.14) -- ERRATA 10
def test_10_the_right_flap_moves_the_torques_and_the_map_is_invertible():
    from cvdrake.vehicles.models import Tailsitter

    ts = Tailsitter()
    p = ts.params
    u = np.array([2.0, 2.5, 0.1, -0.05])  # f_r, f_l, delta_r, delta_l
    J = ExtractGradient(np.asarray(ts.map(InitializeAutoDiff(u).reshape(-1))))
    v_r2 = p.slipstream_gain() * u[0]
    assert J[1, 2] == pytest.approx(p.p_x * v_r2)  # d tau_x / d delta_r
    assert J[3, 2] == pytest.approx(-p.p_z * v_r2)  # d tau_z / d delta_r
    assert np.linalg.matrix_rank(J) == 4
    printed = J.copy()
    printed[:, 2] = 0.0  # delta_l printed twice: delta_r does nothing
    assert np.linalg.matrix_rank(printed) == 3


# --- 11, 12: the outer loops -----------------------------------------------------------

# checks: (7.8) -- ERRATA 11
def test_11_desired_attitude_columns_normalised_b1d_and_the_heading_condition():
    from cvdrake.controllers.position import extract_thrust_attitude

    for _ in range(50):
        T = RNG.normal(size=3) * 5.0
        v_d = RNG.normal(size=3) * 3.0
        _, R_d = extract_thrust_attitude(T, v_d)
        b3d = -T / np.linalg.norm(T)
        b1d = np.cross(b3d, v_d) / np.linalg.norm(np.cross(b3d, v_d))
        assert np.allclose(R_d, np.column_stack([b1d, np.cross(b3d, b1d), b3d]), atol=1e-12)
        assert so3.is_rotation(R_d, 1e-12)
    T = np.array([0.0, 0.0, -9.8])
    _, R_d = extract_thrust_attitude(T, np.array([1.0, 0.0, 0.0]))  # <v_d, b3d> = 0: fine
    assert so3.is_rotation(R_d, 1e-12)
    with pytest.raises(ValueError, match="parallel"):
        extract_thrust_attitude(T, np.array([0.0, 0.0, 2.0]))  # v_d parallel to b3d


def test_12_second_derivative_of_f_z_and_the_thrust_that_solves_it():
    m, g, r33 = 1.65, 9.8, 0.9
    z0, dz0, u_t, u_z = 0.4, -0.7, 18.0, 1.3
    f, df, ddf = np.sin, np.cos, lambda z: -np.sin(z)
    # z(t) with z'' = g - r33 u_t / m (z down); Jet gives d2/dt2 f(z(t)) exactly
    z_dd = g - r33 * u_t / m
    z = Jet(z0, dz0, z_dd)
    assert z.sin().d2 == pytest.approx(ddf(z0) * dz0**2 + df(z0) * z_dd, abs=1e-14)
    assert z.sin().d2 != pytest.approx(ddf(z0) * dz0 + df(z0) * z_dd)  # printed f'' z'
    # solving d2/dt2 f_z = u_z for u_t in the z-down frame
    u_t = (m / r33) * (g - (u_z - ddf(z0) * dz0**2) / df(z0))
    z = Jet(z0, dz0, g - r33 * u_t / m)
    assert z.sin().d2 == pytest.approx(u_z, abs=1e-12)
    assert f(z0) == pytest.approx(z.sin().v)


# --- 13: the derivative of log --------------------------------------------------------

def test_13_derivative_of_log_is_the_inverse_right_jacobian_not_omega():
    from pydrake.autodiffutils import AutoDiffXd

    t = AutoDiffXd(0.0, [1.0])
    for phi, Omega, printed_holds in [
        (np.array([0.4, -1.0, 0.8]), np.array([0.3, 0.5, -0.2]), False),
        (np.array([0.4, -1.0, 0.8]), np.array([0.8, -2.0, 1.6]), True),  # parallel to phi
        (np.zeros(3), np.array([0.3, 0.5, -0.2]), True),  # at R = I
    ]:
        R0 = so3.exp(phi)
        rate = np.array([e.derivatives()[0] for e in
                         so3.log(R0 @ so3.exp(np.array([t * w for w in Omega])))])
        assert np.allclose(rate, so3.right_jacobian_inv(phi) @ Omega, atol=1e-12)
        assert np.allclose(rate, Omega, atol=1e-12) == printed_holds


# --- 16: det D of (6.23) --------------------------------------------------------------

def test_16_det_D_is_4_cos_theta_one_plus_cos_theta():
    for R in Rotation.random(200, random_state=16).as_matrix():
        th = Rotation.from_matrix(R).magnitude()
        D = np.trace(R) * np.eye(3) - R.T
        assert np.linalg.det(D) == pytest.approx(4 * np.cos(th) * (1 + np.cos(th)), abs=1e-12)
    quarter = so3.exp([0.0, np.pi / 2, 0.0])
    assert np.linalg.det(np.trace(quarter) * np.eye(3) - quarter.T) == pytest.approx(0, abs=1e-15)
    assert so3.distance(np.eye(3), quarter) == pytest.approx(2.0)


# --- 17, 18: the quadrotor's numbers --------------------------------------------------

# checks: (2.9) -- ERRATA 17
def test_17_the_printed_pwm_map_cannot_hover_4_493_kg_and_the_chosen_set_can():
    q = QuadrotorParams()
    kgf = q.rotor_force(200.0) / 9.80665, q.rotor_force(160.0) / 9.80665
    assert kgf[0] == pytest.approx(1.259, abs=1e-3) and kgf[1] == pytest.approx(0.825, abs=1e-3)
    hover_kgf_4493 = 4.493 / 4
    assert np.sqrt((hover_kgf_4493 - 0.053) / 3.0153e-5) == pytest.approx(188.4, abs=0.1)
    assert q.body.m == pytest.approx(1.65)
    assert q.hover_pwm() == pytest.approx(109.2, abs=0.1)
    assert 4 * q.max_rotor_force() / (q.body.m * q.body.g) == pytest.approx(2.0, abs=0.05)


def test_18_arm_length_and_drag_ratio_are_stated_where_they_are_used():
    q = QuadrotorParams()
    readme = (ROOT / "README.md").read_text()
    assert f"l = {q.l:g} m" in readme and f"d = {q.d:g} m" in readme
    assert f"l = {q.l:g} m" in _items()[18] and f"d = {q.d:g} m" in _items()[18]


# --- the document itself --------------------------------------------------------------

ITEM_HEADING = re.compile(r"^### (\d+)\. ", re.M)
TEST_REF = re.compile(r"`(tests/[\w/]+\.py)::(test_\w+)`")
CODE_REF = re.compile(r"`((?:cvdrake|diagrams|analysis)/[\w/]+\.py)(?:::(\w+))?`")
CITATION = re.compile(r"ERRATA\s+(\d+(?:\s*[-\u2013]\s*\d+)?(?:\s*,\s*\d+(?:\s*[-\u2013]\s*\d+)?)*)")


def _items():
    text = ERRATA.read_text()
    heads = list(ITEM_HEADING.finditer(text))
    return {int(h.group(1)): text[h.start():(heads[k + 1].start() if k + 1 < len(heads)
                                               else len(text))]
            for k, h in enumerate(heads)}


def _cited_numbers():
    cited = {}
    paths = []
    for folder, subfolders, files in os.walk(ROOT):
        subfolders[:] = [d for d in subfolders if not (d.startswith(".") or d == "build"
                                                        or d.endswith(".egg-info"))]
        paths += [Path(folder) / f for f in files if f.endswith((".py", ".md", ".toml"))]
    for path in paths:
        if path == ERRATA:
            continue
        for match in CITATION.finditer(path.read_text(errors="replace")):
            for part in match.group(1).split(","):
                ends = [int(v) for v in re.split(r"[-\u2013]", part)]
                for n in range(ends[0], ends[-1] + 1):
                    cited.setdefault(n, set()).add(str(path.relative_to(ROOT)))
    return cited


def test_the_errata_cite_the_thesis_and_number_their_items_in_order():
    text = ERRATA.read_text()
    assert "Nonlinear and Geometric Controllers for Rigid Body Vehicles" in text[:1500]
    numbers = sorted(_items())
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) >= 22


def test_every_errata_citation_in_the_repository_exists():
    items = _items()
    cited = _cited_numbers()
    assert cited, "no citation found: the citation pattern is broken"
    missing = {n: sorted(files) for n, files in cited.items() if n not in items}
    assert not missing


@pytest.mark.parametrize("field", ["Printed", "Corrected", "Derivation", "Code", "Tests"])
def test_every_item_has_every_field(field):
    lacking = [n for n, body in _items().items() if f"**{field}:**" not in body]
    assert not lacking


def test_24_on_g_zero_the_corrected_transport_gives_d_log_E_equal_minus_log_E():
    from cvdrake.controllers.velocity_errors import fro_function

    R_d = so3.exp([0.1, 0.2, -0.3])
    R = R_d @ so3.exp([0.8, -0.4, 0.3])
    W_d = np.array([0.5, -1.0, 0.7])
    E = R_d.T @ R

    def log_rate(W):
        h = 1e-6
        logs = [so3.log((R_d @ so3.exp(W_d * t)).T @ (R @ so3.exp(W * t))) for t in (h, -h)]
        return (logs[0] - logs[1]) / (2 * h)

    corrected = E.T @ W_d - so3.log(E)  # g = 0 for the project's example 2
    printed = E @ W_d - so3.log(E)
    assert np.allclose(fro_function("2")(R, R_d, corrected, W_d, 1.0), 0.0, atol=1e-14)
    assert np.abs(log_rate(corrected) + so3.log(E)).max() < 1e-8
    assert np.abs(log_rate(printed) + so3.log(E)).max() > 0.5  # the printed one is not


def test_every_test_an_item_names_exists():
    missing = []
    for n, body in _items().items():
        tests = TEST_REF.findall(body)
        if not tests:
            missing.append((n, "no test named"))
        for file, name in tests:
            path = ROOT / file
            if not path.exists() or not re.search(rf"^def {name}\(", path.read_text(), re.M):
                missing.append((n, f"{file}::{name}"))
    assert not missing


def test_every_module_and_function_an_item_names_exists():
    missing = []
    for n, body in _items().items():
        code = body[body.index("**Code:**"):body.index("**Tests:**")]
        refs = CODE_REF.findall(code)
        if not refs:
            missing.append((n, "no code named"))
        for file, name in refs:
            path = ROOT / file
            if not path.exists():
                missing.append((n, file))
            elif name and not re.search(rf"^\s*(def|class) {name}\b|^{name} = ", path.read_text(),
                                        re.M):
                missing.append((n, f"{file}::{name}"))
    assert not missing
