import numpy as np
import pytest
from pydrake.symbolic import MakeVectorVariable
from scipy.linalg import expm

from cvdrake import so3
from cvdrake.controllers import (
    EXAMPLES,
    AlmostGlobalController,
    ErrorFunction,
    ExactCRController,
    LocalController,
    check_error_function,
    error_function,
)
from cvdrake.params import RigidBodyParams
from cvdrake.plants import rigid_body_state
from cvdrake.references import constant, flips, from_function, reference_at, sinusoid
from cvdrake.scalar import Jet
from cvdrake.scalar import sin as scalar_sin
from cvdrake.diagrams.simulation import simulate
from cvdrake.diagrams.timeseries import Logs

BODY = RigidBodyParams(J=np.array([[0.177, 0.01, 0.0], [0.01, 0.2, 0.0], [0.0, 0.0, 0.344]]))
K1 = np.diag([9.0, 7.0, 5.0])
K2 = np.diag([6.0, 5.0, 4.0])
RNG = np.random.default_rng(5)


def loop_with_logs(controller, reference, R0, Omega0, duration, period=0.005):
    """Continuous-time closed loop on the bare rigid body, with the controller's outputs
    logged every `period` s."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, Multiplexer

    from cvdrake.plants import RigidBodyPlant
    from cvdrake.references import AttitudeReference

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", RigidBodyPlant(BODY))
    ctrl = builder.AddNamedSystem("controller", controller)
    ref = builder.AddNamedSystem("reference", AttitudeReference(reference))
    builder.Connect(ref.get_output_port(0), ctrl.GetInputPort("reference"))
    for name, rows in (("R", range(9)), ("Omega", range(9, 12))):
        S = np.zeros((len(rows), 18))
        S[np.arange(len(rows)), list(rows)] = 1.0
        sel = builder.AddSystem(MatrixGain(S))
        builder.Connect(plant.get_output_port(), sel.get_input_port())
        builder.Connect(sel.get_output_port(), ctrl.GetInputPort(name))
    thrust = builder.AddSystem(ConstantVectorSource([0.0]))
    mux = builder.AddSystem(Multiplexer([1, 3]))
    builder.Connect(thrust.get_output_port(), mux.get_input_port(0))
    builder.Connect(ctrl.GetOutputPort("torque"), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), plant.get_input_port())
    logs = Logs()
    for name, size in (("f", 3), ("f_dot", 3), ("lyapunov", 1), ("attitude_error", 1),
                       ("torque", 3)):
        logs.add(builder, name, ctrl.GetOutputPort(name), [f"{name}{i}" for i in range(size)],
                 period)
    diagram = builder.Build()
    x0 = rigid_body_state(R=R0, Omega=Omega0)
    return simulate(diagram, logs, duration, initialize=lambda c: plant.GetMyMutableContextFromRoot(
        c).SetContinuousState(x0))


def linear_solution(f0, fd0, t):
    """f(t) of f'' + K2 f' + K1 f = 0."""
    M = np.block([[np.zeros((3, 3)), np.eye(3)], [-K1, -K2]])
    z0 = np.concatenate([f0, fd0])
    return np.array([expm(M * ti) @ z0 for ti in t])


# checks: (6.12)
@pytest.mark.parametrize("name,reference", [
    ("6.4.2", flips([1.0, 0.5, 0.0], 1.5, R0=so3.exp([0.0, 0.2, 0.0]))),
    ("6.4.3", flips([1.0, 0.5, 0.0], 1.5, R0=so3.exp([0.0, 0.2, 0.0]))),
    ("3", sinusoid([0.0, 1.0, 0.0], 1.2, 1.0)),
    ("8", flips([1.0, 0.5, 0.0], 1.5)),
    # log(R) - log(R_d) jumps where R_d passes a rotation by pi: keep R_d near identity
    ("9", sinusoid([0.0, 0.0, 1.0], 0.8, 1.0)),
])
@pytest.mark.slow
def test_exact_law_makes_the_error_dynamics_linear(name, reference):
    R0 = reference_at(reference, 0.0)[0] @ so3.exp([0.5, -0.3, 0.4])
    series = loop_with_logs(ExactCRController(name, J=BODY, K1=K1, K2=K2), reference, R0,
                            [0.3, -0.2, 0.1], 2.0)
    f, fd = series["f"], series["f_dot"]
    expected = linear_solution(f.data[0], fd.data[0], f.t)
    assert np.abs(expected[:, :3] - f.data).max() <= 1e-6
    assert np.abs(expected[:, 3:] - fd.data).max() <= 1e-6


