"""The fast engine against the reference engine: same scenario, same seed, same noise.

Tolerance: the fast engine integrates the vehicle's core between two 1 ms samples with
fixed classical RK4 steps (one; with motor dynamics two, three through chapter 5's
recovery, `SPIN_TOLERANCE` below, the motors' lags taken exactly: `rk4_lagged`; chapter
4's loop, whose motor targets move within a sample, steps of 1/30 of their time
constant: `sample_substeps`),
the reference engine with RK5 under error control, here at accuracy 1e-10. Over 5 s the
states agree to ~2e-10 rad and ~1e-9 m (measured; the 15 s demo to 3e-10 m, 9e-9 m with
one step per sample), so 1e-8 holds with a margin while any wiring error (a sample of
delay, a noise draw out of order, a wrong formula) shows up at 1e-4 or more. Metrics are
compared to 5 significant digits.
"""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.metrics import rotations
from cvdrake.diagrams.simulation import RunDiverged, SimulationError

STATE_TOLERANCE = 1e-8  # rad (rotation), m (position)
# chapter 5's recovery spins the vehicle at ~15 rad/s about its thrust axis; three RK4 steps
# per sample there keep its 6 s run within ~1e-7 (measured 2.5e-8 rad, 9.5e-8 m; six steps
# reach 1.4e-8 m), far below the IPS noise and the verdicts' margins
SPIN_TOLERANCE = 3e-7


def _both(name, overrides, duration, seed=3, reference=None):
    runs = {}
    for engine in ("fast", "reference"):
        extra = (reference or {"integrator.accuracy": 1e-10}) if engine == "reference" \
            else {}
        try:
            runs[engine] = diagrams.run(name, {**overrides, **extra, "engine": engine},
                                        duration=duration, seed=seed, progress=False)
        except RunDiverged as err:  # a run too short to converge: the same verdict on both
            runs[engine] = err.result
        assert runs[engine].engine == engine
    assert runs["fast"].status == runs["reference"].status
    return runs["fast"], runs["reference"]


def _assert_equivalent(fast, ref, metrics=None, state="state", tolerance=STATE_TOLERANCE):
    a, b = fast.series[state], ref.series[state]
    assert np.array_equal(a.t, b.t)
    Ra, Rb = rotations(a), rotations(b)
    rotation_gap = max(np.linalg.norm(Ra[k].T @ Rb[k] - np.eye(3)) for k in range(len(Ra)))
    position_gap = np.abs(a.data[:, 12:15] - b.data[:, 12:15]).max()
    assert rotation_gap <= tolerance, rotation_gap
    assert position_gap <= tolerance, position_gap
    assert rotation_gap > 0.0  # two engines really ran
    for key in metrics or fast.metrics:
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], rel=5e-6, abs=1e-12), key


@pytest.mark.slow
def test_attitude_flips_with_table_4_1_noise_agree_on_both_engines():
    fast, ref = _both("attitude-flips", {"noise.profile": "table-4.1"}, 5.0)
    _assert_equivalent(fast, ref)


@pytest.mark.slow
def test_local_law_agrees_on_both_engines():
    fast, ref = _both("local-stabilization", {"noise.profile": "table-4.1"}, 5.0)
    _assert_equivalent(fast, ref)


@pytest.mark.slow
def test_cascade_tracking_at_3_3_m_s_agrees_on_both_engines():
    fast, ref = _both("cascade-tracking-circle", {"trajectory.speed": 3.3,
                                                  "settle_time": 2.0}, 5.0)
    _assert_equivalent(fast, ref)


def test_the_fast_cascade_logs_in_its_kernel_at_the_loggers_instants():
    """Every channel of a fast cascade (noise, fused outer loop, 100 samples per event)
    is logged by its kernel, not by a Drake logger, at every sample the reference's
    logger takes (each millisecond here), with the same values: the outer loop's command
    and the torque held sample by sample through its ten updates per block."""
    from cvdrake.diagrams.cascade import build_cascade
    from cvdrake.diagrams.fast import KernelLogSink
    from cvdrake.diagrams.runner import resolved_config

    build = build_cascade(resolved_config("cascade-tracking-circle", {"log_period": 0.001}))
    assert build.engine == "fast"
    assert all(isinstance(sink, KernelLogSink) for _, sink, _, _ in build.logs.channels())
    fast, ref = _both("cascade-tracking-circle", {"log_period": 0.001, "settle_time": 0.1},
                      0.35)
    _assert_equivalent(fast, ref, [])
    for name in ("torque", "thrust", "attitude_reference", "trajectory"):
        a, b = fast.series[name], ref.series[name]
        assert np.array_equal(a.t, b.t) and len(a.t) >= 350
        gap = np.abs(a.data - b.data).max()
        assert gap <= 1e-8, (name, gap)


@pytest.mark.parametrize("name", ["cascade-tracking-satellite", "cascade-tracking-tailsitter",
                                  "cascade-reposition-underwater"])
@pytest.mark.slow
def test_cascades_of_the_other_vehicles_agree_on_both_engines(name):
    fast, ref = _both(name, {"settle_time": 2.0}, 4.0)
    _assert_equivalent(fast, ref)


