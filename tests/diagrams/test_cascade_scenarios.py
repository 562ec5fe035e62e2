import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.metrics import attitude_errors, rotations
from cvdrake.diagrams.simulation import RunDiverged


# checks: (7.5) (7.8) -- commanded tilt atan of v^2 / r g
@pytest.mark.parametrize("speed,max_rms,tilt", [(1.2, 0.01, (6.0, 12.0)),
                                                 (3.3, 0.03, (40.0, 55.0))])
def test_tracking_circle_with_table_4_1_noise(speed, max_rms, tilt):
    r = diagrams.run("cascade-tracking-circle", {"trajectory.speed": speed}, duration=8.0,
                     seed=2)
    m = r.metrics
    assert r.status == "ok"
    assert m["position_rms_error"] <= max_rms
    assert tilt[0] <= m["max_tilt_command_deg"] <= tilt[1]
    # centripetal acceleration against gravity: the commanded tilt is atan(v^2 / (r g))
    assert m["max_tilt_command_deg"] == pytest.approx(np.degrees(np.arctan(speed ** 2 / 9.8)),
                                                      abs=1.0)
    assert m["attitude_error_rms"] < 0.01
    assert m["saturation_fraction"] < 0.05


@pytest.mark.parametrize("vehicle,yaw_torque", [("quadrotor", 1e-6), ("satellite", 1e-6)])
def test_the_first_samples_steer_toward_the_true_initial_attitude(vehicle, yaw_torque):
    """Started on the circle at the reference attitude (yaw 90 deg), noise off: Lambda is 0
    at t = 0 and there is no yaw torque spike toward yaw 0."""
    r = diagrams.run("cascade-tracking-circle", {"vehicle": vehicle, "noise.profile": "none",
                                                 "initial.position": [1.0, 0.0, -1.0],
                                                 "settle_time": 0.2}, duration=0.3)
    s = r.series
    lam = attitude_errors(rotations(s["state"]), rotations(s["attitude_reference"]))
    assert lam[0] < 1e-9 and np.max(lam) < 1e-3
    assert np.max(np.abs(s["torque"]["tau_z"][:5])) < yaw_torque


def test_a_circle_at_speed_zero_hovers_with_the_fixed_heading():
    r = diagrams.run("cascade-tracking-circle", {"trajectory.speed": 0.0, "plant": "python",
                                                 "noise.profile": "none",
                                                 "settle_time": 0.5}, duration=1.0)
    assert r.status == "ok"
    assert np.all(np.isfinite(r.series["attitude_reference"].data))
    assert np.allclose(r.series["trajectory"].data[:, 0:3], [1.0, 0.0, -1.0])


@pytest.mark.parametrize("overrides", [
    {"trajectory.kind": "figure-eight", "trajectory.size": 2.0, "trajectory.speed": 1.0,
     "trajectory.ramp_time": 1.0, "initial.position": [0.0, 0.0, -1.0]},
    {"trajectory.kind": "line", "trajectory.direction": [1.0, 1.0, 0.0],
     "trajectory.speed": 1.0, "trajectory.ramp_time": 1.0,
     "initial.position": [0.0, 0.0, -1.0]},
    {"trajectory.radius": 2.0, "trajectory.center": [1.0, 1.0, -2.0],
     "trajectory.ramp_time": 1.0, "initial.position": [3.0, 1.0, -2.0]},
])
def test_other_trajectories_from_the_config(overrides):
    r = diagrams.run("cascade-tracking-circle", {**overrides, "noise.profile": "none",
                                                 "settle_time": 1.5}, duration=2.0)
    assert r.status == "ok" and r.metrics["position_max_error"] < 0.02
    p = r.series["trajectory"].data[:, 0:3]
    assert np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) > 0.5  # it moved


@pytest.mark.parametrize("name,kind", [
    ("cascade-tracking-circle", "hover"), ("cascade-tracking-circle", "circle"),
    ("cascade-tracking-circle", "line"), ("cascade-tracking-circle", "figure-eight"),
    ("cascade-pathfollow-circle", "circle"), ("cascade-pathfollow-circle", "line"),
    ("cascade-pathfollow-circle", "sinusoid")])
def test_every_documented_trajectory_kind_flies_at_its_defaults(name, kind):
    """Each kind the scenarios document, with every other key at its default and the
    scenario's own 20 s: within centimetres of it (the figure eight's 2 m lobes: its
    velocity heading turns through pi at each crossing, which 1 m lobes at 1.2 m/s ask
    faster than the rotors' drag can yaw)."""
    r = diagrams.run(name, {"trajectory.kind": kind}, progress=False)
    assert r.status == "ok", r.reason
    assert r.metrics["position_rms_error"] < 0.015
    assert r.metrics["position_max_error"] < 0.03
    assert r.metrics["saturation_fraction"] < 0.01


