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


# checks: (5.1) (5.2) -- ERRATA 6
def test_the_input_map_meets_thrust_and_two_torques_and_its_roll_row_is_errata_6():
    M = ft_input_map(QUAD)
    np.testing.assert_allclose(M[[0, 2, 3]], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(M[1], [QUAD.l / 2, 0.0, -QUAD.l / (2 * QUAD.d)], rtol=1e-12)


@pytest.mark.parametrize("l, d", [(0.21, 0.016), (0.3, 0.02), (0.12, 0.011)])
def test_the_closed_form_input_map_is_the_vehicle_models_and_a_parameter_of_its_system(l, d):
    """`failed_rotor_map` against the working rotors' forces of N_Q (2.8) that meet u_t,
    tau_q, tau_r (`FailedRotorQuadrotor` with the free axis tau_x); its system's (l, d) in
    the Context, and variables in its symbolic form."""
    import dataclasses

    from pydrake.symbolic import Variable

    from cvdrake.compiled import symbolic_form
    from cvdrake.controllers.fault_tolerant import FailedRotorInputMap, failed_rotor_map
    from cvdrake.vehicles import FailedRotorQuadrotor

    quad = dataclasses.replace(QUAD, l=l, d=d)
    model = FailedRotorQuadrotor(quad, failed=2, free_axis="tau_x")
    np.testing.assert_allclose(failed_rotor_map(l, d), model.N @ model.sub_inv, rtol=1e-12,
                               atol=1e-12)
    system = FailedRotorInputMap(QUAD)
    ctx = system.CreateDefaultContext()
    ctx.get_mutable_numeric_parameter(system.numbers_index).SetFromVector([l, d])
    u = np.array([14.0, 0.3, -0.2])
    system.get_input_port(0).FixValue(ctx, u)
    np.testing.assert_allclose(system.get_output_port(0).Eval(ctx), ft_input_map(quad) @ u,
                               rtol=1e-14)
    form = symbolic_form(system, parameters=True)
    assert all(isinstance(p, Variable) for p in form.parameters) and len(form.parameters) == 2
    used = form.outputs["thrust_torque"][1].GetVariables()
    assert all(used.include(p) for p in form.parameters)


def test_the_section_5_7_path_gives_relative_degree_4_4_4_and_two_internal_states():
    path = Path.graph(cos, lambda q: sin(q) + 3.0, (-5.0, 30.0))
    law = fault_tolerant_path_following(path, period=0.001)
    assert law.tfl.relative_degree == [4, 4, 4]
    assert law.tfl.internal_dimension == 2


# checks: (5.8) -- ERRATA 7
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


# checks: (5.2)
@pytest.mark.slow
def test_the_steady_spin_is_the_yaw_torque_of_a_level_hover_over_the_rotational_drag():
    # Lemma 5.6.1 on the project's own model: the Euler plant with the drag of (5.2)
    # driven through the failed rotor's map by a level hover's inputs (u_t = m g, tau_q =
    # 0, tau_r = d u_t: tau_p = 0) settles at the body rates (0, 0, d m g / k_r)
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

    from cvdrake.plants import EulerRigidBodyPlant

    body = ft_body(QUAD)
    u_t = body.m * body.g
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([u_t, 0.0, QUAD.d * u_t]))
    mix = builder.AddSystem(MatrixGain(ft_input_map(QUAD)))
    plant = builder.AddSystem(EulerRigidBodyPlant(body))
    builder.Connect(source.get_output_port(), mix.get_input_port())
    builder.Connect(mix.get_output_port(), plant.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    x0 = np.zeros(12)
    x0[3:6] = [3.0, -2.0, -10.0]  # tumbling
    plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()).SetContinuousState(x0)
    simulator.AdvanceTo(120.0)  # 20 time constants J_z / k_r
    rates = plant.GetMyContextFromRoot(simulator.get_context()).get_continuous_state_vector(
        ).CopyToVector()[3:6]
    np.testing.assert_allclose(rates, [0.0, 0.0, steady_yaw_rate(QUAD)], atol=1e-4)
    assert steady_yaw_rate(QUAD) == pytest.approx(QUAD.d * u_t / body.k_r)
