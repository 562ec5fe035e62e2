"""Chapter 5's scenario: the claims of §5.7 with numbers, on short versions of the runs."""

import pytest

from cvdrake import diagrams
from cvdrake.diagrams.simulation import SimulationError


def test_on_three_rotors_the_quadrotor_follows_the_path_at_its_speed_and_spins_boundedly():
    result = diagrams.run("fault-tolerant-path", {"settle_time": 20.0}, duration=30.0,
                          progress=False)
    m = result.metrics
    assert result.status == "ok" and result.engine == "fast"
    assert m["path_error_max"] <= 2e-5  # measured 9e-6 m: the 1 kHz samples of a 26 rad/s spin
    assert m["speed_error_rms"] <= 1e-4  # measured 4e-6 m/s
    # the yaw gives way and spins up to the level hover's d m g / k_r (time constant
    # J_z / k_r = 6 s): bounded, as Lemma 5.6.1 says
    assert m["yaw_rate_max"] <= 1.05 * m["yaw_rate_predicted"]
    assert m["yaw_rate_final"] == pytest.approx(m["yaw_rate_predicted"], rel=0.03)
    # the rotors beside the failed one carry m g / 2 each; the opposite one idles about 0 N
    assert -0.05 <= m["rotor_force_min"] and m["rotor_force_max"] <= 8.2
    assert m["rotor_force_peak"] > 100.0  # the transient from 3 m off asks far beyond a rotor
    internal = result.series["internal"]  # the internal dynamics, logged
    assert internal.columns == ["mu1", "mu2", "yaw_rate"]
    final = internal["yaw_rate"][-1]
    assert final == pytest.approx(m["yaw_rate_predicted"], rel=0.03)


def test_with_continuous_feedback_the_path_error_is_below_a_micrometre():
    result = diagrams.run("fault-tolerant-path", {"controller.period": 0.0, "settle_time": 8.0},
                          duration=10.0, progress=False)
    assert result.engine == "reference"
    assert result.metrics["path_error_max"] <= 1e-6  # measured 1e-8 m


def test_on_the_rotor_block_the_idle_rotor_s_offset_stops_both_engines_with_one_line():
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
