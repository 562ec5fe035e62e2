"""The car experiments of §3.3 (shortened where the claim still shows)."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.simulation import RunDiverged, SimulationError

IDEAL = {"estimator": "none", "tfl.period": 0.0, "linkage_error_deg": 0.0,
         "noise.profile": "none"}


# checks: (3.12) (3.13)
@pytest.mark.slow
def test_ideal_loop_converges_to_the_circle_exactly():
    r = diagrams.run("car-circle", IDEAL, duration=40.0)
    assert r.metrics["steady_state_path_error"] <= 1e-6
    assert r.metrics["speed_error_rms"] <= 1e-6


def test_circle_through_ips_noise_ekf_and_linkage_error():
    r = diagrams.run("car-circle", duration=40.0, seed=3)
    m = r.metrics
    assert r.config["linkage_error_deg"] == 7.0 and r.config["estimator"] == "ekf"
    assert m["steady_state_path_error"] <= 0.02 and m["speed_error_rms"] <= 0.01
    assert m["estimation_error_rms_x1"] < 1e-3  # below the IPS noise of 1 mm
    # the EKF learns the 7 deg linkage error at the steering stop and keeps the servo angle
    assert m["estimation_error_rms_linkage"] < np.radians(0.2)
    assert m["estimation_error_rms_x4"] < np.radians(0.5)


def test_sinusoid_through_ips_noise_ekf_and_linkage_error():
    r = diagrams.run("car-sinusoid", duration=25.0, seed=1)
    assert r.metrics["steady_state_path_error"] <= 0.02
    assert r.metrics["speed_error_rms"] <= 0.01


@pytest.mark.slow
def test_six_runs_of_table_3_2_give_a_table_and_centimetre_errors(tmp_path):
    r = diagrams.run("car-six-runs", duration=35.0, out=str(tmp_path), plots=False)
    errors = [r.metrics[f"run{k}_steady_state_path_error"] for k in range(1, 7)]
    assert max(errors) <= 0.02
    assert r.metrics["mean_steady_state_path_error"] == pytest.approx(np.mean(errors))
    table = (tmp_path / "table_3_2.txt").read_text()
    assert len([ln for ln in table.splitlines() if ln.strip()[:1].isdigit()]) == 6
    assert "mean" in table and "standard deviation" in table and "3.0267" in table


def test_an_ips_marker_off_the_axle_gives_the_thesis_centimetre():
    """§3.3.2: a misaligned IPS frame shows up in the path error; 1 cm to the left of the
    rear axle gives the real robot's ~1 cm."""
    r = diagrams.run("car-circle", {"ips_marker_offset": [0.0, 0.01]}, duration=35.0)
    assert 0.007 <= r.metrics["steady_state_path_error"] <= 0.015


def test_the_marker_pose_is_the_rear_axle_moved_in_the_body_frame():
    from cvdrake.sensors import PlanarMarker

    marker = PlanarMarker(6, (0.1, 0.02))
    ctx = marker.CreateDefaultContext()
    marker.get_input_port(0).FixValue(ctx, [1.0, 2.0, np.pi / 2, 0.3, 0.0, 0.0])
    assert np.allclose(marker.get_output_port(0).Eval(ctx), [1.0 - 0.02, 2.0 + 0.1, np.pi / 2])
    with pytest.raises(ValueError, match="PlanarMarker"):
        PlanarMarker(2)


OFF_COMFORT = {"initial.pose": [0.5, -0.4, 2.0]}
EXACT = {"noise.profile": "none", "linkage_error_deg": 0.0}


@pytest.mark.parametrize("overrides, limit", [({}, 0.01), ({"noise.profile": "none"}, 0.01),
                                              (EXACT, 1e-6)])
def test_off_its_comfort_zone_the_ekf_loop_still_converges(overrides, limit):
    """From (0.5, -0.4), heading 2 rad, the servo hits its stop at once; the EKF, which
    knows the stop (and learns the linkage error there), keeps its estimate and the loop
    converges."""
    r = diagrams.run("car-circle", {**OFF_COMFORT, **overrides}, duration=40.0)
    assert r.status == "ok" and r.metrics["steady_state_path_error"] < limit
    assert r.metrics["max_steering_deg"] == pytest.approx(27.0)


def test_off_its_comfort_zone_the_ideal_loop_names_the_singular_decoupling_matrix():
    with pytest.raises(SimulationError, match=r"decoupling matrix singular at t = 0\.2\d* s "
                                              r".*v \+ x5 = 0, the car stops"):
        diagrams.run("car-circle", {**OFF_COMFORT, **IDEAL}, duration=1.0)


@pytest.mark.parametrize("gains", [{"tfl.k_transversal": [-30.0, -20.0, -10.0]},
                                   {"tfl.k_tangential": [0.0, 30.0, -20.0]}])
def test_wrong_sign_gains_end_as_diverged(gains):
    with pytest.raises(RunDiverged, match=r"diverged at t = .* beyond its bound") as err:
        diagrams.run("car-circle", {**IDEAL, **gains}, duration=20.0)
    assert err.value.result.status == "diverged" and err.value.result.metrics == {}


def test_a_path_error_above_the_limit_is_unsettled_in_a_short_run_diverged_in_a_full_one():
    short = diagrams.run("car-circle", duration=3.0)  # still on its way to the circle
    assert short.status == "unsettled" and "shorter than the 60 s" in short.reason
    assert short.metrics["steady_state_path_error"] > 0.1
    with pytest.raises(RunDiverged, match=r"steady_state_path_error = .* exceeds its limit 0\.1"):
        # the IPS marker 15 cm beside the axle: the car follows the path 15 cm off
        diagrams.run("car-circle", {"ips_marker_offset": [0.0, 0.15]})


@pytest.mark.parametrize("overrides,message", [
    ({"path.speed": 20.0}, "'path.speed': 20.0 is outside its range"),
    ({"path.kind": "sinusoid", "path.amplitude": 1e6}, "'path.amplitude'"),
    ({"path.radius": 0.2}, "curvature 5 1/m exceeds the car's 2.55 1/m"),
    ({"path.kind": "sinusoid", "path.amplitude": 2.0, "path.wavenumber": 2.0},
     "curvature 8 1/m exceeds"),
    ({"path.radius": 2.0, "path.kind": "sinusoid"}, "'path.radius' does not apply to path.kind "
                                                    "'sinusoid'"),
    ({"path.kind": "ellipse"}, "path.kind"),
])
def test_paths_and_speeds_the_car_cannot_follow_are_refused(overrides, message):
    with pytest.raises(ConfigError, match=message):
        diagrams.run("car-circle", overrides, duration=10.0)


def test_a_line_path_from_the_config():
    r = diagrams.run("car-circle", {**IDEAL, "path.kind": "line", "path.direction": [1.0, 1.0],
                                    "initial.pose": [0.0, 0.3, 0.0]}, duration=20.0)
    assert r.metrics["steady_state_path_error"] < 1e-4