@pytest.mark.slow
def test_path_following_cascade_agrees_on_both_engines():
    fast, ref = _both("cascade-pathfollow-circle", {"settle_time": 2.0}, 5.0)
    _assert_equivalent(fast, ref)


@pytest.mark.slow
def test_demo_recovery_and_position_rms_agree_on_both_engines():
    fast, ref = _both("demo", {}, None, seed=0)
    _assert_equivalent(fast, ref, ["recovery_time", "position_rms_error", "altitude_loss"])


@pytest.mark.slow
def test_the_exact_law_with_another_error_function_agrees_on_both_engines():
    fast, ref = _both("attitude-sinusoid", {"attitude.law": "exact",
                                            "attitude.error_function": "9",
                                            "noise.profile": "table-4.1"}, 5.0)
    _assert_equivalent(fast, ref)


GYRO_BIAS = {"noise.profile": "table-4.1", "noise.gyro_bias": [0.01, -0.02, 0.015],
             "noise.gyro_bias_walk": 1e-3}


@pytest.mark.parametrize("name, estimator, duration, extra", [
    ("attitude-flips", "mekf", 1.0, {"vehicle": "quadrotor"}),
    ("attitude-stabilization", "complementary", 1.0, {}),
    ("demo", "complementary", 1.5, {"settle_time": 0.5}),
    ("cascade-tracking-circle", "truth", 1.0, {"settle_time": 0.5}),
    ("cascade-pathfollow-circle", "mekf", 1.0, {"settle_time": 0.5})])
@pytest.mark.slow
def test_a_loop_closed_on_an_estimator_with_a_walking_gyro_bias_agrees_on_both_engines(
        name, estimator, duration, extra):
    """The filter's state, the bias's walk (its own noise blocks, the unread sensors'
    sources drawing their seeds in the vehicle block's order) and the estimate logs."""
    fast, ref = _both(name, {**GYRO_BIAS, "estimator": estimator, **extra}, duration, seed=4)
    _assert_equivalent(fast, ref)
    if estimator != "truth":
        _assert_channels_agree(fast, ref, ["estimate", "imu_attitude", "imu_truth"])


@pytest.mark.parametrize("name, extra", [
    ("fro-flips", {"noise.profile": "table-4.1"}),
    ("fro-stabilization", {"attitude.function": "1", "attitude.K": 4.0, "estimator": "mekf",
                           **GYRO_BIAS})])
@pytest.mark.slow
def test_the_f_r_omega_law_agrees_on_both_engines(name, extra):
    """The law's symbolic form (four Jet passes for A and B, its K, J and a as kernel data),
    its g on the loop's port ``f``, on the IMU and on a filter."""
    fast, ref = _both(name, extra, 2.0)
    _assert_equivalent(fast, ref)
    _assert_channels_agree(fast, ref, ["g", "torque"])


@pytest.mark.slow
def test_a_law_s_singular_state_stops_both_engines_with_the_same_line_at_the_same_time():
    """Example 5 loses A2 on its way to R = R_d: the fast kernel stops the sample whose
    |det B| falls below the law's bound and the law itself says why, as on the reference."""
    stops = {}
    for engine in ("fast", "reference"):
        with pytest.raises(SimulationError) as info:
            diagrams.run("fro-stabilization", {"attitude.function": "5", "engine": engine},
                         progress=False)
        stops[engine] = info.value
        assert stops[engine].result.engine == engine
    fast, ref = stops["fast"], stops["reference"]
    assert fast.status == ref.status == "stopped" and "A2 fails here" in fast.reason
    assert fast.time == ref.time and 1.0 < fast.time < 10.0
    assert fast.reason == ref.reason


@pytest.mark.slow
def test_what_the_fast_engine_cannot_run_runs_on_the_reference_engine_and_says_so():
    result = diagrams.run("attitude-stabilization", {"attitude.rate_hz": 500.0},
                          duration=6.0, progress=False)
    assert result.engine == "reference"
    assert "IMU rate" in result.engine_note and "reference engine" in result.engine_note
    assert result.summary()["engine_note"] == result.engine_note


def test_a_law_without_a_symbolic_form_is_refused_by_the_fast_engine():
    from cvdrake.controllers.attitude import ExactCRController
    from cvdrake.diagrams.fast import FastEngineUnavailable, SampledInnerLoop
    from cvdrake.diagrams.vehicles import make_vehicle
    from cvdrake.references import constant

    def numeric_only(R, R_d):  # floats only: no symbolic form
        E = np.asarray(R_d, dtype=float).T @ np.asarray(R, dtype=float)
        return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])

    vehicle = make_vehicle("satellite")
    law = ExactCRController(numeric_only, J=vehicle.body)
    with pytest.raises(FastEngineUnavailable, match="no symbolic form"):
        SampledInnerLoop(vehicle, law, reference=constant())


def test_a_loop_that_blows_up_inside_a_block_is_reported_as_diverged():
    # K2 T = 10 > 2: unstable within a few samples, inside the first 10 ms block
    with pytest.raises(RunDiverged, match="body rate"):
        diagrams.run("attitude-stabilization", {"attitude.K1": 1e6, "attitude.K2": 1e4,
                                                "engine": "fast"}, progress=False)


