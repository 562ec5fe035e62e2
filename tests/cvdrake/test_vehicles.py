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
