"""The registries of vehicles and attitude laws: a new vehicle or law is one registration
call away from every part that uses them (vehicle block, attitude loop, Lyapunov check)."""

import numpy as np
import pytest

from cvdrake.controllers import (
    GAIN_K1,
    GAIN_K2,
    AttitudeLaw,
    attitude_law,
    law_names,
    law_spec,
    register_law,
    unregister_law,
)
from cvdrake.controllers.attitude import AlmostGlobalController
from cvdrake.params import RigidBodyParams
from pydrake.systems.framework import DiagramBuilder

from cvdrake.plants import RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.references import constant
from cvdrake.scalar import as_vector
from cvdrake.so3 import distance, exp
from cvdrake.vehicles import (
    Satellite,
    VehicleModel,
    VehicleSpec,
    register_vehicle,
    unregister_vehicle,
    vehicle_model,
    vehicle_names,
    vehicle_spec,
)
from cvdrake.diagrams.attitude import (
    add_attitude_loop,
    build_attitude_loop,
)
from cvdrake.diagrams.simulation import simulate
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import make_vehicle


class ToyThrusterBody(VehicleModel):
    """A toy vehicle: thrust and torques through a fixed invertible mixing matrix, limited."""

    name = "toy-thrusters"
    params_class = RigidBodyParams
    actuator_chain = ("allocation by the inverse mixing matrix, clipped", "four thrusters")
    reachable = "all of U_RB inside the thruster limits"
    hover_notes = "toy vehicle with four mixed thrusters"
    input_names = ("a", "b", "c", "d")
    input_units = ("N", "N", "N", "N")
    M = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0],
                  [0.0, 0.0, 0.1, 0.3]])

    def __init__(self, params=None, *, limit=100.0):
        self.params = self.body = params or RigidBodyParams()
        self.lower, self.upper = np.full(4, -limit), np.full(4, limit)

    def map(self, u, x=None):
        return self.M @ as_vector(u, 4, "toy input")

    def allocate(self, u_rb, x=None):
        return np.linalg.inv(self.M) @ as_vector(u_rb, 4, "thrust_torque")


def _toy_law(*, J, K1, K2):
    """A toy law: (6.19) with doubled damping."""
    return AlmostGlobalController(J=J, K1=K1, K2=2.0 * np.asarray(K2))


_TOY_PARAMETERS = {"K1": GAIN_K1, "K2": GAIN_K2}


@pytest.fixture
def toy_vehicle():
    register_vehicle(VehicleSpec(ToyThrusterBody, options={"limit": 100.0}))
    yield "toy-thrusters"
    unregister_vehicle("toy-thrusters")


@pytest.fixture
def toy_law():
    register_law(AttitudeLaw("toy-damped", build=_toy_law, summary="(6.19), K2 doubled",
                             parameters=_TOY_PARAMETERS))
    yield "toy-damped"
    unregister_law("toy-damped")


@pytest.mark.slow
def test_a_toy_vehicle_and_a_toy_law_fly_with_registration_calls_only(toy_vehicle, toy_law):
    assert toy_vehicle in vehicle_names() and toy_law in law_names()
    vehicle = make_vehicle(toy_vehicle)
    assert vehicle.model.actuator_chain[0].startswith("allocation")
    controller = attitude_law(toy_law, J=vehicle.body, K1=16.0, K2=4.0)
    assert np.allclose(controller.K2, 8.0 * np.eye(3))  # (s + 4)^2: critically damped
    builder = DiagramBuilder()
    loop = add_attitude_loop(builder, controller, constant(), vehicle=vehicle,
                             thrust=vehicle.body.m * vehicle.body.g)
    logs = Logs()
    logs.add(builder, "state", loop.state_port, RIGID_BODY_STATE_NAMES, 0.01)
    diagram = builder.Build()
    x0 = rigid_body_state(R=exp([0.6, -0.3, 0.2]))
    series = simulate(diagram, logs, 4.0, initialize=lambda c: loop.set_state(c, x0))
    R = series["state"].data[:, :9].reshape(-1, 3, 3)
    assert distance(np.eye(3), R[0]) > 0.5 and distance(np.eye(3), R[-1]) < 1e-3
    # the toy law also closes the continuous loop around the bare body
    bare = build_attitude_loop(attitude_law(toy_law, J=np.diag([0.2, 0.25, 0.3])), constant(),
                               vehicle=None, body=RigidBodyParams(J=np.diag([0.2, 0.25, 0.3])))
    assert bare.diagram.num_input_ports() == 0
    # the same law in the continuous loop around the bare body, and in the Lyapunov check
    from cvdrake.analysis.lyapunov import candidates, check_attitude_candidate

    assert toy_law in candidates()
    report = check_attitude_candidate(toy_law, samples=300)
    assert report.violations.size == 0 and report.max_v_dot < 0