@pytest.mark.parametrize("name, extra", [
    ("attitude-flips", {"log_period": 0.001}),
    ("attitude-stabilization", {"estimator": "complementary", "vehicle": "quadrotor"})])
def test_a_noise_free_attitude_loop_computes_a_tenth_of_a_second_per_event_alike(name,
                                                                                  extra):
    """A block holds `BLOCK` samples (the builder's test checks that); every logged sample
    inside it (each millisecond here) is the reference's."""
    fast, ref = _both(name, extra, 1.5)
    _assert_equivalent(fast, ref)
    gap = np.abs(fast.series["torque"].data - ref.series["torque"].data).max()
    assert gap <= 1e-8, gap


def test_logs_every_millisecond_agree_between_the_blocks():
    fast, ref = _both("attitude-flips", {"noise.profile": "table-4.1", "log_period": 0.001},
                      0.5)
    _assert_equivalent(fast, ref, [])  # (too short to converge: both say "diverged")
    gap = np.abs(fast.series["torque"].data - ref.series["torque"].data).max()
    assert gap <= 1e-8, gap  # the held torque, sample by sample inside each 100 ms block


def test_a_log_period_off_the_sample_grid_runs_on_the_reference_engine_and_says_so():
    result = diagrams.run("attitude-flips", {"log_period": 0.0015}, duration=0.3,
                          progress=False)
    assert result.status == "unsettled"  # too short to converge; the verdict is apart
    assert result.engine == "reference"
    assert "multiples of 1 ms" in result.engine_note


def test_a_run_stopped_early_still_says_which_engine_ran():
    with pytest.raises(RunDiverged) as err:
        diagrams.run("attitude-stabilization", {"attitude.K1": 1e6, "attitude.K2": 1e4,
                                                "attitude.rate_hz": 500.0}, progress=False)
    assert err.value.result.engine == "reference"
    assert "IMU rate" in err.value.result.engine_note


def test_an_outer_loop_that_cannot_be_fused_runs_compiled_on_its_own(monkeypatch):
    from cvdrake.diagrams import fast

    original = fast.InnerLoopKernel.__init__

    def refuse_fusion(self, *args, outer=None, **kwargs):
        if outer is not None:
            raise fast.FastEngineUnavailable("fusion refused for the test")
        original(self, *args, **kwargs)

    monkeypatch.setattr(fast.InnerLoopKernel, "__init__", refuse_fusion)
    overrides = {"trajectory.speed": 3.3, "settle_time": 1.0}
    split = diagrams.run("cascade-tracking-circle", overrides, duration=2.0, progress=False)
    monkeypatch.undo()
    fused = diagrams.run("cascade-tracking-circle", overrides, duration=2.0, progress=False)
    assert split.engine == "fast" and "outer loop not fused" in split.engine_note
    assert fused.engine_note is None
    a, b = split.series["state"].data, fused.series["state"].data
    assert np.abs(a - b).max() <= STATE_TOLERANCE


# The car: the reference's error control resolves the steering stop (a kink of x4, which
# stops at 27 deg in every run from Table 3.2's poses) only to ~1e-8 at accuracy 1e-10, so
# the car's reference runs at 1e-12; the fast engine splits its RK4 step where x4 reaches
# the stop. Measured over 5 s: 3e-9 m, 3e-9 rad (1e-10 m with no stop reached).
CAR_REFERENCE = {"integrator.accuracy": 1e-12}


def _assert_car_equivalent(fast, ref):
    a, b = fast.series["state"], ref.series["state"]
    assert np.array_equal(a.t, b.t)
    gap = np.abs(a.data[:, :4] - b.data[:, :4]).max()  # x1, x2 [m], x3, x4 [rad]
    assert 0.0 < gap <= STATE_TOLERANCE, gap
    for key in fast.metrics:
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], rel=5e-6, abs=1e-12), key


@pytest.mark.slow
def test_the_car_with_ips_noise_and_the_ekf_agrees_on_both_engines():
    fast, ref = _both("car-circle", {}, 5.0, reference=CAR_REFERENCE)
    _assert_car_equivalent(fast, ref)
    assert fast.metrics["max_steering_deg"] == pytest.approx(27.0)  # the stop was reached
    for channel in ("estimate", "measurement", "nis"):
        assert np.array_equal(fast.series[channel].t, ref.series[channel].t)
    gap = np.abs(fast.series["estimate"].data[:, :3] - ref.series["estimate"].data[:, :3])
    assert gap.max() <= STATE_TOLERANCE


@pytest.mark.slow
def test_the_car_on_a_path_without_a_closed_form_closest_point_agrees_on_both_engines():
    fast, ref = _both("car-sinusoid", {}, 5.0, reference=CAR_REFERENCE)
    _assert_car_equivalent(fast, ref)


def test_the_car_fed_the_true_state_agrees_on_both_engines():
    fast, ref = _both("car-circle", {"estimator": "none"}, 5.0, reference=CAR_REFERENCE)
    _assert_car_equivalent(fast, ref)