# checks: (6.12)
def test_exact_law_with_a_user_defined_error_function():
    def tilted(R, R_d):  # 2 log(R_d^T R), as a skew matrix
        return so3.hat(2.0 * so3.log(R_d.T @ R))

    reference = sinusoid([0.0, 0.0, 1.0], 1.0, 0.8)
    series = loop_with_logs(ExactCRController(tilted, J=BODY, K1=K1, K2=K2), reference,
                            so3.exp([0.9, 0.0, 0.2]), [0.0, 0.0, 0.0], 2.0)
    f, fd = series["f"], series["f_dot"]
    expected = linear_solution(f.data[0], fd.data[0], f.t)
    assert np.abs(expected[:, :3] - f.data).max() <= 1e-6


# checks: (6.10) (6.23)
def test_local_closed_form_equals_the_exact_law_with_the_same_f():
    exact = ExactCRController("6.4.3", J=BODY, K1=K1, K2=K2)
    local = LocalController(J=BODY, K1=K1, K2=K2)
    worst = 0.0
    for _ in range(200):
        R_d = so3.exp(RNG.normal(size=3))
        R = R_d @ so3.exp(RNG.normal(size=3) * 0.4)
        Omega, Omega_d, u_d = RNG.normal(size=(3, 3))
        worst = max(worst, np.abs(exact.torque(R, Omega, R_d, Omega_d, u_d)
                                  - local.torque(R, Omega, R_d, Omega_d, u_d)).max())
    assert worst <= 1e-9


def _e_omega_rate(controller, R, Omega, R_d, Omega_d, u_d):
    """d/dt of e_Omega = Omega - E^T Omega_d along the closed loop, by exact Jets."""
    u = np.linalg.solve(BODY.J, controller.torque(R, Omega, R_d, Omega_d, u_d)
                        - np.cross(Omega, BODY.J @ Omega))
    s = Jet.variable(0.0)
    Rs = R @ so3.exp(np.array([s * w for w in Omega]))
    Rds = R_d @ so3.exp(np.array([s * w for w in Omega_d]))
    Os = np.array([o + s * ui for o, ui in zip(Omega, u)])
    Ods = np.array([o + s * ui for o, ui in zip(Omega_d, u_d)])
    e = Os - (Rds.T @ Rs).T @ Ods
    return np.array([x.d1 for x in e])


# checks: (6.19) -- ERRATA 14
def test_almost_global_closed_form_linearises_the_rate_error_exactly():
    ctrl = AlmostGlobalController(J=BODY, K1=K1, K2=K2)
    worst = 0.0
    for _ in range(100):
        R_d = so3.exp(RNG.normal(size=3))
        R = R_d @ so3.exp(RNG.normal(size=3) * 0.8)
        Omega, Omega_d, u_d = RNG.normal(size=(3, 3))
        E = R_d.T @ R
        e = Omega - E.T @ Omega_d
        expected = -K1 @ so3.log(E) - K2 @ e
        worst = max(worst, np.abs(_e_omega_rate(ctrl, R, Omega, R_d, Omega_d, u_d)
                                  - expected).max())
    assert worst <= 1e-9


# checks: (6.11) -- ERRATA 13
def test_printed_derivative_of_log_is_not_the_true_one_errata_13():
    ef = EXAMPLES["6.4.2"]
    R_d, R = so3.exp([0.1, 0.2, 0.3]), so3.exp([1.2, -0.4, 0.5])
    Omega, Omega_d = np.array([0.3, 1.0, -0.5]), np.array([-0.2, 0.4, 0.9])
    d = ef.flow_derivatives(R, R_d, Omega, Omega_d, np.zeros(3))
    E = R_d.T @ R
    printed = Omega - E.T @ Omega_d  # (6.9)
    true = so3.right_jacobian_inv(so3.log(E)) @ printed  # phi' = Jr^-1(phi) e_Omega
    assert np.allclose(d.f_dot, true, atol=1e-12)
    assert np.abs(d.f_dot - printed).max() > 1e-2


# checks: (6.12) (6.19) (6.23)
@pytest.mark.parametrize("make,angle", [
    (lambda: ExactCRController("6.4.3", J=BODY, K1=K1, K2=K2), 0.6),
    (lambda: LocalController(J=BODY, K1=K1, K2=K2), 0.6),
    (lambda: ExactCRController("6.4.2", J=BODY, K1=9.0, K2=6.0), 2.5),
    (lambda: AlmostGlobalController(J=BODY, K1=9.0, K2=6.0), 2.5),
], ids=["exact-6.4.3", "6.23", "exact-6.4.2", "6.19-scalar-gains"])
@pytest.mark.slow
def test_lyapunov_output_is_non_increasing_along_trajectories(make, angle):
    reference = flips([0.0, 1.0, 0.0], 1.0)
    R0 = so3.exp([angle, 0.2, 0.1])
    series = loop_with_logs(make(), reference, R0, [0.5, -0.3, 0.2], 2.5, period=0.002)
    V = series["lyapunov"].data[:, 0]
    assert V[-1] < 2e-2 * V[0]
    assert np.all(np.diff(V) <= 1e-9 * V[0])


