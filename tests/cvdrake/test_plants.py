import numpy as np
import pytest
from pydrake.symbolic import Expression, MakeVectorVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize, Sine

from cvdrake import so3
from cvdrake.params import CarParams, QuadrotorParams, RigidBodyParams
from cvdrake.plants import (
    CarPlant,
    EulerRigidBodyPlant,
    RigidBodyPlant,
    euler_state_from_rigid_body,
    rigid_body_state,
    split_rigid_body_state,
)
from cvdrake.diagrams.simulation import make_simulator

TUMBLE_BODY = RigidBodyParams(m=4.493, J=np.diag([0.177, 0.25, 0.344]))


def free_body_run(params, Omega0, duration, R0=np.eye(3)):
    plant = RigidBodyPlant(params)
    simulator = make_simulator(plant)
    context = simulator.get_mutable_context()
    plant.get_input_port().FixValue(context, np.zeros(4))
    context.SetContinuousState(rigid_body_state(R=R0, Omega=Omega0))
    simulator.AdvanceTo(duration)
    return split_rigid_body_state(context.get_continuous_state_vector().CopyToVector())


@pytest.mark.slow
def test_rotation_stays_on_so3_after_60_s_of_tumbling_at_10_rad_s():
    Omega0 = np.array([3.0, 9.0, 2.0])  # |Omega| = 9.7 rad/s, all three axes excited
    R, _, _, _ = free_body_run(TUMBLE_BODY, Omega0, 60.0)
    assert so3.orthogonality_error(R) <= 1e-9


# checks: (2.3) (2.6)
@pytest.mark.slow
def test_torque_free_body_conserves_energy_and_spatial_momentum():
    J = TUMBLE_BODY.J
    Omega0 = np.array([3.0, 9.0, 2.0])
    R0 = so3.exp([0.3, -0.7, 1.9])
    R, Omega, _, _ = free_body_run(TUMBLE_BODY, Omega0, 20.0, R0)
    E0, E = 0.5 * Omega0 @ J @ Omega0, 0.5 * Omega @ J @ Omega
    h0, h = R0 @ J @ Omega0, R @ J @ Omega
    assert abs(E - E0) / E0 <= 1e-8
    assert np.linalg.norm(h - h0) / np.linalg.norm(h0) <= 1e-8


# checks: (2.6)
def test_torque_free_axisymmetric_body_matches_the_closed_form():
    # J = diag(a, a, c): Omega3 is constant and (Omega1, Omega2) rotates at
    # lambda = (c - a) / a * Omega3.
    p = RigidBodyParams()
    a, c = p.J[0, 0], p.J[2, 2]
    Omega0 = np.array([1.0, 0.0, 4.0])
    _, Omega, _, _ = free_body_run(p, Omega0, 3.0)
    lam = (c - a) / a * Omega0[2]
    expected = np.array([np.cos(lam * 3.0), np.sin(lam * 3.0), 4.0])
    assert np.allclose(Omega, expected, atol=1e-8)


# checks: (2.7)
def test_free_fall_and_constant_thrust_have_closed_forms():
    p = RigidBodyParams()
    plant = RigidBodyPlant(p)
    simulator = make_simulator(plant)
    context = simulator.get_mutable_context()
    R0 = so3.exp([0.4, 0.0, 0.0])
    u_t = 30.0
    plant.get_input_port().FixValue(context, [u_t, 0, 0, 0])
    context.SetContinuousState(rigid_body_state(R=R0, v=[1.0, 0.0, 0.0]))
    simulator.AdvanceTo(2.0)
    _, _, chi, v = split_rigid_body_state(context.get_continuous_state_vector().CopyToVector())
    a = np.array([0, 0, p.g]) - u_t / p.m * R0[:, 2]
    assert np.allclose(v, [1.0, 0, 0] + 2.0 * a, atol=1e-9)
    assert np.allclose(chi, [2.0, 0, 0] + 0.5 * 4.0 * a, atol=1e-9)


# checks: (5.2) -- the drag terms
def test_drag_terms_of_5_2():
    p = RigidBodyParams(k_t=0.5, k_r=0.2)
    plant = RigidBodyPlant(p)
    x = rigid_body_state(Omega=[1.0, 2.0, 3.0], v=[1.0, -1.0, 2.0])
    xd = plant.dynamics(x, np.array([p.m * p.g, 0, 0, 0]))
    assert np.allclose(xd[9:12], np.linalg.solve(p.J, -np.cross([1, 2, 3], p.J @ [1, 2, 3])
                                                  - 0.2 * np.array([1, 2, 3])))
    assert np.allclose(xd[15:18], -0.5 / p.m * np.array([1.0, -1.0, 2.0]))


