"""Chapter 5's scenario: the claims of §5.7 with numbers, on short versions of the runs."""

import pytest

from cvdrake import diagrams
from cvdrake.diagrams.simulation import SimulationError


def test_on_three_rotors_the_quadrotor_follows_the_path_at_its_speed_and_spins_boundedly():
    result = diagrams.run("fault-tolerant-path", {"settle_time": 20.0}, duration=30.0,
                          progress=False)
    m = result.metrics
    assert result.status == "ok" and result.engine == "fast"
    assert m["path_error_max"] <= 2e-5  # measured 6e-6 m: the 1 kHz samples of a 19 rad/s spin
    assert m["speed_error_rms"] <= 1e-4  # measured 4e-6 m/s
    # the yaw gives way and spins up to the level hover's d m g / k_r (time constant
    # J_z / k_r = 6 s): bounded, as Lemma 5.6.1 says
    assert m["yaw_rate_max"] <= 1.05 * m["yaw_rate_predicted"]
    assert m["yaw_rate_final"] == pytest.approx(m["yaw_rate_predicted"], rel=0.03)
    # the rotors beside the failed one carry m g / 2 = 5.9 N each, inside the 8.09 N cap;
    # the opposite one is driven both ways about 0 N (the law needs it reversible)
    assert 5.5 <= m["rotor_force_min"] and m["rotor_force_max"] <= 6.3
    assert -0.05 <= m["opposite_rotor_force_min"] < 0.0 < m["opposite_rotor_force_max"] <= 0.05
    assert m["rotor_force_peak"] > 100.0  # the transient from 3 m off asks far beyond a rotor
    # which the run says: ideal actuators, not feasible on the quadrotor's reversible rotors
    assert result.feasible is False
    assert result.feasibility == f"rotor demand -{m['rotor_force_peak']:.3g} N < floor -8.09 N"
    assert result.summary()["feasible"] is False
    internal = result.series["internal"]  # the internal dynamics, logged
    assert internal.columns == ["mu1", "mu2", "yaw_rate"]
    final = internal["yaw_rate"][-1]
    assert final == pytest.approx(m["yaw_rate_predicted"], rel=0.03)


# checks: (5.11)
@pytest.mark.slow
def test_with_continuous_feedback_the_path_error_is_below_a_micrometre():
    result = diagrams.run("fault-tolerant-path", {"tfl.period": 0.0, "settle_time": 8.0},
                          duration=10.0, progress=False)
    assert result.engine == "reference"
    assert result.metrics["path_error_max"] <= 1e-6  # measured 1e-8 m


def test_on_reversible_rotors_the_law_keeps_the_path_within_a_tenth_of_a_millimetre():
    # from 5 cm off, spinning up from rest; the rotor block's reversible rotors, 5 ms motors
    result = diagrams.run("fault-tolerant-path", {"actuators": "rotors", "settle_time": 10.0,
                                                  "initial.position": [0.0, 0.95, 3.0]},
                          duration=20.0, progress=False)
    m = result.metrics
    assert result.status == "ok" and result.engine == "fast"
    assert m["path_error_max"] <= 1e-3  # measured 6e-5 m
    assert m["speed_error_rms"] <= 1e-3  # measured 3e-5 m/s
    assert 0.0 < m["rotor_force_min"] and m["rotor_force_max"] <= 8.09
    assert -0.05 <= m["opposite_rotor_force_min"] < 0.0 < m["opposite_rotor_force_max"]
    assert m["saturation_fraction"] == 0.0
    assert result.feasible is True and result.feasibility == "rotors never at a limit"
    forces = result.series["rotor_forces"].data
    assert (forces[:, 1] == 0.0).all()  # rotor 2 gives nothing


@pytest.mark.parametrize("rotors", [{"rotors.reversible": False},
                                    {"rotors.motor_time_constant": 0.02}],
                         ids=["one-way rotors", "20 ms motors"])
def test_without_a_reversible_rotor_or_with_slow_motors_the_run_stops_with_one_line(rotors):
    with pytest.raises(SimulationError) as err:
        diagrams.run("fault-tolerant-path", {"actuators": "rotors", "settle_time": 1.0,
                                             "initial.position": [0.0, 0.95, 3.0], **rotors},
                     duration=20.0, progress=False)
    message = str(err.value)
    assert "\n" not in message and "decoupling matrix singular" in message
    assert 5.0 < err.value.time < 20.0  # measured 12.3 s, 10.7 s


def test_on_the_rotor_block_the_transient_from_the_printed_start_stops_both_engines_alike():
    messages = {}
    for engine in ("fast", "reference"):
        with pytest.raises(SimulationError) as err:
            diagrams.run("fault-tolerant-path", {"actuators": "rotors", "settle_time": 1.0,
                                                 "engine": engine}, duration=5.0,
                         progress=False)
        assert err.value.engine == engine
        messages[engine] = str(err.value)
    assert "\n" not in messages["fast"]
    assert "pitch" in messages["fast"] or "decoupling" in messages["fast"]
    assert messages["fast"] == messages["reference"]  # the 3-input allocation on both
