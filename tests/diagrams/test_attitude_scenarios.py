import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.controllers.attitude import LocalController
from cvdrake.diagrams.metrics import revolutions
from cvdrake.diagrams.scenarios.attitude import det_D
from cvdrake.diagrams.simulation import RunDiverged
from cvdrake import so3


def test_stabilization_from_179_94_deg_reaches_1e_3():
    r = diagrams.run("attitude-stabilization", duration=6.0)
    m = r.metrics
    assert m["initial_attitude_error"] == pytest.approx(2 * np.sqrt(2), abs=1e-6)
    assert m["final_attitude_error"] < 1e-3
    assert m["settled"] == 1.0 and m["settling_time"] < 4.0
    assert 0.0 < m["max_torque"] < 10.0


def test_flips_complete_more_than_six_revolutions_and_converge():
    # the scenario's claim on a shorter horizon: faster flips (4 rad/s, 7.6 turns in 12 s)
    r = diagrams.run("attitude-flips", {"reference.rate": 4.0}, duration=12.0)
    assert r.metrics["revolutions"] >= 6
    assert r.metrics["final_attitude_error"] < 1e-3
    assert r.metrics["steady_state_attitude_error_max"] < 1e-3


def test_sinusoid_is_tracked_starting_at_gimbal_lock():
    r = diagrams.run("attitude-sinusoid", duration=8.0)
    R = r.series["state"].data[:, 0:9].reshape(-1, 3, 3)
    pitch = np.degrees([abs(so3.rotation_to_euler(x)[1]) for x in R])
    assert pitch.max() > 89.9  # the body starts at theta = 90 deg: the Euler chart's singularity
    assert r.metrics["final_attitude_error"] < 1e-3


def test_local_controller_converges_from_lambda_1_6_and_flips():
    r = diagrams.run("local-stabilization", duration=6.0)
    assert r.metrics["initial_attitude_error"] == pytest.approx(1.6, abs=0.01)
    assert r.metrics["final_attitude_error"] < 1e-3
    r = diagrams.run("local-flips", {"reference.rate": 4.0}, duration=12.0)
    from cvdrake.diagrams.attitude_runs import lambda_series

    assert np.max(lambda_series(r.series)) < 2.0  # inside the local controller's domain
    assert r.metrics["revolutions"] >= 6 and r.metrics["final_attitude_error"] < 1e-3


def test_table_4_1_noise_keeps_the_steady_state_error_below_0_01():
    r = diagrams.run("attitude-flips", {"noise.profile": "table-4.1", "reference.rate": 4.0},
                     duration=6.0, seed=3)
    assert r.metrics["steady_state_attitude_error_max"] <= 0.01
    r = diagrams.run("local-stabilization", {"noise.profile": "table-4.1"}, duration=5.0,
                     seed=3)
    assert r.metrics["steady_state_attitude_error_max"] <= 0.01


def test_exact_law_and_printed_closed_form_differ_but_both_converge():
    r = diagrams.run("attitude-exact-vs-printed", duration=4.0)
    m = r.metrics
    assert m["exact_final_attitude_error"] < 1e-3 and m["printed_final_attitude_error"] < 1e-3
    assert m["max_attitude_error_difference"] > 1e-4  # two different closed loops


@pytest.mark.parametrize("vehicle,body", [
    ("quadrotor", {"body.m": 1.65, "body.J": [0.0347, 0.0347, 0.0605]}),
    ("tailsitter", {"body.m": 0.5, "body.J": [0.003, 0.0015, 0.004]}),
    ("underwater", {}),
])
def test_any_vehicle_and_controller_can_be_selected(vehicle, body):
    r = diagrams.run("attitude-stabilization", {"vehicle": vehicle, "attitude.law": "6.19",
                                                "initial.rotvec": [1.5, 0.0, 0.0], **body},
                     duration=4.0)
    assert r.metrics["final_attitude_error"] < 1e-2


def test_inertia_and_full_gain_matrices_are_keys():
    K1 = [[9.0, 1.0, 0.0], [1.0, 16.0, 0.0], [0.0, 0.0, 4.0]]
    r = diagrams.run("attitude-stabilization", {"attitude.K1": K1, "attitude.K2": [6.0, 8.0, 4.0],
                                                "body.J": [0.2, 0.25, 0.3], "body.m": 3.0,
                                                "initial.rotvec": [1.0, 0.5, 0.0]},
                     duration=5.0)
    assert r.config["attitude"]["K1"] == K1
    assert r.metrics["final_attitude_error"] < 1e-3


def test_a_sampled_loop_made_unstable_by_its_gains_is_stopped_as_diverged():
    # K2 T = 10 > 2 at 1 kHz: the sampled loop is unstable; the body-rate bound ends it
    with pytest.raises(RunDiverged, match="body rate .* beyond its bound 1000 rad/s") as err:
        diagrams.run("attitude-stabilization", {"attitude.K1": 1e6, "attitude.K2": 1e4})
    assert err.value.time < 0.1


def test_a_run_too_short_to_converge_is_not_reported_as_converged():
    r = diagrams.run("attitude-stabilization", duration=1.0)
    assert r.status == "unsettled" and r.reason.startswith("final_attitude_error = ")
    assert "shorter than the 10 s the scenario needs to settle" in r.reason


# checks: (6.23) -- det D, ERRATA 16
def test_det_D_is_figure_6_2_from_the_controller_s_input_matrix():
    for a in np.linspace(0, 2 * np.pi, 37):
        assert det_D(a) == pytest.approx(4 * np.cos(a) * (1 + np.cos(a)), abs=1e-12)
        E = so3.exp([0.0, a, 0.0])
        ctrl = LocalController(K1=9.0, K2=6.0)
        assert np.linalg.det(ctrl.input_matrix(E, np.eye(3))) == pytest.approx(
            4 * np.cos(a) * (1 + np.cos(a)), abs=1e-12)
    assert det_D(np.pi / 2) == pytest.approx(0.0, abs=1e-12)


def test_revolution_counter():
    R = np.array([so3.exp([0.0, 0.0, t]) for t in np.linspace(0, 6.5 * np.pi, 2000)])
    assert revolutions(R) == pytest.approx(3.25, abs=1e-9)


def test_flips_summary_and_metric_agree():
    # the reference turns 2.5 rad/s for 20 s: 7.96 revolutions, what the summary says
    s = diagrams.get_scenario("attitude-flips")
    assert "7.96" in s.summary and s.defaults["reference"]["rate"] * s.defaults["duration"] \
        / (2 * np.pi) == pytest.approx(7.96, abs=0.005)
