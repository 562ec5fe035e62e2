import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from cvdrake.compiled import compile_system
from cvdrake.params import RigidBodyParams
from cvdrake.plants import CarPlant, EulerRigidBodyPlant, RigidBodyPlant, rigid_body_state
from cvdrake.diagrams.simulation import make_simulator


def port_names(system):
    return ([system.get_input_port(i).get_name() for i in range(system.num_input_ports())],
            [system.get_output_port(i).get_name() for i in range(system.num_output_ports())])


PLANTS = {
    "rigid_body": lambda: RigidBodyPlant(RigidBodyParams(k_t=0.3, k_r=0.05)),
    "euler": lambda: EulerRigidBodyPlant(RigidBodyParams(k_t=0.3, k_r=0.05)),
    "car": lambda: CarPlant(),
}


@pytest.mark.parametrize("name", PLANTS)
def test_compiled_plant_agrees_with_python_on_random_states_and_inputs(name):
    plant = PLANTS[name]()
    compiled = compile_system(plant)
    assert port_names(compiled) == port_names(plant)
    c_py, c_cc = plant.CreateDefaultContext(), compiled.CreateDefaultContext()
    assert c_py.num_continuous_states() == c_cc.num_continuous_states()
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(500):
        x = rng.uniform(-1.2, 1.2, c_py.num_continuous_states())
        u = rng.uniform(-5, 5, plant.get_input_port().size())
        for ctx, sys_ in ((c_py, plant), (c_cc, compiled)):
            ctx.SetContinuousState(x)
            sys_.get_input_port(0).FixValue(ctx, u)
        worst = max(worst,
                    np.abs(plant.EvalTimeDerivatives(c_py).CopyToVector()
                           - compiled.EvalTimeDerivatives(c_cc).CopyToVector()).max(),
                    np.abs(plant.get_output_port().Eval(c_py)
                           - compiled.get_output_port(0).Eval(c_cc)).max())
    assert worst <= 1e-9


def test_compiled_rigid_body_simulates_like_the_python_one():
    finals = []
    for plant in (RigidBodyPlant(), compile_system(RigidBodyPlant())):
        simulator = make_simulator(plant)
        ctx = simulator.get_mutable_context()
        plant.get_input_port(0).FixValue(ctx, [40.0, 0.1, -0.2, 0.05])
        ctx.SetContinuousState(rigid_body_state(Omega=[1.0, -2.0, 0.5]))
        simulator.AdvanceTo(2.0)
        finals.append(ctx.get_continuous_state_vector().CopyToVector())
    assert np.abs(finals[0] - finals[1]).max() < 1e-8


def test_compiled_system_with_several_ports_keeps_names_and_order():
    builder = DiagramBuilder()
    car = builder.AddNamedSystem("car", CarPlant())
    body = builder.AddNamedSystem("body", RigidBodyPlant())
    builder.ExportInput(body.get_input_port(), "thrust_torque")
    builder.ExportInput(car.get_input_port(), "speed_steering_rate")
    builder.ExportOutput(car.get_output_port(), "car_state")
    builder.ExportOutput(body.get_output_port(), "body_state")
    diagram = builder.Build()
    compiled = compile_system(diagram)
    assert port_names(compiled) == port_names(diagram)
    ctx_d, ctx_c = diagram.CreateDefaultContext(), compiled.CreateDefaultContext()
    x = np.random.default_rng(1).normal(size=ctx_d.num_continuous_states())
    for ctx, s in ((ctx_d, diagram), (ctx_c, compiled)):
        ctx.SetContinuousState(x)
        s.get_input_port(0).FixValue(ctx, [1.0, 2.0, 3.0, 4.0])
        s.get_input_port(1).FixValue(ctx, [0.5, -0.1])
    assert np.allclose(diagram.EvalTimeDerivatives(ctx_d).CopyToVector(),
                       compiled.EvalTimeDerivatives(ctx_c).CopyToVector(), atol=1e-12)
    assert np.allclose(diagram.get_output_port(1).Eval(ctx_d),
                       compiled.get_output_port(1).Eval(ctx_c))


