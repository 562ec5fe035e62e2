import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import MakeVectorVariable

from cvdrake import so3
from cvdrake.params import QuadrotorParams, TailsitterParams
from cvdrake.plants import rigid_body_state
from cvdrake.vehicles import (
    AllocatorSystem,
    FailedRotorQuadrotor,
    InputMapSystem,
    Quadrotor,
    Satellite,
    Tailsitter,
    Underwater,
    quadrotor_matrix,
    quadrotor_matrix_inverse,
)

RNG = np.random.default_rng(11)
# a state with water/air speed: tilted, moving along -b3 and sideways
MOVING = rigid_body_state(R=so3.exp([0.2, -0.1, 0.4]), v=[0.3, -0.8, -1.5])

MODELS = {
    "satellite": (Satellite(max_thrust=100.0, max_torque=2.0), None),
    "quadrotor": (Quadrotor(), None),
    "quadrotor-3rotor": (FailedRotorQuadrotor(), None),
    "quadrotor-3rotor-tau_x": (FailedRotorQuadrotor(failed=4, free_axis="tau_x"), None),
    "underwater": (Underwater(), MOVING),
    "tailsitter": (Tailsitter(), None),
    "tailsitter-free-stream": (Tailsitter(free_stream=True), MOVING),
}


def random_feasible_inputs(model, n):
    lo = np.where(np.isfinite(model.lower), model.lower, -10.0)
    hi = np.where(np.isfinite(model.upper), model.upper, 10.0)
    return RNG.uniform(lo + 0.02 * (hi - lo), hi - 0.02 * (hi - lo), size=(n, model.num_inputs))


@pytest.mark.parametrize("key", MODELS)
def test_round_trip_map_of_allocation_on_random_feasible_requests(key):
    model, x = MODELS[key]
    worst_u = worst_rb = 0.0
    for u in random_feasible_inputs(model, 300):
        u_rb = model.map(u, x)
        u_back = model.allocate(u_rb, x)
        worst_u = max(worst_u, np.abs(u_back - u).max())
        worst_rb = max(worst_rb, np.abs(model.map(u_back, x) - u_rb).max())
        result = model.allocation(u_rb, x)
        assert result.feasible, result.violations
        assert np.allclose(result.achieved, u_rb, atol=1e-9)
    assert worst_rb <= 1e-9
    assert worst_u <= 1e-9