def test_unregistered_names_are_gone_and_refused(toy_vehicle, toy_law):
    unregister_vehicle(toy_vehicle)
    unregister_law(toy_law)
    with pytest.raises(ValueError, match="unknown vehicle 'toy-thrusters'; available: "):
        make_vehicle(toy_vehicle)
    with pytest.raises(ValueError, match="unknown attitude law 'toy-damped'; available: "):
        attitude_law(toy_law, J=np.eye(3))
    register_vehicle(VehicleSpec(ToyThrusterBody, options={"limit": 100.0}))  # for teardown
    register_law(AttitudeLaw("toy-damped", build=_toy_law, summary="again",
                             parameters=_TOY_PARAMETERS))


def test_registration_refuses_duplicates_and_incomplete_descriptions(toy_vehicle):
    with pytest.raises(ValueError, match="registered twice"):
        register_vehicle(VehicleSpec(ToyThrusterBody))
    with pytest.raises(ValueError, match="registered twice"):
        register_law(AttitudeLaw("6.19", build=_toy_law, summary="dup"))

    class Nameless(ToyThrusterBody):
        hover_notes = ""

    with pytest.raises(ValueError, match="lacks 'hover_notes'"):
        VehicleSpec(Nameless)
    with pytest.raises(ValueError, match="VehicleModel subclass"):
        VehicleSpec(dict)
    with pytest.raises(ValueError, match="has no option bogus"):
        vehicle_model(toy_vehicle, bogus=1)


@pytest.mark.parametrize("name", vehicle_names())
def test_every_registered_vehicle_describes_itself(name):
    spec = vehicle_spec(name)
    model = spec.build()
    assert model.name == name == spec.name
    assert isinstance(model.params, spec.params_class)
    assert isinstance(model.body, RigidBodyParams)
    assert len(spec.actuator_chain) >= 1 and all(spec.actuator_chain)
    assert spec.reachable and spec.hover_notes
    assert model.num_inputs == len(model.input_units) == len(model.lower) == len(model.upper)
    # the block wiring follows the model's properties
    assert model.allocation_outside_core == model.has_rotor_motors
    if model.has_rotor_motors:
        assert model.rotor_selector().shape == (4, model.num_inputs)
    # the block builds from a parameter set with a changed body (the scenarios' keys)
    from cvdrake.diagrams.vehicles import vehicle_params

    params = vehicle_params(name, {"J": np.diag(np.diag(model.body.J)) * 1.1})
    assert np.allclose(make_vehicle(name, params).body.J, 1.1 * model.body.J)
    # and the hover scenario of each vehicle exists with its notes
    from cvdrake.diagrams.scenarios import get_scenario

    assert spec.hover_notes in get_scenario(f"vehicle-hover-{name}").summary


def test_the_registered_laws_and_their_gains():
    assert {"6.19", "6.23", "exact", "fro", "lee-se3", "linear"} <= set(law_names())
    assert "error_function" in law_spec("exact").parameters
    assert set(law_spec("6.19").parameters) == {"K1", "K2"}
    assert set(law_spec("fro").parameters) == {"function", "K", "a"}
    J = np.diag([0.2, 0.25, 0.3])
    full = np.array([[9.0, 1.0, 0.0], [1.0, 16.0, 0.0], [0.0, 0.0, 4.0]])
    for name in ("6.19", "6.23", "exact"):
        for K1 in (9.0, [9.0, 16.0, 4.0], full):
            c = attitude_law(name, J=J, K1=K1, K2=[6.0, 8.0, 4.0])
            assert c.K1.shape == (3, 3) and np.allclose(c.K2, np.diag([6.0, 8.0, 4.0]))
    with pytest.raises(ValueError, match="gain K1 must be positive definite"):
        attitude_law("6.19", J=J, K1=[[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def test_satellite_model_is_the_registered_satellite():
    assert isinstance(vehicle_model("satellite"), Satellite)


def test_a_vehicle_draws_itself(toy_vehicle):
    from cvdrake.diagrams.scene import vehicle_kind

    assert vehicle_kind("quadrotor-3rotor") == ("quadrotor", 2)
    assert vehicle_kind("underwater") == ("underwater", None)
    assert vehicle_kind(toy_vehicle) == ("rigid-body", None)  # the default drawing

    class DrawnToy(ToyThrusterBody):
        name, drawing = "drawn-toy", "satellite"

    register_vehicle(VehicleSpec(DrawnToy))
    try:
        assert vehicle_kind("drawn-toy") == ("satellite", None)
    finally:
        unregister_vehicle("drawn-toy")