@pytest.mark.parametrize("plant_type", [RigidBodyPlant, EulerRigidBodyPlant])
def test_hover_is_an_equilibrium(plant_type):
    p = RigidBodyParams()
    plant = plant_type(p)
    context = plant.CreateDefaultContext()
    n = context.num_continuous_states()
    x = rigid_body_state(chi=[1.0, 2.0, -3.0]) if n == 18 else np.r_[np.zeros(6), 1, 2, -3, 0, 0, 0]
    context.SetContinuousState(x)
    plant.get_input_port().FixValue(context, [p.m * p.g, 0, 0, 0])
    assert np.abs(plant.EvalTimeDerivatives(context).CopyToVector()).max() < 1e-14


# checks: (2.3) (2.6) (2.7)
def test_linearization_at_hover_gives_the_expected_A_and_B():
    p = RigidBodyParams()
    plant = RigidBodyPlant(p)
    k = plant.orthogonality_gain
    context = plant.CreateDefaultContext()
    context.SetContinuousState(rigid_body_state())
    plant.get_input_port().FixValue(context, [p.m * p.g, 0, 0, 0])
    lin = Linearize(plant, context)
    A_expected = np.zeros((18, 18))
    # dR' = hat(dOmega) - (k/2)(dR + dR^T) at R = I
    for i in range(3):
        for j in range(3):
            A_expected[3 * i + j, 3 * i + j] -= k / 2
            A_expected[3 * i + j, 3 * j + i] -= k / 2
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1.0
        A_expected[0:9, 9 + a] = so3.hat(e).reshape(9)
    A_expected[12:15, 15:18] = np.eye(3)
    # dv' = -(u_t/m) dR e3 = -g (dR13, dR23, dR33)
    for i in range(3):
        A_expected[15 + i, 3 * i + 2] = -p.g
    B_expected = np.zeros((18, 4))
    B_expected[9:12, 1:4] = np.linalg.inv(p.J)
    B_expected[17, 0] = -1.0 / p.m
    assert np.allclose(lin.A(), A_expected, atol=1e-12)
    assert np.allclose(lin.B(), B_expected, atol=1e-12)


def _drive(plant, x0, duration, torque_amplitude=0.05):
    builder = DiagramBuilder()
    plant = builder.AddSystem(plant)
    p = plant.params
    source = builder.AddSystem(Sine(
        amplitudes=[2.0, torque_amplitude, torque_amplitude, 0.3 * torque_amplitude],
        frequencies=[1.0, 1.3, 0.7, 2.1], phases=[0.0, 0.3, 1.0, 0.2]))
    bias = builder.AddSystem(ConstantVectorSource([p.m * p.g, 0.0, 0.0, 0.0]))
    from pydrake.systems.primitives import Adder

    add = builder.AddSystem(Adder(2, 4))
    builder.Connect(source.get_output_port(0), add.get_input_port(0))
    builder.Connect(bias.get_output_port(), add.get_input_port(1))
    builder.Connect(add.get_output_port(), plant.get_input_port())
    diagram = builder.Build()
    simulator = make_simulator(diagram)
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    samples = []
    for t in np.linspace(0.5, duration, 20):
        simulator.AdvanceTo(t)
        samples.append(plant.get_output_port().Eval(plant.GetMyContextFromRoot(context)).copy())
    return samples


# checks: (4.3) (4.5)
def test_euler_model_agrees_with_the_so3_model_away_from_the_singularity():
    p = RigidBodyParams(J=np.array([[0.177, 0.01, 0.0], [0.01, 0.2, -0.005],
                                    [0.0, -0.005, 0.344]]), k_t=0.1, k_r=0.02)
    Phi0 = np.array([0.3, -0.4, 1.0])
    x_rb = rigid_body_state(R=so3.euler_to_rotation(Phi0), Omega=[0.2, -0.3, 0.5],
                            chi=[0.0, 1.0, -2.0], v=[0.5, 0.0, -0.2])
    rb = _drive(RigidBodyPlant(p), x_rb, 8.0)
    eu = _drive(EulerRigidBodyPlant(p), euler_state_from_rigid_body(x_rb), 8.0)
    worst = 0.0
    max_pitch = 0.0
    for a, b in zip(rb, eu):
        R, Omega, chi, v = split_rigid_body_state(a)
        max_pitch = max(max_pitch, abs(b[1]))
        worst = max(worst, np.abs(so3.euler_to_rotation(b[0:3]) - R).max(),
                    np.abs(b[3:6] - Omega).max(), np.abs(b[6:9] - chi).max(),
                    np.abs(b[9:12] - v).max())
    assert max_pitch < np.radians(80)  # the trajectory stays away from the singularity
    assert worst <= 1e-8