def test_an_ekf_that_diverges_stops_both_engines_with_the_same_message_and_time():
    # without the steering stop the first commands swing the steering past 85 deg
    messages = {}
    for engine in ("fast", "reference"):
        with pytest.raises(SimulationError) as err:
            diagrams.run("car-circle", {"steering_limit": False, "engine": engine},
                         duration=1.0, progress=False)
        assert err.value.engine == engine
        messages[engine] = str(err.value)
    assert "EKF diverged at t = 0.0201 s" in messages["fast"]
    assert messages["fast"] == messages["reference"]


@pytest.mark.parametrize("overrides, why", [
    ({"estimator": "none", "tfl.period": 0.0}, "not continuous feedback"),
    ({"estimator": "none", "log_period": 0.005}, "multiples of 10 ms"),
])
def test_a_car_loop_the_fast_engine_cannot_run_runs_on_the_reference_and_says_so(overrides,
                                                                                   why):
    try:
        result = diagrams.run("car-circle", overrides, duration=1.0, progress=False)
    except RunDiverged as err:  # 1 s is too short to converge; the engine is the point
        result = err.result
    assert result.engine == "reference"
    assert why in result.engine_note and "reference engine" in result.engine_note


def test_the_loop_builders_choose_the_engine_and_say_why_they_fell_back():
    """`build_car_loop` and `build_cv_loop` asked for the fast engine build it where it can
    run and the reference otherwise, with the one-line note."""
    from cvdrake.controllers.cv import cv_path_following
    from cvdrake.diagrams.car import build_car_loop
    from cvdrake.diagrams.cv import build_cv_loop
    from cvdrake.paths import Path

    loop, _ = build_car_loop(Path.circle(1.3), estimator=False, engine="fast")
    assert (loop.engine, loop.engine_note) == ("fast", None)
    loop, _ = build_car_loop(Path.circle(1.3), estimator=False, engine="fast",
                             log_period=0.005)
    assert loop.engine == "reference" and "multiples of 10 ms" in loop.engine_note
    assert loop.engine_note.endswith("; running the reference engine")
    path = Path.level_circle(1.0, (0.0, 0.0, -10.0))
    loop, _ = build_cv_loop(path, cv_path_following(path), engine="fast")  # continuous law
    assert loop.engine == "reference" and "not continuous feedback" in loop.engine_note
    with pytest.raises(ValueError, match="engine must be one of"):
        build_cv_loop(path, cv_path_following(path), engine="numba")


@pytest.mark.slow
def test_a_continuous_law_on_the_vehicle_blocks_runs_on_the_reference_engine():
    """tfl.period = 0 on the other vehicles: the fast engine says why not, and the
    reference closes the loop on each block's Python core (the compiled core's one output
    vector would read as an algebraic loop)."""
    r = diagrams.run("cv-other-vehicles", {"tfl.period": 0.0}, duration=0.3,
                     progress=False, plots=False)
    assert r.engine == "reference" and "not continuous feedback" in r.engine_note
    assert r.status in ("ok", "unsettled")


def test_the_attitude_loop_builder_chooses_the_engine_and_says_why_it_fell_back():
    from cvdrake.attitude_filters import ComplementaryFilter
    from cvdrake.controllers import attitude_law
    from cvdrake.diagrams.attitude import build_attitude_loop
    from cvdrake.diagrams.fast import BLOCK
    from cvdrake.params import RigidBodyParams
    from cvdrake.references import constant
    from cvdrake.sensors import NoiseProfile

    def law():
        return attitude_law("6.19", J=RigidBodyParams().J)

    loop = build_attitude_loop(law(), constant(), vehicle="satellite", engine="fast",
                               estimator=ComplementaryFilter())
    assert (loop.engine, loop.engine_note) == ("fast", None)
    assert loop.plant_or_vehicle.kernel.estimator is loop.estimator
    assert loop.plant_or_vehicle.kernel.block == BLOCK  # 100 ms per event
    noisy = build_attitude_loop(law(), constant(), vehicle="satellite", engine="fast",
                                noise=NoiseProfile("table-4.1"))
    assert noisy.plant_or_vehicle.kernel.block == BLOCK  # noise blocks of its own length
    loop = build_attitude_loop(law(), constant(), vehicle=None, body=RigidBodyParams(),
                               engine="fast")
    assert loop.engine == "reference" and "continuous time" in loop.engine_note
    loop = build_attitude_loop(law(), constant(), vehicle="satellite", engine="fast",
                               log_period=0.0015)
    assert loop.engine == "reference" and "multiples of 1 ms" in loop.engine_note


def test_the_fast_car_loop_checks_the_law_s_guard_like_the_reference():
    from cvdrake.diagrams.car import build_car_loop
    from cvdrake.diagrams.simulation import simulate
    from cvdrake.paths import Path

    def refuse(x, t):
        if t > 0.02:
            raise ValueError(f"guard: refused at t = {t:.6g} s")

    messages = []
    for engine in ("fast", "reference"):
        loop, logs = build_car_loop(Path.circle(1.3), engine=engine)
        loop.controller.guard = refuse
        with pytest.raises(SimulationError) as err:
            simulate(loop.diagram, logs, 0.1, progress=False,
                     initialize=lambda ctx, loop=loop: loop.set_state(ctx, (1.3, 0.0, 1.6)))
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "refused at t = 0.0202 s" in messages[0]


