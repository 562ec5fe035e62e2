"""The config grammar: every key declared once (`cvdrake.diagrams.glossary`), one key per
quantity across the scenarios, old keys refused with their new names, choices resolved
when a value is checked."""

import numpy as np
import pytest

from cvdrake.controllers import AttitudeLaw, register_law, unregister_law
from cvdrake.controllers.attitude import AlmostGlobalController
from cvdrake.diagrams.config import ConfigError, flatten
from cvdrake.diagrams.glossary import CONFIG_KEYS, RENAMED_KEYS, declaration
from cvdrake.diagrams.scenario import Scenario, register
from cvdrake.diagrams.scenarios import get_scenario, registered


def test_every_key_of_every_scenario_has_one_declaration_and_the_scenario_checks_it():
    used = set()
    for name, scenario in registered().items():
        for key, value in flatten(scenario.defaults).items():
            entry = declaration(key)  # KeyError: a key without a declaration
            assert entry.meaning, (name, key)
            used.add("vehicle_params" if key.startswith("vehicle_params.") else key)
            if entry.range is not None:
                assert key in scenario.ranges, (name, key)
                low, high = scenario.ranges[key]
                # a scenario may narrow a declared range, never widen it
                assert entry.range[0] <= low <= high <= entry.range[1], (name, key)
            if entry.matrix is not None:
                assert scenario.matrix_keys[key] == entry.matrix, (name, key)
            if entry.choices is not None:
                assert set(scenario.choices_of(key)) <= set(
                    entry.choices() if callable(entry.choices) else entry.choices), (name, key)
    # no declaration that no scenario uses
    assert set(CONFIG_KEYS) - used == set()


def test_a_scenario_with_an_undeclared_key_is_refused_at_registration():
    with pytest.raises(ValueError, match="config key .flux_capacitor. has no declaration"):
        register(Scenario(name="toy-undeclared", summary="", simulate=lambda *a, **k: None,
                          defaults={"duration": 1.0, "integrator": {"scheme": "runge_kutta3"},
                                    "flux_capacitor": 1.21}))
    assert "toy-undeclared" not in registered()


def test_a_declared_range_checks_every_scenario_that_does_not_narrow_it():
    for name in ("rigid-body-tumble", "cascade-tracking-circle", "fault-tolerant-path",
                 "rotor-failure-in-flight", "cv-quadrotor-circle"):
        with pytest.raises(ConfigError, match="'body.m': -1.0 is outside its range"):
            get_scenario(name).resolve({"body.m": -1.0})
    with pytest.raises(ConfigError, match="'model_error.applies_to': 'both' is not one of"):
        get_scenario("cv-spline-profiles").resolve({"model_error.applies_to": "both"})


@pytest.mark.parametrize("scenario,old,value,new", [
    ("fault-tolerant-path", "mass", 1.3, "body.m"),
    ("rotor-failure-in-flight", "drag.k_r", 0.02, "body.k_r"),
    ("car-circle", "speed", 0.4, "path.speed"),
    ("cv-quadrotor-circle", "motor_time_constant", 0.0, "rotors.motor_time_constant"),
    ("cascade-tracking-circle", "plant_scale.m", 1.01, "model_error.mass_scale"),
    ("cv-spline-profiles", "controller.period", 0.002, "tfl.period"),
])
def test_an_old_key_is_refused_with_its_new_name(scenario, old, value, new):
    assert RENAMED_KEYS[old] == new
    with pytest.raises(ConfigError) as err:
        get_scenario(scenario).resolve({old: value})
    assert str(err.value) == f"config key '{old}' was renamed to '{new}'"
    assert get_scenario(scenario).resolve({new: value})  # the new name takes it


def test_an_old_name_the_scenario_never_had_is_an_unknown_key():
    # the cascade follows a trajectory: 'speed' was never its key, and 'path.speed' is not one
    with pytest.raises(ConfigError, match="unknown config key 'speed'"):
        get_scenario("cascade-tracking-circle").resolve({"speed": 1.0})


def test_every_scenario_with_a_body_takes_body_m_and_chapter_5_builds_from_it():
    with_body = [n for n, s in registered().items() if "body" in s.defaults]
    assert len(with_body) == 32  # all but the car (no rigid body) and two of several bodies
    for name in with_body:
        heavier = 1.05 * get_scenario(name).resolve({})["body"]["m"]
        config = get_scenario(name).resolve({"body.m": heavier})
        assert config["body"]["m"] == heavier, name
    # chapter 5's quadrotor is built from the table: m, J and the drag of (5.2)
    from cvdrake.diagrams.vehicles import fault_tolerant_quadrotor

    config = get_scenario("rotor-failure-in-flight").resolve(
        {"body.m": 1.25, "body.k_r": 0.012, "body.J": [0.03, 0.03, 0.05]})
    body = fault_tolerant_quadrotor(config).body
    assert (body.m, body.k_r) == (1.25, 0.012)
    assert np.allclose(np.diag(body.J), [0.03, 0.03, 0.05])


def test_one_name_for_the_share_of_samples_at_an_actuator_limit():
    from cvdrake.diagrams.glossary import metric_doc

    for old in ("thrust_saturation_fraction", "pwm_saturation_fraction",
                "rotor_saturation_fraction", "actuator_saturation_fraction"):
        with pytest.raises(KeyError):
            metric_doc(old)
    assert metric_doc("saturation_fraction")[1].startswith("share of samples with an actuator")


def test_a_law_registered_after_import_is_a_valid_choice():
    def build(*, J, K1, K2, error_function):
        return AlmostGlobalController(J=J, K1=K1, K2=K2)

    scenario = get_scenario("attitude-stabilization")
    with pytest.raises(ConfigError, match="'toy-later' is not one of"):
        scenario.resolve({"attitude.law": "toy-later"})
    register_law(AttitudeLaw("toy-later", build=build, summary="(6.19) again"))
    try:
        assert scenario.resolve({"attitude.law": "toy-later"})["attitude"]["law"] == "toy-later"
        assert "toy-later" in scenario.choices_of("attitude.law")
    finally:
        unregister_law("toy-later")
