import numpy as np
import pytest

from cvdrake.analysis.cascade import cascade_spectrum, hover_cascade, simulate_offset
from cvdrake.analysis.linearize import period_map
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, make_simulator, prime_sample_holds


def _settled(w_o):
    diagram, cascade, init = hover_cascade(w_o)
    sim = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
    ctx = sim.get_mutable_context()
    init(ctx)
    prime_sample_holds(diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.5)
    return diagram, ctx


def test_the_period_map_is_the_derivative_of_the_sampled_flow():
    """AutoDiffXd through the whole cascade against central differences of float runs."""
    diagram, ctx = _settled(2.0)
    lin = period_map(diagram, ctx, 0.01)
    n_c = ctx.num_continuous_states()
    rng = np.random.default_rng(0)
    v = np.zeros(lin.A.shape[0])
    v[:n_c] = rng.normal(size=n_c) * 1e-3

    def flow(dx):
        sim = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
        c = sim.get_mutable_context()
        c.SetTimeStateAndParametersFrom(ctx)
        c.SetContinuousState(ctx.get_continuous_state_vector().CopyToVector() + dx[:n_c])
        sim.Initialize()
        sim.AdvanceTo(ctx.get_time() + 0.01)
        return np.concatenate([c.get_continuous_state_vector().CopyToVector()] + [
            c.get_discrete_state(i).CopyToVector() for i in range(c.num_discrete_state_groups())])

    h = 1e-3
    fd = (flow(h * v) - flow(-h * v)) / (2 * h)
    full = lin.basis @ lin.A @ np.linalg.pinv(lin.basis) @ v  # no SO(3) reduction here
    assert np.allclose(full, fd, atol=1e-5 * np.max(np.abs(fd)))


@pytest.mark.slow
def test_cascade_at_hover_is_stable_and_is_lost_below_three():
    nominal = cascade_spectrum(2.0)
    assert nominal["stable"] and np.all(nominal["slowest"].real < 0)
    assert not cascade_spectrum(10.0 / 2.0)["stable"]
    # and in simulation: the same two points, from 0.2 m off the hover point
    assert simulate_offset(2.0) < 1e-6
    assert simulate_offset(10.0 / 2.0) > 0.05


def test_the_hover_equilibrium_s_coordinates_round_trip_and_its_step_is_the_period_map():
    from cvdrake.analysis.cascade import HoverEquilibrium

    eq = HoverEquilibrium()
    n = len(eq.keep)
    assert len(eq.offsets) == 5  # the body's R and four held samples of R or R_d
    rng = np.random.default_rng(1)
    z = rng.normal(size=n) * 1e-3
    assert np.abs(eq.reduced_of(eq.state_of(z)) - z).max() < 1e-12
    assert np.abs(eq.step(np.zeros(n))).max() < 1e-9  # an equilibrium, clocks left out
    z = rng.normal(size=n) * 1e-6
    linear = eq.A @ z
    assert np.abs(eq.step(z) - linear).max() <= 1e-4 * np.abs(linear).max()


@pytest.mark.slow
def test_the_sampled_lyapunov_check_certifies_a_set_inside_the_simulated_region():
    from cvdrake.analysis.cascade import cascade_lyapunov

    report = cascade_lyapunov(samples=200, workers=1, batch=100)
    V, dV = np.array(report["V"]), np.array(report["dV"])
    c = report["c_star"]
    assert 1e-4 < c < 10.0  # measured 0.0097 on 10^4 samples
    assert (dV[V < c] < 0).all() and not (dV[V >= c] < 0).all()
    assert report["violations"] == int(np.sum(~(dV < 0)))
    # near the equilibrium V decreases as the linear map says (dV = -|z|^2)
    small = V < 1e-5
    assert small.any() and (dV[small] < 0).all()
    # inside what simulations recover from (every start within 60 deg): far inside
    box, alone = report["sampled_extent"]["bounding_box"], report["sampled_extent"]["alone"]
    assert 0.0 < alone["attitude_deg"] <= box["attitude_deg"] < 60.0
    assert 0.0 < alone["position_m"] <= box["position_m"] < 1.0


def test_the_period_map_s_eigenvalues_move_with_the_mass_as_autodiff_says():
    """d(mu)/dm of the hover cascade's slowest eigenvalues: AutoDiffXd in the mass (a
    numeric parameter of the plant's Context) along central differences of the state,
    against central differences in the mass of AutoDiffXd period maps (an independent
    route). The two slowest are alike in x and y (a repeated eigenvalue)."""
    from cvdrake.analysis.cascade import hover_mass_sensitivity
    from cvdrake.analysis.linearize import period_map
    from cvdrake.controllers.position import OUTER_PERIOD

    s = hover_mass_sensitivity(count=3)
    ctx, group = s["context"], s["group"]
    m = ctx.get_numeric_parameter(group).GetAtIndex(0)
    assert m == pytest.approx(1.65)  # the quadrotor's mass: the group found is the body's
    h = 1e-4 * m
    eigenvalues = []
    for sign in (1.0, -1.0):
        shifted = ctx.Clone()
        shifted.get_mutable_numeric_parameter(group).SetAtIndex(0, m + sign * h)
        eigenvalues.append(np.linalg.eigvals(period_map(
            s["diagram"], shifted, OUTER_PERIOD, so3_offsets=s["so3_offsets"]).A))
    for mu, dmu in zip(s["mu"], s["dmu_dm"]):
        ends = [e[np.argmin(np.abs(e - mu))] for e in eigenvalues]
        finite = (ends[0] - ends[1]) / (2.0 * h)
        assert abs(dmu) > 1e-3  # the mass moves them
        assert dmu == pytest.approx(finite, rel=1e-3, abs=1e-6)


def test_rotation_blocks_stay_inside_their_state_groups():
    from cvdrake.analysis.cascade import rotation_blocks

    # a group ending in a flag of 1 and zeros, then a group holding the identity: scanned
    # as one vector the flag and the identity's first entries pass for a rotation
    flag_group = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    x = np.concatenate([flag_group, np.eye(3).reshape(9), [2.0]])
    assert rotation_blocks(x) == (3,)  # the false one, which hides the true one
    assert rotation_blocks(x, [7, 10]) == (7,)
    with pytest.raises(ValueError, match="groups of 16 entries for a state of 17"):
        rotation_blocks(x, [7, 9])