# Chapter 4: the law at 1 kHz with the truth, the thrust integrators and the sensors in one
# kernel. Measured over 5 s against the reference at 1e-10: 3e-10 rad, 1e-10 m (the same
# against the reference at 1e-12: the gap is the fast engine's RK4 error in the first
# transient); zeta2, the thrust sensor's backward difference, amplifies the thrust's 1e-10
# by 1 / (1 ms) to 4e-7 N/s.
@pytest.mark.slow
def test_chapter_4_with_sensor_noise_and_noisy_augmented_states_agrees_on_both_engines():
    fast, ref = _both("cv-quadrotor-circle", {"noise.profile": "table-4.1",
                                              "augmented_noise": True, "settle_time": 2.0}, 5.0)
    _assert_equivalent(fast, ref)
    _assert_channels_agree(fast, ref, ("extended", "transformed", "w", "thrust_torque", "pwm"))


def _assert_channels_agree(fast, ref, channels):
    """Every column of the logged `channels` within 1e-6 of the reference's, relative to
    its largest value (at least 1)."""
    for channel in channels:
        a, b = fast.series[channel], ref.series[channel]
        assert np.array_equal(a.t, b.t)
        scale = np.maximum(1.0, np.abs(b.data).max(axis=0))
        assert (np.abs(a.data - b.data) / scale).max() <= 1e-6, channel


@pytest.mark.slow
def test_chapter_4_on_the_rigid_body_with_model_error_agrees_on_both_engines():
    fast, ref = _both("cv-spline-profiles", {"speed_profile.times": [0.0, 2.0, 4.0],
                                             "settle_time": 2.0}, 5.0)
    _assert_equivalent(fast, ref)


@pytest.mark.slow
def test_chapter_4_on_every_vehicle_block_agrees_on_both_engines():
    fast, ref = _both("cv-other-vehicles", {"speed_profile.times": [0.0, 2.0, 4.0],
                                            "settle_time": 2.0}, 5.0)
    for vehicle in ("satellite", "quadrotor", "underwater", "tailsitter"):
        _assert_equivalent(fast, ref, [k for k in fast.metrics if k.startswith(vehicle)],
                           state=f"{vehicle}_state")


@pytest.mark.parametrize("overrides, why", [
    ({"tfl.period": 0.0}, "not continuous feedback"),
    ({"tfl.period": 0.002}, "at the IMU's instants"),
    ({"log_period": 0.0015}, "multiples of 1 ms"),
])
def test_a_chapter_4_loop_the_fast_engine_cannot_run_runs_on_the_reference_and_says_so(
        overrides, why):
    try:
        result = diagrams.run("cv-spline-profiles", {**overrides, "settle_time": 0.1},
                              duration=0.2, progress=False)
    except RunDiverged as err:  # 0.2 s is too short to converge; the engine is the point
        result = err.result
    assert result.engine == "reference"
    assert why in result.engine_note and "reference engine" in result.engine_note


def _chapter_4_stop(engine, guard=None, thrust=None, pitch_deg=0.0):
    """The message of a chapter-4 loop that stops: its law's guard replaced by `guard`, or
    started at the thrust `thrust` [N] or the pitch `pitch_deg`."""
    from cvdrake.controllers.cv import cv_path_following
    from cvdrake.diagrams.cv import build_cv_loop, hover_thrust
    from cvdrake.diagrams.simulation import simulate
    from cvdrake.params import RigidBodyParams
    from cvdrake.paths import Path
    from cvdrake.plants import rigid_body_state

    path = Path.level_circle(1.0, (0.0, 0.0, -10.0))
    loop, logs = build_cv_loop(path, cv_path_following(path, period=0.001), engine=engine)
    if guard is not None:
        loop.controller.guard = guard
    from cvdrake.so3 import euler_to_rotation

    x0 = rigid_body_state(R=euler_to_rotation([0.0, np.radians(pitch_deg), 0.0]),
                          chi=np.array([1.2, 0.0, -10.0]))
    start = hover_thrust(RigidBodyParams(), [0.0, 0.0]) if thrust is None else thrust
    with pytest.raises(SimulationError) as err:
        simulate(loop.diagram, logs, 0.1, progress=False,
                 initialize=lambda ctx: loop.set_state(ctx, x0, start))
    return str(err.value)


def test_the_fast_chapter_4_loop_checks_the_law_s_guard_and_decoupling_like_the_reference():
    def refuse(x, t):
        if t > 0.0234:
            raise ValueError(f"guard: refused at t = {t:.6g} s")

    guarded = [_chapter_4_stop(engine, guard=refuse) for engine in ("fast", "reference")]
    assert guarded[0] == guarded[1] and "refused at t = 0.024 s" in guarded[0]
    singular = [_chapter_4_stop(engine, thrust=0.0) for engine in ("fast", "reference")]
    assert singular[0] == singular[1]
    assert "decoupling matrix singular at t = 0 s" in singular[0]
    pitched = [_chapter_4_stop(engine, pitch_deg=86.0) for engine in ("fast", "reference")]
    assert pitched[0] == pitched[1] and "pitch theta = 86 deg at t = 0 s" in pitched[0]