def test_discrete_systems_are_refused():
    builder = DiagramBuilder()
    zoh = builder.AddSystem(ZeroOrderHold(0.01, 2))
    src = builder.AddSystem(ConstantVectorSource([1.0, 2.0]))
    builder.Connect(src.get_output_port(), zoh.get_input_port())
    with pytest.raises(ValueError, match="only continuous-time systems"):
        compile_system(builder.Build())


def test_stateless_systems_are_refused_before_drake_would_abort():
    from cvdrake.sensors import PlanarMarker

    with pytest.raises(ValueError, match="has no state"):
        compile_system(PlanarMarker(6))


def test_a_symbolic_form_keeps_numeric_parameters_as_variables_on_request():
    from pydrake.symbolic import Evaluate

    from cvdrake.compiled import symbolic_form
    from cvdrake.plants import rigid_body_parameters

    body = RigidBodyParams(m=2.0, J=[0.1, 0.2, 0.3], k_t=0.3)
    plant = RigidBodyPlant(body)
    folded, lifted = symbolic_form(plant), symbolic_form(plant, parameters=True)
    assert len(folded.parameters) == 0
    assert [v.get_name() for v in lifted.parameters] == [f"p0[{i}]" for i in range(13)]
    assert np.array_equal(lifted.parameter_values, rigid_body_parameters(body))
    x = rigid_body_state(Omega=[0.1, 0.2, 0.3], v=[1.0, 0.0, -1.0])
    u = np.array([15.0, 0.1, 0.0, -0.1])
    other = rigid_body_parameters(RigidBodyParams(m=3.0, J=[0.2, 0.2, 0.4], k_t=0.1))
    env = dict(zip(lifted.variables, [0.0, *x, *u, *other]))
    value = np.array([Evaluate([e], env)[0, 0] for e in lifted.derivatives])
    assert np.allclose(value, plant.dynamics(x, u, other), rtol=1e-13, atol=1e-13)


def test_lifted_parameters_keep_their_zeros_as_structure_on_request():
    from cvdrake.compiled import lift_numeric_parameters
    from cvdrake.plants import RigidBodyPlant

    plant = RigidBodyPlant().ToSymbolic()
    every = lift_numeric_parameters(plant.CreateDefaultContext())
    context = plant.CreateDefaultContext()
    nonzero = lift_numeric_parameters(context, zeros_fixed=True)
    assert len(every[0]) == 13
    assert nonzero[1] == [v for v in every[1] if v != 0.0]  # m, J11, J22, J33, g
    lifted = context.get_numeric_parameter(0).CopyToVector()
    assert lifted[2].EqualTo(0.0) and not lifted[1].EqualTo(0.0)  # J12 fixed, J11 a symbol


def test_the_inverse_of_a_diagonal_inertia_is_its_reciprocals_for_every_scalar():
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

    from cvdrake.plants.rigid_body import inverse3

    J = np.diag([0.2, 0.3, 0.5])
    assert np.array_equal(inverse3(J), np.diag([5.0, 1.0 / 0.3, 2.0]))
    full = J + 0.01 * (np.ones((3, 3)) - np.eye(3))
    assert np.allclose(inverse3(full) @ full, np.eye(3), atol=1e-14)
    # with derivatives in every entry (d/dJ) the general formula: the derivative of the
    # inverse, -J^-1 dJ J^-1, also in the products' directions
    Ja = InitializeAutoDiff(J.reshape(9)).reshape(3, 3)
    inv = inverse3(Ja)
    grad = ExtractGradient(inv.reshape(9))  # d inv / d J (9 x 9)
    for k in range(9):
        dJ = np.zeros(9)
        dJ[k] = 1.0
        expected = -np.linalg.inv(J) @ dJ.reshape(3, 3) @ np.linalg.inv(J)
        assert np.allclose(grad[:, k], expected.reshape(9), atol=1e-12)
    assert isinstance(inv[0, 1], AutoDiffXd)