def test_controllers_never_emit_nan_at_their_excluded_sets():
    I3 = np.eye(3)
    upside_down = so3.exp([np.pi, 0.0, 0.0])  # trace(R_d^T R) = -1
    quarter = so3.exp([np.pi / 2, 0.0, 0.0])  # Lambda = 2: det D = 0
    for ctrl, R in [(AlmostGlobalController(J=BODY), upside_down),
                    (LocalController(J=BODY), quarter),
                    (LocalController(J=BODY), upside_down),
                    (ExactCRController("6.4.3", J=BODY), quarter),
                    (ExactCRController("6.4.2", J=BODY), upside_down)]:
        tau = ctrl.torque(R, np.zeros(3), I3)
        assert np.all(np.isfinite(tau)), type(ctrl).__name__
    # (6.19) at the excluded set uses the documented logarithm: it still turns the body
    tau = AlmostGlobalController(J=BODY).torque(upside_down, np.zeros(3), I3)
    assert np.linalg.norm(tau) > 1.0


def test_error_function_checker_reports_p1_p3_and_the_invertibility_region():
    r = check_error_function("6.4.3", samples=4, angles=181)
    assert r.member and abs(r.invertible_lambda - 2.0) < 0.02
    r = check_error_function("6.4.2", samples=4, angles=181)
    assert r.member and r.invertible_angle == pytest.approx(np.pi)  # trace != -1 only
    r = check_error_function("10", samples=2, angles=19)
    assert not r.p3 and not r.member


def test_user_error_functions_are_validated():
    with pytest.raises(ValueError, match="not skew"):
        error_function(lambda R, R_d: R_d.T @ R)(so3.exp([0.1, 0, 0]), np.eye(3))
    with pytest.raises(ValueError, match="unknown error function 'x'"):
        error_function("x")
    assert isinstance(error_function(lambda R, R_d: so3.log(R_d.T @ R)), ErrorFunction)


# checks: (6.4)
def test_references_give_the_exosystem_derivatives():
    for spec in [sinusoid([1, 0, 0], np.radians(170), 0.5), flips([0, 1, 1], 2.5),
                 from_function(lambda t: so3.exp(np.array([0.3 * t, 0.2 * t * t, 0.0])))]:
        for t in [0.0, 0.7, 3.1]:
            R, Omega, u = reference_at(spec, t)
            h = 1e-6
            Rp, Op, _ = reference_at(spec, t + h)
            Rm, Om, _ = reference_at(spec, t - h)
            assert np.allclose(so3.vee(R.T @ (Rp - Rm) / (2 * h)), Omega, atol=1e-8)
            assert np.allclose((Op - Om) / (2 * h), u, atol=1e-6)
    # a user function of time gives the same Omega_d, u_d as the closed-form sinusoid
    a, A, w = np.array([1.0, 0.0, 0.0]), np.radians(170), 1.0
    by_fn = from_function(lambda t: so3.exp(a * (A * scalar_sin(w * t))))
    for t in [0.0, 1.3, 4.0]:
        for x, y in zip(reference_at(by_fn, t), reference_at(sinusoid(a, A, w), t)):
            assert np.allclose(x, y, atol=1e-12)
    with pytest.raises(ValueError, match="axis"):
        flips([0, 0, 0], 1.0)
    with pytest.raises(ValueError, match="not a rotation"):
        constant(2 * np.eye(3))


def test_controllers_convert_to_autodiff_and_the_closed_forms_to_symbolic():
    for ctrl in (ExactCRController("6.4.2", J=BODY), AlmostGlobalController(J=BODY),
                 LocalController(J=BODY)):
        ad = ctrl.ToAutoDiffXd()
        ctx = ad.CreateDefaultContext()
        ad.GetInputPort("R").FixValue(ctx, so3.exp([0.2, 0.1, 0.0]).reshape(9))
        ad.GetInputPort("Omega").FixValue(ctx, [0.1, 0.2, 0.3])
        ad.GetInputPort("reference").FixValue(ctx, np.r_[np.eye(3).reshape(9), np.zeros(6)])
        tau = ad.GetOutputPort("torque").Eval(ctx)
        assert len(tau) == 3
    for ctrl in (AlmostGlobalController(J=BODY), LocalController(J=BODY)):
        sym = ctrl.ToSymbolic()
        ctx = sym.CreateDefaultContext()
        sym.GetInputPort("R").FixValue(ctx, MakeVectorVariable(9, "r"))
        sym.GetInputPort("Omega").FixValue(ctx, MakeVectorVariable(3, "w"))
        sym.GetInputPort("reference").FixValue(ctx, np.r_[np.eye(3).reshape(9), np.zeros(6)])
        assert len(sym.GetOutputPort("torque").Eval(ctx)) == 3


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match="gain K1 must be positive definite"):
        AlmostGlobalController(J=BODY, K1=-1.0)
    with pytest.raises(ValueError, match="gain K2 must be symmetric"):
        LocalController(J=BODY, K2=[[1, 2, 0], [0, 1, 0], [0, 0, 1]])