@pytest.mark.slow
def test_chapter_5_on_three_rotors_agrees_on_both_engines():
    fast, ref = _both("fault-tolerant-path", {"settle_time": 3.0}, 5.0)
    _assert_equivalent(fast, ref)
    _assert_channels_agree(fast, ref, ("extended", "transformed", "w", "thrust_torque"))


@pytest.mark.slow
def test_chapter_5_on_reversible_rotors_with_sensor_noise_agrees_on_both_engines():
    fast, ref = _both("fault-tolerant-path", {
        "actuators": "rotors", "initial.position": [0.0, 0.95, 3.0], "settle_time": 2.0,
        "noise.profile": "table-4.1", "measurement": "sensors"}, 3.0)
    # the opposite rotor's force about 0 N: agreed to 1e-6 N, not to 5 digits of itself
    near_zero = ["opposite_rotor_force_min", "opposite_rotor_force_max"]
    _assert_equivalent(fast, ref, [k for k in fast.metrics if k not in near_zero])
    for key in near_zero:
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], abs=1e-6), key
    _assert_channels_agree(fast, ref, ("extended", "transformed", "w", "thrust_torque", "pwm",
                                       "rotor_forces"))


def test_a_looser_guard_set_after_the_build_lets_both_engines_fly_the_same():
    # the kernel holds the pitch bounds of the law's guard at the build; a guard that lets
    # everything pass, set later, must make the fast engine check every sample in Python
    from cvdrake.controllers.cv import cv_path_following
    from cvdrake.diagrams.cv import build_cv_loop, hover_thrust
    from cvdrake.diagrams.simulation import simulate
    from cvdrake.params import RigidBodyParams
    from cvdrake.paths import Path
    from cvdrake.plants import rigid_body_state
    from cvdrake.so3 import euler_to_rotation

    path = Path.level_circle(1.0, (0.0, 0.0, -10.0))
    x0 = rigid_body_state(R=euler_to_rotation([0.0, np.radians(86.0), 0.0]),
                          chi=np.array([1.0, 0.0, -10.0]))
    states = []
    for engine in ("fast", "reference"):
        loop, logs = build_cv_loop(path, cv_path_following(path, period=0.001),
                                   engine=engine)
        loop.controller.guard = lambda x, t: None
        series = simulate(loop.diagram, logs, 0.05, progress=False,
                          initialize=lambda ctx, loop=loop: loop.set_state(
                              ctx, x0, hover_thrust(RigidBodyParams(), [0.0, 1.4])))
        states.append(series["state"].data)
    assert np.abs(states[0] - states[1]).max() <= STATE_TOLERANCE


# Numbers are data: the body (a numeric parameter of RigidBodyPlant, lifted into the
# kernel's parameter vector), the law's inertia and gains, the outer loop's mass, gravity,
# gains and heading and the trajectory's numbers (a numeric parameter of
# PositionTrajectory) and the quadrotor's own numbers (arm, drag ratio, pwm map and cap,
# motor time constant: numeric parameters of its allocation, motors and input map, the
# time constant also the motors' lag in the kernel's RK4 steps) reach the compiled
# kernel as values, so a changed number compiles nothing.
_QUAD = "vehicle_params.quadrotor."
_CHANGED_NUMBERS = {"body.m": 1.8, "body.J": [0.033, 0.031, 0.06], "body.g": 9.7,
                    "body.k_t": 0.05, "attitude.K1": [8.0, 15.0, 5.0],
                    "position.k_x": 5.0, "position.k_v": 3.5, "trajectory.speed": 2.1,
                    "trajectory.radius": 1.4, "trajectory.center": [0.1, 0.0, -1.2],
                    "trajectory.phase": 0.3, "trajectory.ramp_time": 1.0,
                    _QUAD + "l": 0.23, _QUAD + "d": 0.018, _QUAD + "pwm_offset_kgf": 0.05,
                    _QUAD + "pwm_gain_kgf": 3.2e-5, _QUAD + "pwm_cap": 170.0,
                    _QUAD + "motor_speed_per_pwm": 4.4, _QUAD + "motor_time_constant": 0.012}


def test_a_changed_body_or_gain_compiles_nothing_on_the_fast_engine():
    from cvdrake.kernels import loaded_kernels

    first = diagrams.run("cascade-tracking-circle", {"engine": "fast", "settle_time": 0.0},
                         duration=0.5, progress=False)
    before = loaded_kernels()
    changed = diagrams.run("cascade-tracking-circle", {**_CHANGED_NUMBERS, "engine": "fast",
                                                       "settle_time": 0.0},
                           duration=0.5, progress=False)
    assert loaded_kernels() == before  # no new kernel source: nothing to compile
    assert changed.engine == "fast"
    assert changed.metrics["position_max_error"] != first.metrics["position_max_error"]


