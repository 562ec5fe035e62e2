"""Chapter 4's scenarios: the claims of §4.5 with numbers, on short versions of the runs."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.simulation import RunDiverged, SimulationError
from cvdrake.paths import SPLINE_COEFFICIENTS

# a 12 s profile: 1 m/s, stopped from 4 s, -1 m/s from 8 s (the 20 s segments of §4.5 cut)
SHORT_PROFILE = {"speed_profile.times": [0.0, 4.0, 8.0],
                 "speed_profile.speeds": [1.0, 0.0, -1.0], "settle_time": 5.0}


# checks: (4.23) (4.25)-(4.27)
def test_with_an_exact_model_the_body_stays_on_the_spline_to_a_micrometre():
    result = diagrams.run("cv-spline-profiles", {
        **SHORT_PROFILE, "model_error.mass_scale": 1.0,
        "model_error.inertia_scale": [1.0, 1.0, 1.0]}, duration=12.0, progress=False)
    assert result.status == "ok"
    assert result.metrics["path_error_max"] <= 1e-6  # measured 3e-9 (1 kHz law, SO(3) truth)
    assert result.metrics["stop_drift"] <= 1e-3
    assert result.metrics["yaw_error_rms"] <= 1e-3


def test_with_the_model_error_of_section_4_5_the_claims_hold_within_a_centimetre():
    result = diagrams.run("cv-spline-profiles", SHORT_PROFILE, duration=12.0,
                          progress=False)
    m = result.metrics
    assert result.status == "ok" and result.engine == "fast"
    # the 1 % mass error is a constant acceleration error delta = 0.01 g: k3 delta / k1
    # = 600 * 0.098 / 1e4 = 5.9 mm of steady path error
    assert 3e-3 <= m["path_error_max"] <= 1e-2
    assert m["stop_drift"] <= 1e-2
    for k in (1, 2, 3):  # within 5 % of the 1 m/s segments, 3 s into each segment
        assert m[f"speed_error_max_{k}"] <= 0.05
    assert m["relative_degree_sum"] == 14.0


def test_integral_action_on_the_transversal_outputs_removes_the_model_error_s_path_error():
    # the 1 % mass error's 5.8 mm; with k_I = 1e4 ((s + 10)^4 s + k_I) 0.14 mm over the
    # short profile's speed changes (13 um on the 20 s one)
    runs = {k: diagrams.run("cv-spline-profiles", {**SHORT_PROFILE, "tfl.k_integral": k},
                            duration=12.0) for k in (0.0, 1e4)}
    assert all(r.status == "ok" and r.engine == "fast" for r in runs.values())
    assert 3e-3 <= runs[0.0].metrics["path_error_max"] <= 1e-2
    assert runs[1e4].metrics["path_error_max"] < 3e-4
    # a bound of 30 m/s^4, half the 59 the error needs, leaves half of it (2.8 mm)
    bounded = diagrams.run("cv-spline-profiles", {**SHORT_PROFILE, "tfl.k_integral": 1e4,
                                                  "tfl.integral_limit": 30.0}, duration=12.0)
    assert 0.3 * runs[0.0].metrics["path_error_max"] < bounded.metrics["path_error_max"] \
        < 0.7 * runs[0.0].metrics["path_error_max"]


def test_the_integral_terms_agree_on_both_engines():
    over = {"tfl.k_integral": 1e4, "tfl.integral_limit": 30.0, "settle_time": 2.0}
    runs = {e: diagrams.run("cv-spline-profiles", {**over, "engine": e}, duration=4.0)
            for e in ("fast", "reference")}
    assert {e: r.engine for e, r in runs.items()} == {"fast": "fast", "reference": "reference"}
    a, b = runs["fast"].series["state"], runs["reference"].series["state"]
    assert np.abs(a.data - b.data).max() < 1e-6


def test_integral_action_needs_a_sampled_law():
    with pytest.raises(ValueError, match="integral action needs a sampled law"):
        diagrams.run("cv-spline-profiles", {"tfl.k_integral": 1e4, "tfl.period": 0.0},
                     duration=1.0)


# checks: (4.19) -- ERRATA 22
def test_the_start_determinant_is_the_closed_form_of_4_19_without_l_squared():
    try:
        result = diagrams.run("cv-spline-profiles", {"settle_time": 0.3}, duration=0.5,
                              progress=False)
    except RunDiverged as err:  # 0.5 s: still 0.5 m off the path
        result = err.result
    m, J = 4.493 * 1.01, np.array([0.177, 0.177, 0.344]) * 1.1  # the controller's model
    x13 = 4.493 * 9.8  # hover thrust of the true body, level
    y1 = 0.0
    a = SPLINE_COEFFICIENTS
    slope = a[1] + 2 * a[2] * y1 + 3 * a[3] * y1 ** 2 + 4 * a[4] * y1 ** 3
    # <d alpha1, d alpha2 x d pi1>, pi1 the arc length at lambda = y1
    triple = np.dot([-slope, 1.0, 0.0], np.cross([0.0, 0.0, 1.0],
                                                 [np.sqrt(1 + slope ** 2), 0.0, 0.0]))
    closed = -x13 ** 2 / (np.prod(J) * m ** 3) * triple
    assert result.metrics["det_D_start"] == pytest.approx(closed, rel=1e-9)


QUADROTOR_SHORT = {"settle_time": 6.0}


def _quadrotor(overrides):
    return diagrams.run("cv-quadrotor-circle", {**QUADROTOR_SHORT, **overrides},
                        duration=12.0, progress=False)


# checks: (4.23)
def test_the_noise_free_quadrotor_follows_the_circle_precisely():
    on_sensors = _quadrotor({})  # IMU at 1 kHz, IPS at 100 Hz, the motors' lag, pwm map
    assert on_sensors.status == "ok"
    assert on_sensors.metrics["path_error_max"] <= 1e-3  # measured 0.29 mm
    assert on_sensors.metrics["saturation_fraction"] < 0.01
    ideal = _quadrotor({"measurement": "state"})  # the true state at the law's 1 kHz
    assert ideal.metrics["path_error_max"] <= 1e-6  # measured 3.5e-8 m


def test_sensor_noise_degrades_the_path_and_noisy_augmented_states_the_signals():
    noisy = _quadrotor({"noise.profile": "table-4.1"})
    augmented = _quadrotor({"noise.profile": "table-4.1", "augmented_noise": True})
    assert noisy.metrics["path_error_rms"] <= 2e-2  # measured 0.7 mm
    assert augmented.status == "ok"
    # what the thesis shows (Figures 4.9-4.11): zeta2 from a backward difference of the
    # measured thrust is far noisier, and so are the xi the law computes and the pwm
    for metric, factor in (("zeta2_noise_std", 1e3), ("xi_rms", 10.0), ("pwm_std", 1.1)):
        assert augmented.metrics[metric] > factor * noisy.metrics[metric], metric


def test_with_static_motors_noisy_augmented_states_enlarge_the_path_error():
    # with 20 ms motors the measured thrust also tells the law the motors' lag, which its
    # integrators do not know, and the path error does not grow; without the lag it does
    static = {"noise.profile": "table-4.1", "rotors.motor_time_constant": 0.0}
    own = _quadrotor(static)
    augmented = _quadrotor({**static, "augmented_noise": True})
    assert augmented.metrics["path_error_rms"] > 1.1 * own.metrics["path_error_rms"]


def test_with_stiffer_gains_noisy_augmented_states_make_the_loop_lose_its_attitude():
    stiff = {"noise.profile": "table-4.1", "tfl.k_transversal": [4096.0, 2048.0, 384.0,
                                                                        32.0]}  # (s + 8)^4
    assert _quadrotor(stiff).metrics["path_error_rms"] <= 1e-3
    with pytest.raises(SimulationError) as err:  # measured: 10 m off the path at 2.4 s
        _quadrotor({**stiff, "augmented_noise": True})
    assert err.value.time < 4.0


def test_every_c_v_vehicle_follows_the_spline_and_the_underwater_one_says_what_it_cannot():
    result = diagrams.run("cv-other-vehicles", {
        "speed_profile.times": [0.0, 2.0, 4.0], "settle_time": 4.5}, duration=6.0,
        progress=False)
    m = result.metrics
    for vehicle in ("satellite", "tailsitter", "underwater"):
        assert m[f"{vehicle}_path_error_max"] <= 1e-4, vehicle  # measured 4e-7 - 3e-6 m
    assert m["quadrotor_path_error_max"] <= 1e-3  # the motors' lag and pwm map
    assert m["satellite_yaw_error_rms"] <= 1e-3
    assert m["underwater_input_rank"] == 3.0 and m["underwater_yaw_error_rms"] > 0.3
    line = next(x for x in result.tables["vehicles"].splitlines() if x.startswith("underwater"))
    assert "rank 3" in line and "no yaw torque" in line


def test_chapter_4_against_the_cascade_under_table_4_1_noise():
    result = diagrams.run("cv-vs-cascade-noise", {"settle_time": 6.0}, duration=12.0,
                          progress=False)
    m = result.metrics
    for run in ("cascade", "cv", "cv_augmented"):
        assert 0.0 < m[f"{run}_path_error_rms"] <= m[f"{run}_path_error_max"] <= 2e-2, run
    assert m["cv_to_cascade"] == pytest.approx(m["cv_path_error_rms"]
                                               / m["cascade_path_error_rms"])
    # what the numbers show (20 s: 0.12): with these gains chapter 4's law keeps the path
    # better than the cascade under Table 4.1 noise, on its own integrators or not
    assert m["cv_to_cascade"] < 0.5 and m["cv_augmented_to_cascade"] < 0.5


# checks: (4.26)
@pytest.mark.slow
def test_a_path_point_reference_stops_the_body_at_that_arc_length():
    from cvdrake.controllers.cv import cv_path_following, path_point
    from cvdrake.diagrams.cv import build_cv_loop, hover_thrust
    from cvdrake.diagrams.simulation import simulate
    from cvdrake.params import RigidBodyParams
    from cvdrake.paths import Path
    from cvdrake.plants import rigid_body_state

    path = Path.spline(SPLINE_COEFFICIENTS, 3.0, (-5.0, 25.0))
    law = cv_path_following(path, path_reference=path_point(3.0), period=0.001,
                            gains={"tangential": (16.0, 32.0, 24.0, 8.0)})  # (s + 2)^4
    loop, logs = build_cv_loop(path, law)
    body = RigidBodyParams()
    series = simulate(loop.diagram, logs, 10.0, initialize=lambda ctx: loop.set_state(
        ctx, rigid_body_state(chi=np.array([0.0, -0.1, 3.0])), hover_thrust(body, [0, 0])),
        progress=False)
    tr = series["transformed"]
    assert tr["eta11"][-1] == pytest.approx(3.0, abs=1e-3)  # (4.26) with k1 > 0
    assert abs(tr["eta12"][-1]) < 1e-3
    assert abs(path.distance(series["state"].data[-1, 12:15])) < 1e-6
