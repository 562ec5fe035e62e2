"""The family F_{R,Omega} of §8.2.1 and its relative-degree-one controller: the flow
derivatives against finite differences, A2 on a sampled neighbourhood, g' = -K g exactly
in closed loop from 179.94 deg, the first-order attitude dynamics left on g = 0."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from cvdrake import so3
from cvdrake.controllers.velocity_errors import (
    FRO_EXAMPLES,
    FROmegaController,
    check_A2,
    flow_derivatives,
)
from cvdrake.params import RigidBodyParams
from cvdrake.plants import rigid_body_state
from cvdrake.references import constant, flips
from cvdrake.diagrams.attitude import add_attitude_loop
from cvdrake.diagrams.simulation import make_simulator


@pytest.mark.parametrize("name", sorted(FRO_EXAMPLES))
def test_the_rate_along_the_flow_matches_finite_differences(name):
    g = FRO_EXAMPLES[name]
    R, R_d = so3.exp([0.4, -1.0, 0.7]), so3.exp([0.2, 0.1, -0.5])
    W, W_d, u_d = np.array([0.3, -0.2, 0.5]), np.array([-0.1, 0.4, 0.2]), np.array([0.05, -0.02, 0.1])
    W_dot = np.array([0.2, -0.3, 0.1])
    value, A, B = flow_derivatives(g, R, R_d, W, W_d, u_d)

    def along(t):
        return g(R @ so3.exp(W * t), R_d @ so3.exp(W_d * t), W + W_dot * t, W_d + u_d * t, 1.0)

    h = 1e-6
    assert np.allclose(value, along(0.0), atol=1e-15)
    assert np.abs((along(h) - along(-h)) / (2 * h) - (A + B @ W_dot)).max() < 1e-8


def test_A2_holds_for_the_first_four_and_fails_for_the_fifth_at_the_identity():
    for name in "1234":
        report = check_A2(name, samples=300)
        assert report.min_abs_det == pytest.approx(1.0) and report.singular_fraction == 0.0
    fifth = check_A2("5", samples=300)
    assert fifth.at_identity == 0.0  # B = trace(I - R^T R_d) I vanishes at R = R_d
    assert fifth.min_abs_det < 1e-12 and fifth.at_lambda < 0.01


def _fly(name, reference, seconds=10.0, K=5.0):
    body = RigidBodyParams()
    builder = DiagramBuilder()
    controller = FROmegaController(name, J=body.J, K=K)
    loop = add_attitude_loop(builder, controller, reference, vehicle=None, body=body)
    g_log = LogVectorOutput(controller.GetOutputPort("f"), builder, 0.01)
    lam_log = LogVectorOutput(controller.GetOutputPort("attitude_error"), builder, 0.01)
    state_log = LogVectorOutput(loop.state_port, builder, 0.01)
    simulator = make_simulator(builder.Build())
    context = simulator.get_mutable_context()
    loop.set_state(context, rigid_body_state(R=so3.exp([np.pi - 1e-3, 0.0, 0.0])))
    simulator.AdvanceTo(seconds)
    g = g_log.FindLog(context)
    return (g.sample_times(), g.data().T, lam_log.FindLog(context).data()[0],
            state_log.FindLog(context).data().T)


@pytest.mark.parametrize("name,reference", [("2", constant()), ("3", flips([1.0, 0, 0], 2.5))])
@pytest.mark.slow
def test_the_controller_makes_g_decay_exactly_and_recovers_from_179_94_deg(name, reference):
    t, g, lam, _ = _fly(name, reference)
    assert np.abs(g - g[0] * np.exp(-5.0 * t)[:, None]).max() <= 1e-8  # g' = -K g
    assert lam[0] > 2.8 and lam[-1] < 1e-3  # Lambda < 1e-3 within 10 s


@pytest.mark.slow
def test_on_g_zero_the_attitude_error_decays_as_exp_minus_t():
    """(2) with Omega_d = 0: on g = 0, Omega = -log E, so d/dt log E = -log E."""
    t, g, lam, state = _fly("2", constant())
    angle = np.array([np.linalg.norm(so3.log(x[:9].reshape(3, 3))) for x in state])
    i, j = np.searchsorted(t, 6.0), np.searchsorted(t, 9.0)
    assert np.abs(g[i:]).max() < 1e-9  # on the manifold g = 0
    assert angle[j] / angle[i] == pytest.approx(np.exp(-(t[j] - t[i])), rel=1e-5)


def test_the_fifth_function_cannot_be_inverted_at_the_identity():
    controller = FROmegaController("5", J=RigidBodyParams().J)
    with pytest.raises(ValueError, match="A2 fails here") as info:
        controller.law(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="unknown F_R,Omega function"):
        FROmegaController("6", J=np.eye(3))


def test_near_the_identity_example_two_is_a_linear_law_with_roots_minus_one_and_minus_K():
    """g = Omega + log E and g' = -K g give phi'' + (K + 1) phi' + K phi = 0 to first order:
    the closed loop's Jacobian at (I, 0) (central differences of the law through the
    plant) has eigenvalues -1 and -K on each axis, against (6.19)'s roots of
    s^2 + K2 s + K1; the rate gain K + 1 = 6 equals (6.19)'s K2 = 6 (`fro-noise`)."""
    body = RigidBodyParams()
    J = np.array(body.J)
    controller = FROmegaController("2", J=J, K=5.0)

    def field(z):
        phi, W = z[:3], z[3:]
        R = so3.exp(phi)
        tau = controller.torque(R, W, np.eye(3))
        return np.concatenate([so3.right_jacobian_inv(phi) @ W,
                               np.linalg.solve(J, tau - np.cross(W, J @ W))])

    h = 1e-6
    A = np.array([(field(h * e) - field(-h * e)) / (2 * h) for e in np.eye(6)]).T
    ev = np.sort(np.linalg.eigvals(A).real)
    assert ev == pytest.approx([-5.0] * 3 + [-1.0] * 3, abs=1e-6)
