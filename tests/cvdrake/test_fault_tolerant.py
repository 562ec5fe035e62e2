"""The chapter-5 controller (`cvdrake.controllers.fault_tolerant`): the failed rotor's input
map, the derivation's relative degree, the internal states and the steady spin."""

import numpy as np
import pytest

from cvdrake.controllers.fault_tolerant import (
    fault_tolerant_path_following,
    ft_body,
    ft_input_map,
    ft_model,
    internal_states,
    steady_yaw_rate,
)
from cvdrake.params import QuadrotorParams
from cvdrake.paths import Path
from cvdrake.scalar import cos, sin
from cvdrake.tfl import ControlAffineForm

QUAD = QuadrotorParams()


def test_the_input_map_meets_thrust_and_two_torques_and_its_roll_row_is_errata_6():
    M = ft_input_map(QUAD)
    np.testing.assert_allclose(M[[0, 2, 3]], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(M[1], [QUAD.l / 2, 0.0, -QUAD.l / (2 * QUAD.d)], rtol=1e-12)


def test_the_section_5_7_path_gives_relative_degree_4_4_4_and_two_internal_states():
    path = Path.graph(cos, lambda q: sin(q) + 3.0, (-5.0, 30.0))
    law = fault_tolerant_path_following(path, period=0.001)
    assert law.tfl.relative_degree == [4, 4, 4]
    assert law.tfl.internal_dimension == 2


def test_mu2_annihilates_every_input_vector_field():
    # ERRATA 7: d(mu2) g_i = 0, by central differences of `internal_states` at random states
    form = ControlAffineForm.from_system(ft_model(QUAD))
    from cvdrake.compiled import compile_expressions

    G = compile_expressions(form.G, list(form.x), name="G")
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = rng.normal(scale=0.4, size=14)
        x[12] = 16.0
        grad = np.array([(internal_states(x + h, QUAD, ft_body(QUAD))[1]
                          - internal_states(x - h, QUAD, ft_body(QUAD))[1]) / 2e-6
                         for h in 1e-6 * np.eye(14)])
        g = G(x)
        # the two terms of d(mu2) g_r cancel (1 / J_z against l / (2 J_x d)): to rounding
        assert np.abs(grad @ g).max() <= 1e-8 * (np.abs(grad) @ np.abs(g)).max()


def test_the_steady_spin_is_the_yaw_torque_of_a_level_hover_over_the_rotational_drag():
    body = ft_body(QUAD)
    assert steady_yaw_rate(QUAD) == pytest.approx(QUAD.d * body.m * body.g / body.k_r)
    # Lemma 5.6.1 with the inputs of a level hover (tau_p = tau_q = 0, tau_r = d u_t): the
    # body rates (5.17) settle at (0, 0, d m g / k_r) from anywhere
    J, k = np.diag(body.J), body.k_r
    tau = np.array([0.0, 0.0, QUAD.d * body.m * body.g])
    w = np.array([3.0, -2.0, -10.0])
    for _ in range(200000):  # 200 s of explicit Euler at 1 ms
        w = w + 1e-3 * ((np.cross(J * w, w) - k * w + tau) / J)
    np.testing.assert_allclose(w, [0.0, 0.0, steady_yaw_rate(QUAD)], atol=1e-6)