def test_euler_model_stops_with_a_clear_error_at_the_singularity():
    plant = EulerRigidBodyPlant()
    simulator = make_simulator(plant)
    context = simulator.get_mutable_context()
    plant.get_input_port().FixValue(context, [0.0, 0.0, 0.5, 0.0])
    context.SetContinuousState(np.r_[0.0, 1.4, 0.0, np.zeros(9)])
    with pytest.raises(ValueError, match=r"singularity \(theta = \+-90 deg\)"):
        simulator.AdvanceTo(5.0)
    assert np.all(np.isfinite(context.get_continuous_state_vector().CopyToVector()))


# checks: (3.1)
def test_car_follows_a_circle_of_radius_l_over_tan_steering():
    car = CarPlant(CarParams(l=0.2))
    simulator = make_simulator(car)
    context = simulator.get_mutable_context()
    delta, v, T = 0.3, 0.5, 4.0
    car.get_input_port().FixValue(context, [v, 0.0])
    context.SetContinuousState([0.0, 0.0, 0.0, delta])
    simulator.AdvanceTo(T)
    x = context.get_continuous_state_vector().CopyToVector()
    r = 0.2 / np.tan(delta)
    heading = v * T / r
    assert np.allclose(x, [r * np.sin(heading), r * (1 - np.cos(heading)), heading, delta],
                       atol=1e-9)


# checks: (3.1)
def test_car_steering_rate_integrates():
    car = CarPlant()
    context = car.CreateDefaultContext()
    car.get_input_port().FixValue(context, [0.0, 0.7])
    assert np.allclose(car.EvalTimeDerivatives(context).CopyToVector(), [0, 0, 0, 0.7])


@pytest.mark.parametrize("plant", [RigidBodyPlant(), EulerRigidBodyPlant(), CarPlant()],
                         ids=["rigid_body", "euler", "car"])
def test_diagram_with_each_plant_converts_to_autodiff_and_symbolic(plant):
    builder = DiagramBuilder()
    plant = builder.AddSystem(plant)
    n_u = plant.get_input_port().size()
    src = builder.AddSystem(ConstantVectorSource(np.linspace(0.1, 0.4, n_u)))
    builder.Connect(src.get_output_port(), plant.get_input_port())
    builder.ExportOutput(plant.get_output_port(), "state")
    diagram = builder.Build()
    rng = np.random.default_rng(3)
    ctx = diagram.CreateDefaultContext()
    x = rng.uniform(-0.5, 0.5, ctx.num_continuous_states())
    ctx.SetContinuousState(x)
    f = diagram.EvalTimeDerivatives(ctx).CopyToVector()

    ad = diagram.ToAutoDiffXd()
    ad_ctx = ad.CreateDefaultContext()
    ad_ctx.SetContinuousState(x)
    f_ad = np.array([e.value() for e in ad.EvalTimeDerivatives(ad_ctx).CopyToVector()])
    assert np.allclose(f_ad, f, atol=1e-14)

    sym = diagram.ToSymbolic()
    s_ctx = sym.CreateDefaultContext()
    xs = MakeVectorVariable(len(x), "x")
    s_ctx.SetContinuousState(xs)
    f_sym = sym.EvalTimeDerivatives(s_ctx).CopyToVector()
    env = {xs[i]: x[i] for i in range(len(x))}
    assert all(isinstance(e, Expression) for e in f_sym)
    assert np.allclose([e.Evaluate(env) for e in f_sym], f, atol=1e-12)