@pytest.mark.parametrize("name, structure, changed, metric", [
    ("cv-spline-profiles", {}, {"model_error.mass_scale": 1.06,
                                "model_error.inertia_scale": [1.05, 1.0, 0.95],
                                "tfl.k_yaw": [12.0, 7.0]}, "path_error_max"),
    ("car-circle", {}, {"noise.scale": 40.0, "tfl.k_transversal": [25.0, 20.0, 10.0]},
     "estimation_error_rms_x1"),
    ("attitude-flips", {"estimator": "complementary", "noise.profile": "table-4.1",
                        "noise.gyro_bias": [0.01, 0.0, 0.0]},
     {"reference.rate": 1.7, "reference.axis": [0.0, 1.0, 0.2], "filter.k_P": 80.0,
      "noise.gyro_bias_walk": 1e-3}, "final_attitude_error"),
    ("attitude-sinusoid", {}, {"reference.amplitude_deg": 30.0, "reference.frequency": 0.8},
     "max_torque"),
    ("cascade-pathfollow-circle", {"settle_time": 0.0},
     {"trajectory.radius": 1.3, "trajectory.center": [0.2, -0.1, -1.2],
      "trajectory.speed": 1.5}, "position_max_error"),
    ("fault-tolerant-path", {}, {"rotors.l": 0.23, "rotors.d": 0.018}, "path_error_max"),
    ("fault-tolerant-path", {"actuators": "rotors", "initial.position": [0.0, 0.95, 3.0]},
     {"rotors.l": 0.19, "rotors.d": 0.014, "rotors.pwm_cap": 170.0,
      "rotors.motor_speed_per_pwm": 4.4}, "rotor_force_max"),
    ("cascade-pathfollow-circle", {"settle_time": 0.0, "trajectory.kind": "sinusoid"},
     {"trajectory.amplitude": 0.6, "trajectory.wavenumber": 1.2, "trajectory.center":
      [0.1, 0.2, -1.1]}, "position_max_error"),
    ("car-circle", {}, {"path.radius": 1.5, "path.center": [0.2, 0.1], "path.speed": 0.35,
                        "linkage_error_deg": 5.0, "ips_marker_offset": [0.01, 0.0],
                        "ekf.substeps": 3}, "estimation_error_rms_x1"),
    ("car-sinusoid", {}, {"path.amplitude": 0.6, "path.wavenumber": 1.2},
     "estimation_error_rms_x2"),
    ("cv-quadrotor-circle", {"settle_time": 0.0},
     {"path.radius": 1.2, "path.center": [0.1, 0.0, -10.0], "path.speed": 0.8, "yaw": 0.2},
     "path_error_max"),
    ("cv-spline-profiles", {}, {"path.coefficients": [0.1, 0.5, -0.08, 0.003, 0.0],
                                "path.height": 2.5, "speed_profile.speeds": [0.8, 0.0, -1.0],
                                "yaw.amplitude": 0.5}, "yaw_error_rms"),
    ("fault-tolerant-path", {}, {"path.speed": 0.25, "path.domain": [-4.0, 28.0]},
     "path_error_max"),
])
@pytest.mark.slow
def test_models_noise_filters_and_references_are_data_of_the_kernels(name, structure, changed,
                                                                     metric):
    """The controller's model in chapter 4 (a variable of the TFL formulas), the car's EKF
    covariances (from the noise scale), an attitude reference's and a filter's numbers,
    the bias's walk, the gains, the path, speed and height the outer loop of §7.2
    follows, chapter 5's arm and drag ratio (the law's input map and the rotor block's)
    and pwm numbers, and in chapters 3-5 the path's numbers and domain, the references'
    (speed, speed profile, yaw), the car's linkage error, marker offset and EKF steps: a
    new value compiles nothing, and the fast run's metrics are the reference's."""
    from cvdrake.kernels import loaded_kernels

    base = {"engine": "fast", **structure}
    first = diagrams.run(name, base, duration=0.3, progress=False)
    before = loaded_kernels()
    fast = diagrams.run(name, {**base, **changed}, duration=0.3, progress=False)
    assert loaded_kernels() == before and fast.engine == "fast"
    assert fast.metrics[metric] != first.metrics[metric]
    ref = diagrams.run(name, {**base, **changed, "engine": "reference",
                              "integrator.accuracy": 1e-12}, duration=0.3, progress=False)
    assert fast.metrics[metric] == pytest.approx(ref.metrics[metric], rel=1e-4)


@pytest.mark.slow
def test_the_fast_engine_flies_a_changed_body_like_the_reference():
    fast, ref = _both("cascade-tracking-circle", {**_CHANGED_NUMBERS, "settle_time": 1.0}, 2.0)
    _assert_equivalent(fast, ref)