def test_trajectory_keys_that_the_kind_does_not_read_are_refused():
    with pytest.raises(ConfigError, match="'trajectory.radius' does not apply to "
                                          "trajectory.kind 'line'"):
        diagrams.run("cascade-tracking-circle", {"trajectory.kind": "line",
                                                 "trajectory.radius": 2.0}, duration=6.0)
    with pytest.raises(ConfigError, match="trajectory.kind"):
        diagrams.run("cascade-tracking-circle", {"trajectory.kind": "spiral"}, duration=6.0)
    with pytest.raises(ConfigError, match="trajectory.radius"):
        diagrams.run("cascade-tracking-circle", {"trajectory.radius": 0.0}, duration=6.0)


def test_a_user_trajectory_from_python_and_a_changed_body():
    from cvdrake.diagrams.cascade import build_cascade, cascade_defaults
    from cvdrake.diagrams.simulation import simulate
    from cvdrake.references import trajectory_function

    def climb(t):  # 0.2 m/s up (z down), from the hover point
        return [[1.0, 0.0, -1.0 - 0.2 * t], [0.0, 0.0, -0.2], [0.0] * 3, [0.0] * 3, [0.0] * 3]

    cfg = cascade_defaults(2.0, initial={"position": [1.0, 0.0, -1.0],
                                         "rotvec": [0.0, 0.0, 0.0]})
    cfg["noise"]["profile"] = "none"
    cfg["body"]["m"] = 2.0
    build = build_cascade(cfg, trajectory=trajectory_function(climb))
    assert build.cascade.vehicle.body.m == 2.0 and build.cascade.outer.body.m == 2.0
    series = simulate(build.diagram, build.logs, 2.0, initialize=build.initialize)
    z = series["state"]["z"]
    assert z[-1] == pytest.approx(-1.4, abs=0.01)
    # at rest against a climb of 0.2 m/s: u_t = m (g + k_v 0.2) from the first sample
    assert series["thrust"]["u_t"][0] == pytest.approx(2.0 * (9.8 + 4.0 * 0.2), rel=1e-9)


def test_body_keys_change_the_flown_vehicle():
    r = diagrams.run("cascade-upside-down", {"noise.profile": "none", "body.m": 2.0,
                                             "body.J": [0.04, 0.04, 0.07],
                                             "initial.rotvec": [0.0, 0.0, 0.0],
                                             "settle_time": 0.5}, duration=1.0)
    assert r.series["thrust"]["u_t"][0] == pytest.approx(2.0 * 9.8, rel=1e-9)
    assert r.metrics["position_max_error"] < 1e-6


def test_a_model_error_on_the_plant_changes_the_body_flown_and_not_the_controllers_model():
    from cvdrake.diagrams.cascade import build_cascade
    from cvdrake.diagrams.runner import resolved_config

    for engine in ("reference", "fast"):
        config = resolved_config("cascade-upside-down", {
            "noise.profile": "none", "initial.rotvec": [0.0, 0.0, 0.0], "engine": engine,
            "model_error.mass_scale": 1.1, "model_error.inertia_scale": [1.2, 0.9, 1.0],
            "settle_time": 0.5}, 1.0)
        built = build_cascade(config)
        assert built.vehicle.body.m == pytest.approx(1.65 * 1.1)
        assert np.diag(built.vehicle.body.J) == pytest.approx([0.0347 * 1.2, 0.0347 * 0.9,
                                                               0.0605])
        # the controllers keep the nominal body: the inner law's J, the outer loop's m
        assert np.diag(built.cascade.inner.J) == pytest.approx([0.0347, 0.0347, 0.0605])
        if engine == "reference":
            assert built.cascade.outer.body.m == 1.65
    # on the controllers' side: the body flown is `body`, the laws' model the scaled one
    config = resolved_config("cascade-upside-down", {
        "engine": "reference", "model_error.applies_to": "controller",
        "model_error.mass_scale": 1.1, "model_error.inertia_scale": [1.2, 0.9, 1.0]}, 1.0)
    built = build_cascade(config)
    assert built.vehicle.body.m == 1.65 and built.cascade.outer.body.m == pytest.approx(1.815)
    assert np.diag(built.cascade.inner.J) == pytest.approx([0.0347 * 1.2, 0.0347 * 0.9, 0.0605])
    # in flight: the outer loop asks for the nominal hover thrust, and the heavier plant
    # sinks until its integral-free loop settles below the target
    r = diagrams.run("cascade-upside-down", {"noise.profile": "none",
                                             "model_error.mass_scale": 1.1,
                                             "initial.rotvec": [0.0, 0.0, 0.0],
                                             "settle_time": 0.5}, duration=2.0)
    assert r.series["thrust"]["u_t"][0] == pytest.approx(1.65 * 9.8, rel=1e-9)
    assert r.series["state"]["z"][-1] > -1.0 + 0.1  # z down: 0.1 m or more below