def test_rigid_body_state_refuses_a_reflection_and_non_finite_entries():
    R = so3.exp([0.2, -0.1, 0.7])
    assert np.allclose(rigid_body_state(R=R)[:9], R.reshape(9))
    with pytest.raises(ValueError, match=r"^rigid_body_state: R: not a rotation matrix "
                                         r"\(a reflection, det = -1,"):
        rigid_body_state(R=R @ np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"^rigid_body_state: R: not a rotation matrix "
                                         r"\(det = 1.0\d*, \|\|R\^T R - I\|\| = 0.0\d+;"):
        rigid_body_state(R=R + 1e-2 * np.eye(3))
    with pytest.raises(ValueError, match=r"^rigid_body_state: Omega has non-finite entries"):
        rigid_body_state(Omega=[0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"^v: expected a vector of length 3"):
        rigid_body_state(v=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"^rotation_to_euler: R: not a rotation matrix"):
        euler_state_from_rigid_body(np.r_[-np.eye(3).reshape(9), np.zeros(9)])


def test_params_validation_names_the_field():
    with pytest.raises(ValueError, match="RigidBodyParams.m must be a positive"):
        RigidBodyParams(m=0.0)
    with pytest.raises(ValueError, match="RigidBodyParams.J must be positive definite"):
        RigidBodyParams(J=np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="RigidBodyParams.J must be symmetric"):
        RigidBodyParams(J=[[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]])
    with pytest.raises(ValueError, match=r"RigidBodyParams.J must be 3x3 .*shape \(2, 2\)"):
        RigidBodyParams(J=np.eye(2))
    with pytest.raises(ValueError, match="triangle inequality"):
        RigidBodyParams(J=np.diag([0.1, 0.1, 1.0]))
    with pytest.raises(ValueError, match="RigidBodyParams.k_t must be a non-negative"):
        RigidBodyParams(k_t=-1.0)
    with pytest.raises(ValueError, match="CarParams.l"):
        CarParams(l=-0.2)
    with pytest.raises(ValueError, match="QuadrotorParams: hover needs"):
        QuadrotorParams(body=RigidBodyParams())  # the 4.493 kg body: ERRATA 17
    with pytest.raises(ValueError, match="RigidBodyPlant: params"):
        RigidBodyPlant(params="heavy")


def test_thesis_parameter_sets():
    rb = RigidBodyParams()
    assert rb.m == 4.493 and rb.g == 9.8
    assert np.allclose(rb.J, np.diag([0.177, 0.177, 0.344]))
    q = QuadrotorParams()
    # hover under the pwm cap of 160 with margin (ERRATA 17)
    assert q.hover_pwm() < 0.75 * q.pwm_cap
    assert q.max_rotor_force() / q.hover_rotor_force() > 1.8
    assert q.rotor_force(q.hover_pwm()) == pytest.approx(q.hover_rotor_force())
    car = CarParams()
    assert car.max_steering_deg == 27.0


def test_a_scaled_body_scales_the_mass_and_each_inertia_axis_and_stays_symmetric():
    from cvdrake.params import RigidBodyParams

    body = RigidBodyParams(J=np.array([[0.2, 0.05, 0.0], [0.05, 0.2, 0.0], [0.0, 0.0, 0.3]]))
    scaled = body.scaled(1.1, [1.2, 0.9, 1.0])
    J = np.asarray(scaled.J)
    assert scaled.m == pytest.approx(body.m * 1.1) and scaled.g == body.g
    assert np.diag(J) == pytest.approx([0.2 * 1.2, 0.2 * 0.9, 0.3])
    assert J[0, 1] == J[1, 0] == pytest.approx(0.05 * np.sqrt(1.2 * 0.9))
    assert np.array_equal(np.asarray(body.scaled().J), body.J) and body.scaled().m == body.m


# --- the body as a numeric parameter ----------------------------------------------------------

def _body_case():
    p = RigidBodyParams(m=1.7, J=np.diag([0.03, 0.04, 0.06]), g=9.81, k_t=0.2, k_r=0.01)
    R = so3.exp(np.array([0.3, -0.2, 0.5]))
    x = rigid_body_state(R=R, Omega=[0.4, -1.1, 0.7], chi=[1.0, 2.0, -3.0], v=[0.5, -0.2, 1.0])
    return p, x, np.array([20.0, 0.1, -0.05, 0.02])


def test_the_body_lives_in_the_context_and_a_changed_one_changes_the_dynamics():
    from cvdrake.plants import rigid_body_parameters

    p, x, u = _body_case()
    plant = RigidBodyPlant()
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, u)
    plant.set_body(context, p)
    assert np.array_equal(context.get_numeric_parameter(0).CopyToVector(),
                          rigid_body_parameters(p))
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    assert np.allclose(xdot, RigidBodyPlant(p).dynamics(x, u), rtol=1e-14, atol=1e-14)
    assert not np.allclose(xdot, plant.dynamics(x, u))  # the default body is another one
    with pytest.raises(ValueError, match="must be a RigidBodyParams"):
        plant.set_body(context, {"m": 1.0})