def _recovery_runs(duration, failure_time, seed=0, **detector):
    """A rotor failing in flight (`build_fault_recovery_loop`, the scenario's vehicle and
    path, Table 4.1 noise) on both engines: {engine: series, or the SimulationError}."""
    from cvdrake.diagrams.fault_recovery import build_fault_recovery_loop
    from cvdrake.diagrams.scenarios import rotor_failure
    from cvdrake.diagrams.vehicles import fault_tolerant_quadrotor
    from cvdrake.diagrams.simulation import IntegratorSettings, simulate
    from cvdrake.plants import rigid_body_state
    from cvdrake.sensors import NoiseProfile

    config = rotor_failure._defaults()
    config["duration"] = duration
    quad = fault_tolerant_quadrotor(config)
    path, space = rotor_failure._paths(config)
    x0 = rigid_body_state(chi=np.array(config["initial"]["position"], float))
    runs = {}
    for engine in ("fast", "reference"):
        loop, logs = build_fault_recovery_loop(
            path, config["path"]["height"], config["path"]["speed"], quad, space_path=space,
            noise=NoiseProfile("table-4.1"), failure_time=failure_time,
            detector={**config["detector"], **detector}, engine=engine)
        assert loop.engine == engine
        try:
            runs[engine] = simulate(loop.diagram, logs, duration, seed=seed, progress=False,
                                    settings=IntegratorSettings(accuracy=1e-10),
                                    initialize=lambda ctx: loop.set_state(ctx, x0))
        except SimulationError as err:
            runs[engine] = err
    return runs


@pytest.mark.parametrize("failure_time", [0.5, 0.5005])
@pytest.mark.slow
def test_a_rotor_failing_in_flight_agrees_on_both_engines_through_detection_and_switch(
        failure_time):
    """The failure at a sample instant (0.5 s) or inside a sample (where the fast engine
    splits its RK4 steps), caught 3 ms later: states to 1e-8, every logged channel to 1e-6
    of its scale, the detector's and the switch's decisions to the sample."""
    runs = _recovery_runs(1.0, failure_time)
    fast, ref = runs["fast"], runs["reference"]
    a, b = fast["state"], ref["state"]
    assert np.array_equal(a.t, b.t)
    Ra, Rb = rotations(a), rotations(b)
    assert max(np.linalg.norm(Ra[k].T @ Rb[k] - np.eye(3)) for k in range(len(Ra))) \
        <= STATE_TOLERANCE
    assert np.abs(a.data[:, 12:15] - b.data[:, 12:15]).max() <= STATE_TOLERANCE
    for channel in ("mode", "switched_at", "declared_at"):
        assert np.array_equal(fast[channel].data, ref[channel].data), channel
    assert fast["declared_at"].data[-1, 0] == pytest.approx(0.503, abs=1e-12)
    assert fast["switched_at"].data[-1, 0] == pytest.approx(0.504, abs=1e-12)
    for channel in ("thrust_torque", "rotor_forces", "pwm", "motor_speeds", "residuals",
                    "residual_peak", "extended", "transformed"):
        x, y = fast[channel].data, ref[channel].data
        scale = np.maximum(1.0, np.abs(y).max(axis=0))
        assert (np.abs(x - y) / scale).max() <= 1e-6, channel


def test_a_false_alarm_stops_both_engines_alike():
    """A threshold below the motor-speed noise's bound trips on noise before the failure:
    another rotor than the one the law is for stops both runs with the same line at the
    same sample, or both declare the same rotor at the same instant."""
    runs = _recovery_runs(0.3, 0.25, seed=2, threshold=2.0)
    fast, ref = runs["fast"], runs["reference"]
    if isinstance(ref, SimulationError):
        assert isinstance(fast, SimulationError)
        assert str(fast) == str(ref) and "reported failed" in str(ref)
        assert fast.time == ref.time < 0.25
    else:
        assert np.array_equal(fast["declared_at"].data, ref["declared_at"].data)
        assert 0.0 <= ref["declared_at"].data[-1, 0] < 0.25


@pytest.mark.slow
def test_rotor_failure_in_flight_scores_alike_on_both_engines():
    fast, ref = _both("rotor-failure-in-flight", {"failure.time": 0.5}, 6.5,
                      reference={"integrator.accuracy": 1e-8})
    assert fast.status == "ok"
    _assert_equivalent(fast, ref, tolerance=SPIN_TOLERANCE)


def test_a_rotor_failure_with_other_numbers_and_duration_compiles_nothing():
    """The failure time, the vehicle's mass, drag and motor time constant (the motors'
    lag in the RK4 steps), the detector's threshold and latency are data of the recovery
    kernel, and the paths' domain is rounded out, so a nearby duration shares the kernel
    too."""
    from cvdrake.kernels import loaded_kernels

    first = diagrams.run("rotor-failure-in-flight", {"failure.time": 1.0}, duration=7.0,
                         progress=False)
    before = loaded_kernels()
    changed = diagrams.run("rotor-failure-in-flight", {
        "failure.time": 1.2345, "body.m": 1.25, "body.k_r": 0.012, "detector.threshold": 35.0,
        "detector.latency": 0.002, "rotors.motor_time_constant": 0.004}, duration=7.5,
        progress=False)
    assert loaded_kernels() == before and changed.engine == "fast"
    assert changed.status == first.status == "ok"
    # the failure inside the sample from 1.234 s, declared at 1.237 s (two samples past the
    # threshold), the switch at the first sample 2 ms (the latency) after that
    assert changed.metrics["detection_delay"] == pytest.approx(1.237 - 1.2345, abs=1e-9)
    assert changed.metrics["switch_delay"] == pytest.approx(1.239 - 1.2345, abs=1e-9)