def test_integral_action_removes_the_sag_of_a_heavier_plant_up_to_its_anti_windup_bound():
    # 20 % more mass than the model: the integral-free loop sits 0.2 g / k_x = 0.49 m low;
    # with k_i = 2 (poles -2.84, -0.58 +- 0.61i) the sag decays; a bound of 1 m/s^2 on the
    # integral term leaves (1.96 - 1) / 4 = 0.24 m of it; the reference engine agrees
    base = {"noise.profile": "none", "model_error.mass_scale": 1.2,
            "initial.rotvec": [0.0, 0.0, 0.0], "settle_time": 8.0}
    sag, runs = {}, {}
    for name, extra in (("none", {}), ("integral", {"position.k_i": 2.0}),
                        ("bounded", {"position.k_i": 2.0, "position.integral_limit": 1.0})):
        runs[name] = diagrams.run("cascade-upside-down", {**base, **extra}, duration=12.0)
        assert runs[name].status == "ok" and runs[name].engine == "fast"
        sag[name] = runs[name].series["state"]["z"][-1] - \
            runs[name].series["trajectory"]["pz"][-1]
    assert sag["none"] == pytest.approx(0.2 * 9.8 / 4.0, abs=2e-3)
    assert 0 < sag["integral"] < 1e-3  # 0.44 mm at 12 s
    assert sag["bounded"] == pytest.approx((0.2 * 9.8 - 1.0) / 4.0, abs=1e-4)
    reference = diagrams.run("cascade-upside-down", {
        **base, "position.k_i": 2.0, "position.integral_limit": 1.0, "engine": "reference",
        "settle_time": 2.0}, duration=4.0)
    fast = runs["bounded"].series["state"]
    n = len(reference.series["state"].t)
    assert np.abs(reference.series["state"].data - fast.data[:n]).max() < 1e-6


def test_the_thrust_projection_is_u_t_times_the_cosine_between_the_thrust_axes():
    from cvdrake.controllers.position import ThrustProjection
    from cvdrake.so3 import exp

    block = ThrustProjection()
    ctx = block.CreateDefaultContext()
    R_d, R = exp(np.array([0.1, -0.2, 0.3])), exp(np.array([0.7, 0.4, -0.2]))
    block.GetInputPort("thrust").FixValue(ctx, [16.0])
    block.GetInputPort("R").FixValue(ctx, R.reshape(9))
    block.GetInputPort("reference").FixValue(ctx, np.concatenate([R_d.reshape(9), np.zeros(6)]))
    assert block.GetOutputPort("thrust").Eval(ctx)[0] == pytest.approx(
        16.0 * R_d[:, 2] @ R[:, 2], rel=1e-14)
    assert block.ToSymbolic() is not None  # the fast engine's form


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_with_the_thrust_projection_an_upside_down_start_falls_less(engine):
    # 178 deg from R_d the projected thrust u_t cos(178 deg) is negative (the mixer keeps the
    # torque inside the rotor limits), where the plain u_t pushes the body down while it
    # turns over: its lowest point is 5 cm higher, the same on both engines
    base = {"noise.profile": "none", "settle_time": 6.0, "engine": engine}
    runs = {p: diagrams.run("cascade-upside-down", {**base, "position.thrust_projection": p},
                            duration=7.0) for p in (False, True)}
    lowest = {p: r.series["state"]["z"].max() for p, r in runs.items()}  # z down
    assert lowest[False] == pytest.approx(2.562, abs=2e-3)
    assert lowest[True] == pytest.approx(2.507, abs=2e-3)
    assert all(r.status == "ok" and r.metrics["recovered"] == 1.0 for r in runs.values())