def test_the_euler_model_s_body_lives_in_its_context_too():
    from cvdrake.plants import EulerRigidBodyPlant, euler_state_from_rigid_body

    p, x, u = _body_case()
    plant = EulerRigidBodyPlant()
    context = plant.CreateDefaultContext()
    xe = euler_state_from_rigid_body(x)
    context.SetContinuousState(xe)
    plant.get_input_port(0).FixValue(context, u)
    plant.set_body(context, p)
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    assert np.allclose(xdot, EulerRigidBodyPlant(p).dynamics(xe, u), rtol=1e-14, atol=1e-14)
    assert not np.allclose(xdot, plant.dynamics(xe, u))
    # and the rates agree with the SO(3) model of the same body (Omega', chi'')
    so3 = RigidBodyPlant(p).dynamics(x, u)
    assert np.allclose(xdot[3:6], so3[9:12], atol=1e-12)
    assert np.allclose(xdot[9:12], so3[15:18], atol=1e-12)
    with pytest.raises(ValueError, match="must be a RigidBodyParams"):
        plant.set_body(context, {"m": 1.0})


def test_derivatives_with_respect_to_the_body_by_autodiff_match_closed_form_and_differences():
    """d(x')/d(m, J11, k_t) with the parameter seeded in an AutoDiffXd Context: against the
    closed form of v' = g e3 - (u_t R e3 + k_t v) / m (d/dm = (u_t R e3 + k_t v) / m^2,
    d/dk_t = -v / m) and against central differences of the float plant."""
    from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff, ExtractGradient

    from cvdrake.plants import (RIGID_BODY_PARAMETER_NAMES, RigidBodyPlant_,
                                rigid_body_parameters)

    p, x, u = _body_case()
    seeds = [RIGID_BODY_PARAMETER_NAMES.index(n) for n in ("m", "J11", "k_t")]
    base = rigid_body_parameters(p)
    plant = RigidBodyPlant_[AutoDiffXd](p)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x.astype(object) * AutoDiffXd(1.0))
    plant.get_input_port(0).FixValue(context, u.astype(object) * AutoDiffXd(1.0))
    seeded = InitializeAutoDiff(base[seeds])[:, 0]
    theta = np.array([AutoDiffXd(v) for v in base], dtype=object)
    theta[seeds] = seeded
    context.get_mutable_numeric_parameter(0).SetFromVector(theta)
    gradient = ExtractGradient(plant.EvalTimeDerivatives(context).CopyToVector())  # (18, 3)

    R, v, m = x[0:9].reshape(3, 3), x[15:18], p.m
    assert np.allclose(gradient[15:18, 0], (u[0] * R[:, 2] + p.k_t * v) / m ** 2, rtol=1e-12)
    assert np.allclose(gradient[15:18, 2], -v / m, rtol=1e-12)

    float_plant = RigidBodyPlant()
    for column, index in enumerate(seeds):
        h = 1e-6 * max(1.0, abs(base[index]))
        up, down = base.copy(), base.copy()
        up[index] += h
        down[index] -= h
        difference = (float_plant.dynamics(x, u, up)
                      - float_plant.dynamics(x, u, down)) / (2 * h)
        assert np.allclose(gradient[:, column], difference, rtol=1e-6, atol=1e-8), \
            RIGID_BODY_PARAMETER_NAMES[index]
    assert np.abs(gradient[9:12, 1]).max() > 1e-3  # J11 moves the body rates' derivative


def test_the_named_layouts_are_the_state_and_the_reference():
    from cvdrake.plants import RIGID_BODY_STATE, RIGID_BODY_STATE_NAMES, split_rigid_body_state
    from cvdrake.references import REFERENCE, REFERENCE_SIZE

    assert [name for name, _ in RIGID_BODY_STATE.fields] == ["R", "Omega", "chi", "v"]
    assert RIGID_BODY_STATE.size() == len(RIGID_BODY_STATE_NAMES) == 18
    assert RIGID_BODY_STATE_NAMES[RIGID_BODY_STATE["Omega"]] == ["Omega1", "Omega2", "Omega3"]
    assert RIGID_BODY_STATE_NAMES[RIGID_BODY_STATE["chi"]] == ["x", "y", "z"]
    x = np.arange(18.0)
    R, Omega, chi, v = split_rigid_body_state(x)
    assert np.array_equal(Omega, x[9:12]) and np.array_equal(v, x[15:18])
    assert REFERENCE.size() == REFERENCE_SIZE == 15 and REFERENCE["u_d"] == slice(12, 15)
