"""rotor-failure-in-flight: the claims with numbers on three noise seeds (the campaign
`cvdrake campaign rotor-failure-seeds` runs ten), on the shortest run the scenario allows
(the failure at 5 s, 6 s after it)."""

import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.simulation import RunDiverged, SimulationError

DURATION = 11.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_rotor_failing_in_flight_is_caught_and_the_vehicle_flies_on_along_the_path(seed):
    result = diagrams.run("rotor-failure-in-flight", {}, duration=DURATION, seed=seed,
                          progress=False)
    m = result.metrics
    assert result.status == "ok"
    assert 0.002 <= m["detection_delay"] <= 0.005  # measured 3 ms: two samples past 30 rad/s
    # the sensor noise's bound (6 rad/s), twice at most where the model starts from a
    # noisy sample
    assert m["residual_max_before_failure"] <= 12.0
    assert m["max_deviation_after_failure"] <= 0.03  # the tube is 0.5 m; measured 1.5 cm
    assert m["recovery_time_after_switch"] == 0.0  # never farther than 5 cm, which the run says
    assert result.notes == {"recovery_time_after_switch": "never left the 0.05 m tube"}
    assert result.feasible is True and result.feasibility.startswith("working rotors ")
    assert m["path_error_rms_after_recovery"] <= 3e-3  # measured 0.7 mm
    assert m["speed_error_rms_after_recovery"] <= 0.03  # of 0.5 m/s; measured 8 mm/s
    # below its height at the failure (measured 5.4-6.0 mm), not the cascade's sag of about
    # 1 cm before it, which the distance to the path holds
    assert 0.003 <= m["altitude_loss_after_failure"] <= 0.01
    assert m["altitude_loss_after_failure"] < m["max_deviation_after_failure"] - 0.005
    assert m["rotor_force_max_after_failure"] <= 8.09  # the cap
    forces, mode = result.series["rotor_forces"], result.series["mode"]
    assert (forces.data[forces.t >= 5.0, 1] == 0.0).all()
    assert (mode.data[mode.t < 5.0, 0] == 0.0).all() and (mode.data[mode.t > 5.01, 0] == 1.0).all()
    # the yaw gives way and spins up towards d m g / k_r = 18.8 rad/s, no further
    rate = m["yaw_rate_final"]
    assert 8.0 < rate < m["yaw_rate_max_after_failure"] <= 18.8 * 1.05


def test_a_failure_caught_0_1_s_late_drifts_farther_and_comes_back_within_5_cm():
    result = diagrams.run("rotor-failure-in-flight", {"detector.latency": 0.1},
                          duration=DURATION, progress=False)
    m = result.metrics
    assert m["switch_delay"] == pytest.approx(0.103, abs=1e-9)
    assert 0.1 < m["max_deviation_after_failure"] < 0.5  # measured 14.6 cm
    assert 0.5 < m["recovery_time_after_switch"] < 2.0  # measured 1.06 s
    assert result.notes == {}  # it left the tube: the time means what it says


def test_a_failure_caught_too_late_leaves_the_tube_and_the_run_says_so():
    with pytest.raises(RunDiverged) as err:
        diagrams.run("rotor-failure-in-flight", {"detector.latency": 0.3}, duration=DURATION,
                     progress=False)
    message = str(err.value)
    assert "\n" not in message
    assert "max_deviation_after_failure" in message and "exceeds its limit 0.5" in message
    assert err.value.result.metrics["max_deviation_after_failure"] > 1.0  # measured 1.5 m


def test_a_failure_never_caught_ends_the_run_two_metres_off_the_path():
    with pytest.raises(RunDiverged) as err:
        diagrams.run("rotor-failure-in-flight", {"detector.threshold": 5000.0},
                     duration=DURATION, progress=False)
    assert "distance to the path" in str(err.value) and "beyond its bound 2 m" in str(err.value)
    assert 5.0 < err.value.time < 7.0  # measured 5.69 s


def test_a_false_alarm_before_the_failure_stops_the_run_with_one_line():
    # a threshold below the motor-speed noise's bound (6 rad/s) trips on noise
    with pytest.raises(SimulationError) as err:
        diagrams.run("rotor-failure-in-flight", {"detector.threshold": 5.0}, duration=DURATION,
                     seed=2, progress=False)
    message = str(err.value)
    assert "\n" not in message and "before it failed at 5 s" in message or \
        "reported failed" in message  # the noise may trip another rotor first
    assert err.value.time < 5.0


def test_a_failure_time_that_leaves_no_recovery_to_show_is_refused():
    with pytest.raises(ConfigError, match="failure.time"):
        diagrams.run("rotor-failure-in-flight", {"failure.time": 9.0}, duration=DURATION,
                     progress=False)