@pytest.mark.parametrize("key", MODELS)
def test_autodiff_jacobian_of_each_map_matches_finite_differences(key):
    model, x = MODELS[key]
    u0 = random_feasible_inputs(model, 1)[0]
    u_ad = InitializeAutoDiff(u0).reshape(-1)
    J = ExtractGradient(np.asarray(model.map(u_ad, x)))
    h = 1e-6
    fd = np.column_stack([(model.map(u0 + h * e, x) - model.map(u0 - h * e, x)) / (2 * h)
                          for e in np.eye(model.num_inputs)])
    assert np.allclose(J, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
    if x is not None:  # and in the state (speed dependence)
        x_ad = InitializeAutoDiff(x).reshape(-1)
        Jx = ExtractGradient(np.asarray(model.map(u0, x_ad)))
        fdx = np.column_stack([(model.map(u0, x + h * e) - model.map(u0, x - h * e)) / (2 * h)
                               for e in np.eye(18)])
        assert np.allclose(Jx, fdx, atol=1e-5 * max(1.0, np.abs(fdx).max()))


# checks: (2.8)
def test_quadrotor_matrix_is_2_8_and_invertible():
    N = quadrotor_matrix(0.21, 0.016)
    assert N.tolist() == [[1, 1, 1, 1], [0, -0.21, 0, 0.21], [-0.21, 0, 0.21, 0],
                          [0.016, -0.016, 0.016, -0.016]]
    assert abs(np.linalg.det(N)) > 1e-6
    assert np.allclose(quadrotor_matrix_inverse(0.21, 0.016), np.linalg.inv(N), rtol=1e-14,
                       atol=1e-12)


# checks: (5.1) -- ERRATA 6
def test_failed_rotor_2_is_5_1_and_its_reachable_set():
    q = QuadrotorParams()
    l, d = q.l, q.d
    model = FailedRotorQuadrotor(q, failed=2)
    assert model.input_names == ("f1", "f3", "f4")
    assert np.allclose(model.N, [[1, 1, 1], [0, 0, l], [-l, l, 0], [d, d, -d]])  # (5.1)
    for f in random_feasible_inputs(model, 100):
        u_t, tau_x, _, tau_z = model.map(f)
        # ERRATA 6: tau_x = l f4 = (l/2)(u_t - tau_z/d); equivalently tau_z = d(u_t - 2 tau_x/l)
        assert tau_x == pytest.approx(0.5 * l * (u_t - tau_z / d), abs=1e-12)
        assert model.reachability_residual(model.map(f)) == pytest.approx(0.0, abs=1e-12)
    hover = np.array([q.body.m * q.body.g, 0.0, 0.0, 0.0])
    result = model.allocation(hover)
    assert not result.feasible
    assert any("off the reachable subspace" in v for v in result.violations)
    # the honoured components (u_t, tau_x, tau_y) are met, tau_z follows the subspace
    assert np.allclose(model.map(model.allocate(hover))[:3], hover[:3])


def test_failed_rotor_free_axis_must_determine_the_forces():
    with pytest.raises(ValueError, match="tau_y cannot be the free axis"):
        FailedRotorQuadrotor(failed=2, free_axis="tau_y")
    with pytest.raises(ValueError, match="failed rotor must be 1..4"):
        FailedRotorQuadrotor(failed=5)


def test_infeasible_requests_are_reported_not_hidden():
    quad = Quadrotor()
    r = quad.allocation([15.0, 3.0, 0.0, 0.0])  # a roll torque no positive force can give
    assert not r.feasible and any("f2 =" in v and "outside" in v for v in r.violations)
    assert np.all(r.inputs >= quad.lower) and np.all(r.inputs <= quad.upper)

    tail = Tailsitter()
    m_g = tail.body.m * tail.body.g
    r = tail.allocation([m_g, 0.5, 0.0, 0.0])  # roll torque beyond the flaps
    assert not r.feasible and any("delta_" in v and "deg" in v for v in r.violations)
    assert np.all(np.abs(r.inputs[2:]) <= np.radians(TailsitterParams().max_flap_deg) + 1e-12)
    assert r.achieved[1] < 0.5

    uw = Underwater()
    r = uw.allocation([40.0, 0.0, 0.0, 0.2], MOVING)
    assert not r.feasible and any("no yaw torque" in v for v in r.violations)
    assert r.achieved[3] == 0.0
    still = rigid_body_state()
    r = uw.allocation([0.0, 0.1, 0.0, 0.0], still)
    assert not r.feasible and any("no water flow" in v for v in r.violations)
    with pytest.raises(ValueError, match="needs the rigid body state"):
        uw.allocation([0.0, 0.1, 0.0, 0.0])


def test_underwater_map_has_rank_3():
    uw = Underwater()
    x = MOVING
    J = ExtractGradient(np.asarray(uw.map(InitializeAutoDiff(np.array([30.0, 0.1, -0.1]))
                                          .reshape(-1), x)))
    assert np.linalg.matrix_rank(J) == 3
    assert np.allclose(J[3], 0.0)


# checks: (2.10)-(2.14) -- ERRATA 10
def test_tailsitter_map_is_thrust_and_aerodynamic_plus_propeller_torque():
    from pydrake.symbolic import Expression, Variable

    def ev(e, env):
        return (e if isinstance(e, Expression) else Expression(e)).Evaluate(env)

    p = TailsitterParams()
    f_r, f_l, d_r, d_l = (Variable(n) for n in ("f_r", "f_l", "delta_r", "delta_l"))
    u_rb = Tailsitter(p).map(np.array([f_r, f_l, d_r, d_l]))
    # (2.11)-(2.13) written out, zero free stream: v_s^2 = 2 f_s / (rho A)
    v_l2, v_r2 = 2 * f_l / (p.rho * p.prop_disk_area), 2 * f_r / (p.rho * p.prop_disk_area)
    aero = [(p.k_x + p.p_x * d_l) * v_l2 + (p.k_x + p.p_x * d_r) * v_r2,
            p.k_y * v_l2 - p.k_y * v_r2,
            (p.k_z + p.p_z * d_l) * v_l2 - (p.k_z + p.p_z * d_r) * v_r2]
    prop = [0.0, p.l * (f_r - f_l), p.kappa * (f_r - f_l)]
    expected = [f_l + f_r] + [a + b for a, b in zip(aero, prop)]  # (2.13), (2.10), (2.14)
    rng = np.random.default_rng(10)
    for _ in range(20):
        env = dict(zip((f_r, f_l, d_r, d_l), rng.uniform([0, 0, -0.5, -0.5], [5, 5, 0.5, 0.5])))
        for got, want in zip(u_rb, expected):
            assert ev(got, env) == pytest.approx(ev(want, env), rel=1e-12, abs=1e-15)
    env = {f_r: 2.1, f_l: 1.7, d_r: 0.15, d_l: -0.1}
    # the propeller part alone (2.12): what is left once the flaps' and wing's terms go
    rest = [ev(u_rb[1 + i] - aero[i], env) for i in range(3)]
    assert np.allclose(rest, [0.0, p.l * (2.1 - 1.7), p.kappa * (2.1 - 1.7)], atol=1e-15)
    assert abs(rest[1]) > 0.04  # the propeller torque is not vacuous here
    # with free stream the slipstream adds the body velocity's v_by^2 + max(0, v_bz)^2
    u = np.array([2.1, 1.7, 0.15, -0.1])
    x = MOVING
    R, v = x[:9].reshape(3, 3), x[15:18]
    vb = R.T @ v
    e = vb[1] ** 2 + max(0.0, vb[2]) ** 2
    c = 2 / (p.rho * p.prop_disk_area)
    vl2, vr2 = c * u[1] + e, c * u[0] + e
    want = [u[0] + u[1],
            (p.k_x + p.p_x * u[3]) * vl2 + (p.k_x + p.p_x * u[2]) * vr2,
            p.k_y * (vl2 - vr2) + p.l * (u[0] - u[1]),
            (p.k_z + p.p_z * u[3]) * vl2 - (p.k_z + p.p_z * u[2]) * vr2 + p.kappa * (u[0] - u[1])]
    assert np.allclose(Tailsitter(p, free_stream=True).map(u, x), want, rtol=1e-12, atol=1e-15)
    assert e > 0.1  # MOVING has a sideways body speed


@pytest.mark.parametrize("key", ["quadrotor", "underwater", "tailsitter-free-stream"])
def test_map_and_allocator_systems_match_the_functions_and_convert(key):
    model, x = MODELS[key]
    u = random_feasible_inputs(model, 1)[0]
    for system, inp, expected in ((InputMapSystem(model), u, model.map(u, x)),
                                  (AllocatorSystem(model), model.map(u, x), u)):
        ctx = system.CreateDefaultContext()
        system.get_input_port(0).FixValue(ctx, inp)
        if model.needs_state:
            system.GetInputPort("state").FixValue(ctx, x)
        assert np.allclose(system.get_output_port(0).Eval(ctx), expected, atol=1e-9)
        system.ToAutoDiffXd()
        sym = system.ToSymbolic()
        s_ctx = sym.CreateDefaultContext()
        sym.get_input_port(0).FixValue(s_ctx, MakeVectorVariable(len(inp), "u"))
        if model.needs_state:
            sym.GetInputPort("state").FixValue(s_ctx, x)
        assert len(sym.get_output_port(0).Eval(s_ctx)) == len(expected)


# The numbers of a vehicle's parameter set are a numeric parameter of the systems built on
# it: another value in the Context gives what a system built on that value gives.
_OTHER_NUMBERS = {
    "quadrotor": dict(l=0.25, d=0.02, pwm_offset_kgf=0.06, pwm_gain_kgf=3.2e-5, pwm_cap=170.0,
                      motor_speed_per_pwm=4.5),
    "quadrotor-3rotor": dict(l=0.18, d=0.012),
    "quadrotor-3rotor-tau_x": dict(l=0.18, d=0.012),
    "underwater": dict(rho=1000.0, lift_slope=2.5, rudder_arm=0.35, max_fin_deg=20.0),
    "tailsitter": dict(rho=1.2, l=0.1, kappa=0.012, k_y=-1e-4, p_x=2e-4, max_flap_deg=25.0),
    "tailsitter-free-stream": dict(prop_disk_area=0.015, k_z=4e-5, p_z=1.2e-4),
}


@pytest.mark.parametrize("key", _OTHER_NUMBERS)
def test_a_models_numbers_in_the_context_act_like_a_model_built_on_them(key):
    import dataclasses

    model, x = MODELS[key]
    other = model.with_params(dataclasses.replace(model.params, **_OTHER_NUMBERS[key]))
    u = random_feasible_inputs(other, 1)[0]
    for cls, inp in ((InputMapSystem, u), (AllocatorSystem, other.map(u, x))):
        reference, system = cls(other), cls(model)
        outputs = []
        for sys_, numbers in ((reference, None), (system, other.params.numbers()),
                              (system, None)):
            ctx = sys_.CreateDefaultContext()
            if numbers is not None:
                ctx.get_mutable_numeric_parameter(sys_.numbers_index).SetFromVector(numbers)
            sys_.get_input_port(0).FixValue(ctx, inp)
            if model.needs_state:
                sys_.GetInputPort("state").FixValue(ctx, x)
            outputs.append(sys_.get_output_port(0).Eval(ctx))
        assert np.allclose(outputs[1], outputs[0], rtol=1e-12, atol=1e-12), cls.__name__
        assert not np.allclose(outputs[2], outputs[0], rtol=1e-6, atol=0), cls.__name__


def test_the_quadrotors_torque_has_the_arm_as_a_variable_and_its_derivative():
    """tau_x = l (f4 - f2) of (2.8): the symbolic form keeps l a variable, AutoDiffXd on
    the numeric parameter gives d tau_x / d l = f4 - f2."""
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.symbolic import Variable

    from cvdrake.compiled import symbolic_form

    model = Quadrotor()
    f = np.array([4.0, 3.5, 4.2, 4.6])
    form = symbolic_form(InputMapSystem(model), parameters=True)
    names = QuadrotorParams.number_names()
    arm = form.parameters[names.index("l")]
    assert isinstance(arm, Variable)
    tau_x = form.outputs["thrust_torque"][1]
    assert arm in tau_x.GetVariables()
    system = InputMapSystem(model).ToAutoDiffXd()
    ctx = system.CreateDefaultContext()
    numbers = model.params.numbers()
    seeded = [AutoDiffXd(v, [1.0 if n == "l" else 0.0]) for n, v in zip(names, numbers)]
    ctx.get_mutable_numeric_parameter(system.numbers_index).SetFromVector(seeded)
    system.get_input_port(0).FixValue(ctx, [AutoDiffXd(v, [0.0]) for v in f])
    out = system.get_output_port(0).Eval(ctx)
    assert out[1].value() == pytest.approx(0.21 * (f[3] - f[1]), rel=1e-14)
    assert out[1].derivatives()[0] == pytest.approx(f[3] - f[1], rel=1e-14)


def test_numbers_round_trip_and_a_parameter_set_of_its_own_numbers_is_itself():
    from pydrake.systems.framework import LeafSystem

    from cvdrake.params import CarParams, UnderwaterParams, declare_numbers, numbers_in

    for params in (QuadrotorParams(), UnderwaterParams(), TailsitterParams(), CarParams()):
        numbers = params.numbers()
        assert len(numbers) == len(params.number_names()) > 0
        doubled = params.with_numbers(2.0 * numbers)
        assert np.array_equal(doubled.numbers(), 2.0 * numbers)
        assert doubled.numbers() is not params.numbers()
        system = LeafSystem()
        index = declare_numbers(system, float, params)
        ctx = system.CreateDefaultContext()
        assert numbers_in(ctx, index, params) is params
        ctx.get_mutable_numeric_parameter(index).SetFromVector(2.0 * numbers)
        assert np.array_equal(numbers_in(ctx, index, params).numbers(), 2.0 * numbers)
    with pytest.raises(ValueError, match="QuadrotorParams.with_numbers: 8 numbers"):
        QuadrotorParams().with_numbers([1.0])