def test_initial_body_rates_start_the_cascade_spinning():
    r = diagrams.run("cascade-upside-down", {"noise.profile": "none",
                                             "initial.rotvec": [0.0, 0.0, 0.0],
                                             "initial.omega": [2.0, -1.0, 0.5],
                                             "settle_time": 2.0}, duration=3.0)
    state = r.series["state"]
    assert [state["Omega1"][0], state["Omega2"][0], state["Omega3"][0]] == \
        pytest.approx([2.0, -1.0, 0.5])
    assert r.metrics["recovered"] == 1.0 and r.metrics["position_max_error"] < 0.3  # 0.16 m


def test_upside_down_recovery_without_negative_rotor_force():
    r = diagrams.run("cascade-upside-down", {"noise.profile": "none", "settle_time": 6.0},
                     duration=7.0)
    m = r.metrics
    assert m["recovered"] == 1.0 and m["recovery_time"] < 10.0
    assert m["min_rotor_force"] >= 0.0
    assert 0.5 < m["altitude_loss"] < 10.0
    assert m["position_max_error"] < 0.05


def test_headline_demo_recovers_from_upside_down_then_flies_the_fast_circle():
    # shortened to 14 s: errors judged over the last 2 s at 3.3 m/s
    r = diagrams.run("demo", duration=14.0, seed=1)
    m = r.metrics
    assert r.config["noise"]["profile"] == "table-4.1"
    assert r.config["trajectory"]["speed"] == 3.3
    assert m["recovered"] == 1.0 and m["recovery_time"] < 5.0
    assert m["min_rotor_force"] >= 0.0 and m["altitude_loss"] > 1.0
    assert m["position_rms_error"] < 0.03 and 40.0 <= m["max_tilt_command_deg"] <= 55.0


@pytest.mark.parametrize("name", ["cascade-tracking-satellite", "cascade-tracking-tailsitter",
                                  "cascade-reposition-underwater"])
def test_other_vehicles_follow_references_they_can_follow(name):
    r = diagrams.run(name, {"settle_time": 5.0}, duration=7.0, seed=1)
    assert r.metrics["position_rms_error"] < 0.01
    assert r.metrics["attitude_error_rms"] < 0.01


def test_without_attitude_priority_the_upside_down_start_is_lost_and_reported_diverged():
    with pytest.raises(RunDiverged, match="position error .* beyond its bound 10 m") as err:
        diagrams.run("cascade-upside-down", {"noise.profile": "none", "mixer": "clip",
                                             "settle_time": 3.0}, duration=4.0)
    assert err.value.result.status == "diverged" and err.value.result.metrics == {}


def test_fixed_heading_at_3_3_m_s_asks_for_more_yaw_torque_than_the_rotors_have():
    with pytest.raises(RunDiverged, match="position_max_error") as err:
        diagrams.run("cascade-tracking-circle", {"trajectory.speed": 3.3,
                                                 "position.heading_mode": "fixed",
                                                 "noise.profile": "none"}, duration=7.0)
    m = err.value.result.metrics
    assert m["position_rms_error"] > 0.1
    assert m["saturation_fraction"] > 0.1


@pytest.mark.parametrize("speed,max_rms,tilt", [(1.2, 0.01, (6.0, 12.0)),
                                                 (3.3, 0.03, (40.0, 55.0))])
def test_path_following_circle_with_table_4_1_noise(speed, max_rms, tilt):
    r = diagrams.run("cascade-pathfollow-circle", {"trajectory.speed": speed}, duration=7.0,
                     seed=2)
    assert r.metrics["position_rms_error"] <= max_rms
    assert tilt[0] <= r.metrics["max_tilt_command_deg"] <= tilt[1]
    assert r.metrics["saturation_fraction"] < 0.05


@pytest.mark.parametrize("overrides", [
    {"trajectory.kind": "line", "trajectory.direction": [0.0, 1.0, 0.0],
     "initial.position": [0.1, 0.0, -1.0]},
    {"trajectory.kind": "sinusoid", "trajectory.amplitude": 0.5, "trajectory.wavenumber": 1.0,
     "trajectory.speed": 0.8, "initial.position": [0.0, 0.6, -1.0]},
])
def test_path_following_other_paths(overrides):
    r = diagrams.run("cascade-pathfollow-circle", {**overrides, "noise.profile": "none",
                                                   "settle_time": 3.5}, duration=4.0)
    assert r.metrics["position_max_error"] < 0.02


def test_integral_action_on_a_path_following_run_is_refused_not_ignored():
    with pytest.raises(ValueError, match="position.k_i: integral action is the tracking"):
        diagrams.run("cascade-pathfollow-circle", {"position.k_i": 2.0}, duration=1.0)
