"""Chapter-4 experiments: path following for the C_V class by dynamic extension and
transverse feedback linearisation (controller (4.23), `cvdrake.controllers.cv`).

* `cv-spline-profiles` (§4.5): the rigid body of §4.5 (m = 4.493 kg, J = diag(0.177, 0.177,
  0.344)) on the spline (lambda, p(lambda), 3) (ERRATA 8: `cvdrake.paths.SPLINE_COEFFICIENTS`;
  z down, so the path lies 3 m below the origin's plane) at the speed profile 1 m/s for
  20 s, stopped for 20 s, -1 m/s after, the yaw following sin t, 60 s, with the model
  error of §4.5: the controller's model has J 10 % and m 1 % larger than the body's.

* `cv-quadrotor-circle` (§4.6): the quadrotor block (pwm map (2.9), first-order motors,
  pwm cap 160) on the unit circle 10 m up at 1 m/s, its states from the IMU (angles, rates,
  1 kHz) and the IPS (position, velocity, 100 Hz): `--set noise.profile=none` (§4.6.1, the
  default) or `table-4.1` (§4.6.2), and `--set augmented_noise=true` (§4.6.3: the law reads
  zeta from the thrust sensor, thrust from the measured motor speeds and its backward
  difference, instead of its own integrators). `--set measurement=state` feeds the true
  state instead of the sensors; `model_error` as for the spline (exact by default);
  `rotors.motor_time_constant` [s] (0.02; 0: static motors); `body` the quadrotor's.

* `cv-other-vehicles`: the spline of §4.5 with the yaw sin t, flown by every registered
  C_V vehicle block with all its rotors (the thesis: any vehicle of the class follows any
  admissible curve), each with its own body as the controller's model, fed its true state;
  a vehicle whose input map does not reach all of (u_t, tau) (rank below 4 at hover, e.g.
  the underwater vehicle's tau_z = 0) still flies, and the table `vehicles` says in one
  line what it cannot do.

* `cv-vs-cascade-noise`: chapter 4's controller against chapter 7's cascade (the
  path-following outer loop of §7.2 over (6.19), `cascade-pathfollow-circle`) on the same
  circle at the same speed from the same start, same seed, Table 4.1 noise: the thesis'
  reason for chapters 6-7 (§4.6.3, Remark 4.6.1, §8.1). Chapter 4 flies twice, on its own
  integrators and on noisy augmented states (both fly the `body` table, the quadrotor's by
  default); the metrics are each run's path error and their ratios to the cascade's,
  whatever they show.

The truth is the rigid body on SO(3), the controller's model the Euler chart (4.13)
(`cvdrake.diagrams.cv`); the law samples the true state at `tfl.period` (0:
continuous) and keeps the thrust and its rate in its own integrators.

`engine` ("fast", the default, or "reference"; `cvdrake.diagrams.cv`): the fast engine
runs the law at 1 kHz from t = 0 (`tfl.period` = 0.001) and logs on the 1 ms grid;
another period (0: continuous feedback) or log period runs on the reference engine, and
the run says so in one line.

Keys: `path` (`coefficients` a0..a4, `height` [m], `domain` of lambda; the run must stay
inside it), `speed_profile` (`times` [s] from 0, `speeds` [m/s]: speed k from time k on),
`yaw` (`kind` "sine" or "constant", `amplitude` [rad] (the constant for "constant"),
`frequency` [rad/s]), `body` (`m` [kg], `J` [kg m^2], `g`, `k_t`, `k_r`: the body flown),
`model_error` (`applies_to` "controller" by default: the controller's model is `body` with
the factors `mass_scale` and `inertia_scale` per axis, 1 the exact model; "plant": the body
flown is, the model keeps `body`; `cvdrake.diagrams.vehicles.model_error_bodies`), `initial`
(`position` [m], `euler_deg` [deg], `velocity` [m/s]; at rest in attitude, with the
thrust that holds the altitude), `tfl` (`period` [s], gains `k_transversal` (4),
`k_tangential` (4, k1 = 0 for a speed profile), `k_yaw` (2); `cvdrake.controllers.cv`),
`settle_time` [s] (the transient the path metrics leave out).

Metrics: `path_error_max` (m, the largest distance to the path after `settle_time`),
`speed_error_max_<k>` (m/s, |eta12 - speed k| over segment k from 3 s into it to its end),
`stop_drift` (m, the arc length moved in the stopped segments from 3 s into them to their
end), `yaw_error_rms` (rad, after `settle_time`), `det_D_start` (the decoupling
determinant of the controller's model at the start, ERRATA 22) and `relative_degree_sum`
(14: {4, 4, 4, 2}, no internal dynamics). The table `derivation` lists the relative degree
and det D. `cv-quadrotor-circle` reports `path_error_rms` and `path_error_max` (m, after
`settle_time`), `xi_rms` (the eight transversal coordinates xi_ji as the law computes
them, RMS over them and over the samples after `settle_time`), `saturation_fraction`,
`pwm_std` (the pwm's standard deviation about its 0.1 s moving mean, mean over the rotors)
and `zeta2_noise_std` (N/s, the same for the zeta2 the law reads). A run stops where the
law is singular (thrust 0, pitch beyond 85 deg), diverges when the body gets farther than
10 m from the path or faster than 20 m/s, and ends as diverged when `path_error_max`
exceeds 0.1 m. `cv-other-vehicles` reports per vehicle `<vehicle>_path_error_max`,
`<vehicle>_yaw_error_rms`, `<vehicle>_saturation_fraction` and `<vehicle>_input_rank`; a
vehicle's run that stops is a line of the table and no metrics. `cv-vs-cascade-noise`
reports `<run>_path_error_rms` and `<run>_path_error_max` (m, after `settle_time`) for the
runs `cascade`, `cv` and `cv_augmented`, `<run>_height_offset` (m, the mean of z - z_path
after `settle_time`, positive below the path), and `cv_to_cascade`,
`cv_augmented_to_cascade` (ratios of the RMS errors).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import asdict
from typing import Callable, NamedTuple

import numpy as np

from cvdrake.controllers.cv import CV_GAINS, cv_path_following, speed_profile, yaw_reference
from cvdrake.params import QuadrotorParams, RigidBodyParams
from cvdrake.paths import SPLINE_COEFFICIENTS, Path
from cvdrake.plants import rigid_body_state
from cvdrake.sampled import wrap
from cvdrake.so3 import euler_to_rotation
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.cv import build_cv_loop, cv_bounds, fly_cv_loop, hover_thrust
from cvdrake.diagrams.metrics import limit_feasibility, path_distances
from cvdrake.diagrams.plotting import stacked_axes
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.scene import (
    Scene,
    curve_of_path,
    inertia_box,
    rigid_body_body,
    vehicle_kind,
)
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, SimulationError
from cvdrake.diagrams.vehicles import (
    body_from_table,
    body_table,
    model_error_bodies,
    model_error_table,
)

__all__ = ["profile_metrics", "quadrotor_metrics", "input_rank"]

_SETTLE_IN_SEGMENT = 3.0  # s: the speed metrics start this long into each segment
_LIMITS = {"path_error_max": 0.1}


def _defaults():
    return {
        "duration": 60.0,
        "log_period": 0.01,
        "engine": "fast",
        "path": {"coefficients": list(SPLINE_COEFFICIENTS), "height": 3.0,
                 "domain": [-5.0, 25.0]},
        "speed_profile": {"times": [0.0, 20.0, 40.0], "speeds": [1.0, 0.0, -1.0]},
        "yaw": {"kind": "sine", "amplitude": 1.0, "frequency": 1.0},
        "body": body_table(RigidBodyParams()),
        "model_error": model_error_table("controller", 1.01, [1.1, 1.1, 1.1]),
        "initial": {"position": [0.0, -0.5, 2.5], "euler_deg": [0.0, 0.0, 0.0],
                    "velocity": [0.0, 0.0, 0.0]},
        "tfl": {"period": 0.001, "k_transversal": list(CV_GAINS["transversal"]),
                       "k_tangential": list(CV_GAINS["tangential"]),
                       "k_yaw": list(CV_GAINS["yaw"])},
        "settle_time": 10.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


_RANGES = {
    "tfl.period": (0.0, 0.1), "tfl.k_transversal": (0.0, 1e8),
    "tfl.k_tangential": (0.0, 1e8),
}


def _path(config):
    p = config["path"]
    if not p["domain"][0] < p["domain"][1]:
        raise ConfigError(f"config key 'path.domain': need lo < hi, got {p['domain']}")
    try:
        return Path.spline(p["coefficients"], p["height"], p["domain"])
    except ValueError as err:
        raise ConfigError(f"config key 'path': {err}") from None


def _profile(config):
    times, speeds = config["speed_profile"]["times"], config["speed_profile"]["speeds"]
    if len(times) != len(speeds) or times[0] != 0.0 or any(
            b <= a for a, b in zip(times, times[1:])):
        raise ConfigError("config key 'speed_profile': need as many times as speeds, "
                          f"increasing from 0, got times {times}")
    return list(zip(times, speeds))


def _yaw(config):
    y = config["yaw"]
    if y["kind"] == "constant":
        return yaw_reference(y["amplitude"])
    return yaw_reference("sine", y["amplitude"], y["frequency"])


def profile_metrics(series, profile, settle_time, yaw):
    """The speed, stop and yaw metrics of the module doc."""
    tr = series["transformed"]
    t, eta11, eta12 = tr.t, tr["eta11"], tr["eta12"]
    m = {}
    bounds = [b for b, _ in profile[1:]] + [t[-1] + 1e-9]
    drift = 0.0
    for k, ((start, speed), end) in enumerate(zip(profile, bounds)):
        seg = (t >= start + _SETTLE_IN_SEGMENT) & (t < end)
        if not seg.any():
            continue
        m[f"speed_error_max_{k + 1}"] = float(np.max(np.abs(eta12[seg] - speed)))
        if speed == 0.0:
            drift = max(drift, float(np.ptp(eta11[seg])))
    m["stop_drift"] = drift
    late = t >= settle_time
    psi = series["extended"]["psi"]
    ref = np.array([yaw(tt)[0] for tt in t])
    err = wrap(psi - ref, 2 * np.pi)
    m["yaw_error_rms"] = float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else float("nan")
    return m


def _profiles_figure(title, profile, yaw):
    def make(series):
        tr, ext = series["transformed"], series["extended"]
        t = tr.t
        times = np.array([p[0] for p in profile])
        ref = np.array([profile[max(int(np.searchsorted(times, tt, side="right")) - 1, 0)][1]
                        for tt in t])
        fig, ax = stacked_axes(2, title)
        ax[0].plot(t, tr["eta12"], "r", label="speed along the path eta12")
        ax[0].plot(t, ref, "g--", label="reference")
        ax[0].set_ylabel("speed [m/s]")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(t, ext["psi"], "r", label="yaw psi")
        ax[1].plot(t, [yaw(tt)[0] for tt in t], "g--", label="reference")
        ax[1].set_ylabel("yaw [rad]")
        ax[1].legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return fig

    return make


def _error_figure(title, distances, settle_time):
    def make(series):
        t = series["state"].t
        late = t >= settle_time
        fig, ax = stacked_axes(2, title, sharex=False)
        ax[0].semilogy(t, np.maximum(distances, 1e-12))
        ax[0].set_ylabel("distance to the path [m]")
        ax[1].plot(t[late], 1000 * distances[late])
        ax[1].set_ylabel(f"after {settle_time:g} s [mm]")
        ax[1].set_xlabel("time [s]")
        fig.tight_layout()
        return fig

    return make


def _build(config, path, controller, **options):
    """(CVLoop, Logs) of the loop on `config["engine"]` (`build_cv_loop` falls back where
    the fast engine cannot run it)."""
    return build_cv_loop(path, controller, engine=config["engine"],
                         log_period=config["log_period"], **options)


class _Setup(NamedTuple):
    """A scenario's loop before it is built: the `path`, the `controller`, `_build`'s
    `options` and `start(config)` -> (the rigid-body state x0 (18), the law's thrust [N])."""

    path: object
    controller: object
    options: dict
    start: Callable


def _spline_setup(config) -> _Setup:
    path = _path(config)
    flown, model = model_error_bodies(RigidBodyParams(**body_from_table(config["body"])),
                                      config["model_error"])
    c = config["tfl"]
    controller = cv_path_following(
        path, body=model, gains={"transversal": c["k_transversal"],
                                 "tangential": c["k_tangential"], "yaw": c["k_yaw"]},
        path_reference=speed_profile(_profile(config)), yaw=_yaw(config),
        period=c["period"] or None)

    def start(config):
        ini = config["initial"]
        euler = np.radians(ini["euler_deg"])
        x0 = rigid_body_state(R=euler_to_rotation(euler), chi=np.asarray(ini["position"], float),
                              v=np.asarray(ini["velocity"], float))
        return x0, hover_thrust(flown, euler)

    return _Setup(path, controller, {"body": flown}, start)


def _det_start(config, setup) -> float:
    """det D of the controller's model at the start of `config` (ERRATA 22)."""
    ini = config["initial"]
    start = np.concatenate([np.radians(ini["euler_deg"]), np.zeros(3), ini["position"],
                            ini["velocity"], [setup.start(config)[1], 0.0]])
    return float(np.linalg.det(setup.controller.tfl.decoupling_matrix(start)))


def _spline_metrics(config, setup, series) -> dict:
    distances = path_distances(series["state"].block("x", "y", "z"), setup.path)
    late = series["state"].t >= config["settle_time"]
    metrics = {"path_error_max": float(distances[late].max()) if late.any() else float("nan")}
    metrics.update(profile_metrics(series, _profile(config), config["settle_time"],
                                   _yaw(config)))
    metrics["det_D_start"] = _det_start(config, setup)
    metrics["relative_degree_sum"] = float(sum(setup.controller.tfl.relative_degree))
    return metrics


def _run_spline(config, *, seed=0, progress=None, name="cv-spline-profiles"):
    setup = _spline_setup(config)
    path, tfl = setup.path, setup.controller.tfl
    x0, thrust = setup.start(config)
    loop, series, engine, note = fly_cv_loop(config, path, setup.controller, x0, thrust, seed=seed,
                                      progress=progress, label=name, **setup.options)
    distances = path_distances(series["state"].block("x", "y", "z"), path)
    metrics = _spline_metrics(config, setup, series)
    table = "\n".join([
        f"path: {path.name}",
        f"virtual outputs: {', '.join(o.name for o in tfl.outputs)}",
        f"relative degree: {tfl.relative_degree} (sum {sum(tfl.relative_degree)} of "
        f"{len(tfl.form.x)} states; internal dynamics of dimension {tfl.internal_dimension})",
        f"det D at the start state: {metrics['det_D_start']:.6g} (the controller's model; "
        "proportional to x13^2 cos(phi) / cos(theta), no l^2: ERRATA 22)"])
    figures = {"profiles": _profiles_figure(f"{name}: speed and yaw (cf. Figure 4.2)",
                                            _profile(config), _yaw(config)),
               "path_error": _error_figure(f"{name}: distance to the path", distances,
                                           config["settle_time"])}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures,
                          tables={"derivation": table}, engine=engine, engine_note=note)


def _batched(setup_of, measure, feasibility=None):
    """The scenario's runs of one config but their `initial` table as a batch
    (`cvdrake.diagrams.batch.BatchPlan`): `setup_of(config)` -> _Setup, `measure(config,
    setup, series)` -> its metrics, `feasibility` the plan's."""
    def plan(config):
        from cvdrake.diagrams.batch import BatchPlan, KernelBatch

        setup = setup_of(config)
        loop, logs = _build(config, setup.path, setup.controller, **setup.options)
        return BatchPlan(KernelBatch(loop.diagram, logs), cv_bounds(setup.path),
                         lambda run: loop.kernel_state(*setup.start(run)),
                         lambda run, series: measure(run, setup, series), feasibility)

    return plan


def _spline_scene(config, series):
    return Scene([rigid_body_body(series, "state", "rigid-body", "rigid body (§4.5)",
                                  half_extents=inertia_box(RigidBodyParams().J))],
                 [curve_of_path(_path(config))], caption="the spline (cf. Figure 4.1)")


register(Scenario(
    name="cv-spline-profiles",
    summary="§4.5: the rigid body on a spline at 1 / 0 / -1 m/s, yaw sin t, 10 % / 1 % "
            "model error (controller (4.23))",
    defaults=_defaults(), simulate=_run_spline, ranges=_RANGES,
    metric_limits=_LIMITS, scene=_spline_scene, thesis="§4.5, Figures 4.1-4.2",
    batched=_batched(_spline_setup, _spline_metrics),
    batch_keys=("initial.position", "initial.euler_deg", "initial.velocity")))


# §4.6: gentler than CV_GAINS (no model error to reject; the IPS holds position for 10 ms):
# (s + 5)^4 on xi, (s + 3)^3 on the speed error, (s + 3)^2 on the yaw error
_QUADROTOR_GAINS = {"transversal": [625.0, 500.0, 150.0, 20.0],
                    "tangential": [0.0, 27.0, 27.0, 9.0], "yaw": [9.0, 6.0]}


def _quadrotor_defaults():
    return {
        "duration": 30.0,
        "log_period": 0.01,
        "engine": "fast",
        "path": {"radius": 1.0, "center": [0.0, 0.0, -10.0], "speed": 1.0},
        "yaw": 0.0,
        "noise": {"profile": "none", "scale": 1.0},
        "augmented_noise": False,
        "measurement": "sensors",
        "body": body_table(QuadrotorParams().body),
        "model_error": model_error_table("controller"),
        "rotors": {"motor_time_constant": 0.02},
        "initial": {"position": [1.3, 0.0, -9.8]},
        "tfl": {"period": 0.001, "k_transversal": _QUADROTOR_GAINS["transversal"],
                       "k_tangential": _QUADROTOR_GAINS["tangential"],
                       "k_yaw": _QUADROTOR_GAINS["yaw"]},
        "settle_time": 10.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


_QUADROTOR_RANGES = {
    "tfl.period": (1e-4, 0.1), "tfl.k_transversal": (0.0, 1e8),
    "tfl.k_tangential": (0.0, 1e8),
}


def _detrended_std(t, values, window=0.1):
    """Standard deviation [per column, then their mean] of `values` about their moving mean
    over `window` s: the noise on a slowly varying signal."""
    values = np.atleast_2d(np.asarray(values, float).T).T
    n = max(1, int(round(window / np.median(np.diff(t))))) if len(t) > 1 else 1
    n = min(n, max(1, len(t)))  # a run shorter than the window: its mean
    kernel = np.ones(n) / n
    out = []
    for column in values.T:
        smooth = np.convolve(column, kernel, mode="same")
        inner = slice(n, len(column) - n) if len(column) > 2 * n + 1 else slice(None)
        out.append(float(np.std((column - smooth)[inner])))
    return float(np.mean(out))


def quadrotor_metrics(series, path, vehicle, settle_time):
    """The metrics of `cv-quadrotor-circle` (module doc) and the distances per sample."""
    from cvdrake.diagrams.metrics import saturation_fraction

    d = path_distances(series["state"].block("x", "y", "z"), path)
    t = series["state"].t
    late = t >= settle_time
    tr = series["transformed"]
    xi = tr.data[:, 0:8]
    _, lower, upper, active = vehicle.actuator_limits()
    pwm = series["pwm"]  # the quadrotor's actuator port
    m = {"path_error_rms": float(np.sqrt(np.mean(d[late] ** 2))),
         "path_error_max": float(d[late].max()),
         "xi_rms": float(np.sqrt(np.mean(xi[late] ** 2))),
         "saturation_fraction": saturation_fraction(pwm.data, lower, upper, active),
         "pwm_std": _detrended_std(pwm.t[late], pwm.data[late]),
         "zeta2_noise_std": _detrended_std(t[late], series["extended"]["zeta2"][late])}
    return m, d


def _xi_figure(title):
    def make(series):
        tr = series["transformed"]
        fig, ax = stacked_axes(2, title)
        for j, a in ((1, ax[0]), (2, ax[1])):
            for i in range(1, 5):
                a.plot(tr.t, tr[f"xi{j}{i}"], lw=1, label=f"xi{j}{i}")
            a.set_ylabel(f"xi{j}")
            a.legend(loc="upper right", fontsize=8, ncol=4)
        fig.tight_layout()
        return fig

    return make


def _augmented_figure(title):
    def make(series):
        ext, pwm = series["extended"], series["pwm"]
        fig, ax = stacked_axes(3, title)
        ax[0].plot(ext.t, ext["zeta1"], "b")
        ax[0].set_ylabel("zeta1 = thrust [N]")
        ax[1].plot(ext.t, ext["zeta2"], "b", lw=0.8)
        ax[1].set_ylabel("zeta2 [N/s]")
        for k in range(4):
            ax[2].plot(pwm.t, pwm.data[:, k], lw=0.8, label=f"rotor {k + 1}")
        ax[2].set_ylabel("pwm")
        ax[2].legend(loc="upper right", fontsize=8, ncol=4)
        fig.tight_layout()
        return fig

    return make


def _quadrotor_case(config):
    """(the noise case, the numbers of the thesis' figures of path, transformed and
    augmented states) of a `cv-quadrotor-circle` config."""
    if config["noise"]["profile"] == "none":
        return "no noise", (3, 4, 5)
    if config["augmented_noise"]:
        return "sensor noise, noisy zeta", (9, 10, 11)
    return "sensor noise", (6, 7, 8)


def _quadrotor_setup(config) -> _Setup:
    from cvdrake.diagrams.vehicles import make_vehicle
    from cvdrake.sensors import NoiseProfile

    p = config["path"]
    try:
        path = Path.level_circle(p["radius"], p["center"])
    except ValueError as err:
        raise ConfigError(f"config key 'path': {err}") from None
    noise = NoiseProfile(config["noise"]["profile"], config["noise"]["scale"])
    flown, model = model_error_bodies(RigidBodyParams(**body_from_table(config["body"])),
                                      config["model_error"])
    params = dataclasses.replace(QuadrotorParams(), body=flown,
                                 motor_time_constant=config["rotors"]["motor_time_constant"])
    vehicle = make_vehicle("quadrotor", params, noise=noise, compiled=True)
    c = config["tfl"]
    controller = cv_path_following(
        path, body=model, gains={"transversal": c["k_transversal"],
                                 "tangential": c["k_tangential"], "yaw": c["k_yaw"]},
        path_reference=speed_profile([(0.0, config["path"]["speed"])]),
        yaw=yaw_reference(config["yaw"]), period=c["period"])
    options = {"vehicle": vehicle, "measurement": config["measurement"],
               "augmented": "thrust-sensor" if config["augmented_noise"] else "integrators"}
    return _Setup(path, controller, options, lambda config: (
        rigid_body_state(chi=np.asarray(config["initial"]["position"], float)),
        hover_thrust(flown, [0.0, 0.0])))


def _quadrotor_metrics(config, setup, series) -> dict:
    return quadrotor_metrics(series, setup.path, setup.options["vehicle"],
                             config["settle_time"])[0]


def _run_quadrotor(config, *, seed=0, progress=None, name="cv-quadrotor-circle"):
    setup = _quadrotor_setup(config)
    path, vehicle = setup.path, setup.options["vehicle"]
    x0, thrust = setup.start(config)
    loop, series, engine, note = fly_cv_loop(config, path, setup.controller, x0, thrust, seed=seed,
                                      progress=progress, label=name, **setup.options)
    metrics, distances = quadrotor_metrics(series, path, vehicle, config["settle_time"])
    case, figs = _quadrotor_case(config)
    figures = {"path_error": _error_figure(f"{name}, {case}: distance to the path", distances,
                                           config["settle_time"]),
               "transformed": _xi_figure(f"{name}, {case}: transformed states (cf. Figure "
                                         f"4.{figs[1]})"),
               "augmented": _augmented_figure(f"{name}, {case}: zeta and pwm (cf. Figure "
                                              f"4.{figs[2]})")}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=engine,
                          engine_note=note,
                          feasibility=_quadrotor_feasibility(series, metrics))


def _quadrotor_feasibility(series, metrics):
    """The quadrotor's pwm saturates: how often a rotor sat at a limit."""
    return limit_feasibility(metrics["saturation_fraction"], "rotors")


def _level_circle(config):
    p = config["path"]
    return Path.level_circle(p["radius"], p["center"])


def _quadrotor_scene(config, series):
    case, figs = _quadrotor_case(config)
    return Scene([rigid_body_body(series, "state", "quadrotor", "quadrotor")],
                 [curve_of_path(_level_circle(config))],
                 caption=f"{case}, the path (cf. Figure 4.{figs[0]})")


register(Scenario(
    name="cv-quadrotor-circle",
    summary="§4.6: the quadrotor block (pwm map, motors, cap 160) on the unit circle 10 m "
            "up under (4.23); sensor noise and noisy augmented states on request",
    defaults=_quadrotor_defaults(), simulate=_run_quadrotor,
    ranges=_QUADROTOR_RANGES, metric_limits=_LIMITS, scene=_quadrotor_scene,
    thesis="§4.6, Figures 4.3-4.11", batched=_batched(_quadrotor_setup, _quadrotor_metrics,
                                                     _quadrotor_feasibility),
    batch_keys=("initial.position",)))


def input_rank(model, body) -> int:
    """The rank of the input map's Jacobian d(u_t, tau)/du at the hover allocation (central
    differences): 4 where the vehicle's inputs reach every direction of (u_t, tau)."""
    x = rigid_body_state() if model.needs_state else None
    u0 = np.asarray(model.allocate(np.array([body.m * body.g, 0.0, 0.0, 0.0]), x), float)
    h = 1e-6 * max(1.0, float(np.max(np.abs(u0))))
    columns = [(np.asarray(model.map(u0 + e, x), float) - np.asarray(model.map(u0 - e, x),
                                                                      float)) / (2 * h)
               for e in h * np.eye(len(u0))]
    return int(np.linalg.matrix_rank(np.column_stack(columns), tol=1e-6))


def _other_defaults():
    d = _defaults()
    # the gains of the quadrotor's scenario: with (s + 10)^4 the quadrotor, started 0.2 m off
    # the path, asks for so little thrust that its pwm floor and det D's x13^2 stop it
    d["tfl"].update({"k_transversal": _QUADROTOR_GAINS["transversal"],
                            "k_tangential": _QUADROTOR_GAINS["tangential"],
                            "k_yaw": _QUADROTOR_GAINS["yaw"]})
    d.update({"duration": 30.0, "settle_time": 5.0,
              "speed_profile": {"times": [0.0, 10.0, 20.0], "speeds": [1.0, 0.0, -1.0]},
              "initial": {"position": [0.0, -0.2, 2.8], "euler_deg": [0.0, 0.0, 0.0],
                          "velocity": [0.0, 0.0, 0.0]}})
    del d["model_error"], d["body"]  # each vehicle flies its own body, modelled exactly
    return d


def _other_vehicles():
    from cvdrake.vehicles import vehicle_names, vehicle_spec

    return [n for n in vehicle_names() if vehicle_spec(n).build(None).failed_rotor is None]


def _run_others(config, *, seed=0, progress=None, name="cv-other-vehicles"):
    from cvdrake.diagrams.metrics import saturation_fraction
    from cvdrake.diagrams.vehicles import make_vehicle

    path = _path(config)
    profile = _profile(config)
    yaw = _yaw(config)
    c = config["tfl"]
    gains = {"transversal": c["k_transversal"], "tangential": c["k_tangential"],
             "yaw": c["k_yaw"]}
    ini = config["initial"]
    euler = np.radians(ini["euler_deg"])
    x0 = rigid_body_state(R=euler_to_rotation(euler), chi=np.asarray(ini["position"], float),
                          v=np.asarray(ini["velocity"], float))
    metrics, lines, runs, diagram = {}, [f"path: {path.name}; yaw sin t; true state fed back"], \
        {}, None
    engines = []  # (vehicle, engine, note) of each run
    for vehicle_name in _other_vehicles():
        # a continuous law (period 0) reads the state the law drives: the compiled core
        # shows all its outputs as one vector fed through from its input, which Drake
        # takes for an algebraic loop; the Python core shows the state as state
        vehicle = make_vehicle(vehicle_name, compiled=c["period"] > 0)
        body, model = vehicle.body, vehicle.model
        rank = input_rank(model, body)
        controller = cv_path_following(path, body=body, gains=gains,
                                       path_reference=speed_profile(profile), yaw=yaw,
                                       period=c["period"] or None)
        thrust = hover_thrust(body, euler)
        reach = "" if rank == 4 else (f"; its input map reaches rank {rank} of (u_t, tau) "
                                      f"({model.reachable}): the law's commands in the "
                                      "missing direction are not produced")
        try:
            loop, series, engine, note = fly_cv_loop(
                config, path, controller, x0, thrust, seed=seed, progress=progress,
                label=f"{name} ({vehicle_name})", vehicle=vehicle)
        except SimulationError as err:
            lines.append(f"{vehicle_name}: {err}{reach}")
            engines.append((vehicle_name, err.engine, err.engine_note))
            continue
        diagram = loop.diagram
        engines.append((vehicle_name, engine, note))
        d = path_distances(series["state"].block("x", "y", "z"), path)
        late = series["state"].t >= config["settle_time"]
        port, lower, upper, active = vehicle.actuator_limits()
        yaw_rms = profile_metrics(series, profile, config["settle_time"], yaw)["yaw_error_rms"]
        m = {"path_error_max": float(d[late].max()), "yaw_error_rms": yaw_rms,
             "saturation_fraction": saturation_fraction(series[port].data, lower, upper,
                                                        active),
             "input_rank": float(rank)}
        for key, value in m.items():
            metrics[f"{vehicle_name}_{key}"] = value
        lines.append(f"{vehicle_name}: path error after {config['settle_time']:g} s "
                     f"{m['path_error_max']:.3g} m, yaw error RMS {yaw_rms:.3g} rad, "
                     f"{100 * m['saturation_fraction']:.3g} % of samples saturated{reach}")
        runs[vehicle_name] = (series, d)
    figures = {"paths": _vehicles_figure(f"{name}: distance to the path", runs,
                                         config["settle_time"])}
    return ScenarioOutput(diagram=diagram, series={f"{v}_{k}": ts for v, (ser, _) in
                                                   runs.items() for k, ts in ser.items()},
                          metrics=metrics, sim_time_s=len(_other_vehicles()) *
                          config["duration"], figures=figures,
                          tables={"vehicles": "\n".join(lines)}, **engine_of_runs(engines))


def _vehicles_figure(title, runs, settle_time):
    def make(_series):
        fig, ax = stacked_axes(2, title, sharex=False)
        for vehicle_name, (series, d) in runs.items():
            t = series["state"].t
            ax[0].semilogy(t, np.maximum(d, 1e-12), lw=1, label=vehicle_name)
            psi = series["extended"]["psi"]
            ax[1].plot(t, psi, lw=1, label=vehicle_name)
        if runs:
            t = next(iter(runs.values()))[0]["state"].t
            ax[1].plot(t, np.sin(t), "k--", lw=1, label="reference sin t")
        ax[0].set_ylabel("distance to the path [m]")
        ax[1].set_ylabel("yaw [rad]")
        ax[1].set_xlabel("time [s]")
        for a in ax:
            a.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return fig

    return make


def _others_scene(config, series):
    bodies = []
    for vehicle in (v for v in _other_vehicles() if f"{v}_state" in series):
        kind, failed = vehicle_kind(vehicle)
        bodies.append(rigid_body_body(series, f"{vehicle}_state", kind, vehicle,
                                      failed_rotor=failed))
    return Scene(bodies, [curve_of_path(_path(config))]) if bodies else None


register(Scenario(
    name="cv-other-vehicles",
    summary="the spline of §4.5 flown by every C_V vehicle block under (4.23); one line per "
            "vehicle on what its input map cannot do",
    defaults=_other_defaults(), simulate=_run_others,
    ranges=_RANGES,
    metric_limits={f"{v}_path_error_max": 0.1 for v in _other_vehicles()},
    scene=_others_scene,
    thesis="beyond the thesis: §4.5's path for every vehicle of §2.3"))


def _versus_defaults():
    return {
        "duration": 20.0,
        "log_period": 0.01,
        "engine": "fast",
        "path": {"radius": 1.0, "center": [0.0, 0.0, -10.0], "speed": 1.0},
        "body": body_table(QuadrotorParams().body),
        "noise": {"profile": "table-4.1", "scale": 1.0},
        "initial": {"position": [1.1, 0.0, -10.0]},
        "settle_time": 10.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


def _run_versus(config, *, seed=0, progress=None, name="cv-vs-cascade-noise"):
    from cvdrake.diagrams.scenario import registered

    p, noise = config["path"], config["noise"]
    cascade = registered()["cascade-pathfollow-circle"]
    overrides = {"duration": config["duration"], "log_period": config["log_period"],
                 "settle_time": config["settle_time"], "engine": config["engine"],
                 "noise": dict(noise), "integrator": dict(config["integrator"]),
                 "trajectory": {"kind": "circle", "radius": p["radius"],
                                "center": list(p["center"]), "speed": config["path"]["speed"]},
                 "initial": {"position": list(config["initial"]["position"])},
                 "vehicle": "quadrotor", "body": dict(config["body"])}
    cascade_config = cascade.resolve(overrides)
    outputs = {"cascade": cascade.simulate(cascade_config, seed=seed, progress=progress)}
    for run, augmented in (("cv", False), ("cv_augmented", True)):
        cfg = copy.deepcopy(_quadrotor_defaults())
        cfg.update({"duration": config["duration"], "log_period": config["log_period"],
                    "settle_time": config["settle_time"],
                    "noise": dict(noise), "augmented_noise": augmented,
                    "integrator": dict(config["integrator"]), "engine": config["engine"]})
        cfg["path"] = {"radius": p["radius"], "center": list(p["center"]), "speed": p["speed"]}
        cfg["initial"] = {"position": list(config["initial"]["position"])}
        cfg["body"] = dict(config["body"])
        outputs[run] = _run_quadrotor(cfg, seed=seed, progress=progress,
                                      name=f"{name} ({run})")
    path = Path.level_circle(p["radius"], p["center"])
    metrics, distances = {}, {}
    for run, out in outputs.items():
        d = path_distances(out.series["state"].block("x", "y", "z"), path)
        late = out.series["state"].t >= config["settle_time"]
        distances[run] = (out.series["state"].t, d)
        metrics[f"{run}_path_error_rms"] = float(np.sqrt(np.mean(d[late] ** 2)))
        metrics[f"{run}_path_error_max"] = float(d[late].max())
        metrics[f"{run}_height_offset"] = float(np.mean(
            out.series["state"]["z"][late] - p["center"][2]))
    for run in ("cv", "cv_augmented"):
        metrics[f"{run}_to_cascade"] = (metrics[f"{run}_path_error_rms"]
                                        / metrics["cascade_path_error_rms"])
    return ScenarioOutput(
        diagram=outputs["cv"].diagram,
        series={f"{run}_{k}": ts for run, out in outputs.items() for k, ts in out.series.items()},
        metrics=metrics, sim_time_s=3 * config["duration"],
        figures={"path_errors": _versus_figure(f"{name}: distance to the path, Table 4.1 "
                                               "noise", distances, config["settle_time"])},
        **engine_of_runs((run, out.engine, out.engine_note) for run, out in outputs.items()))


def _versus_figure(title, distances, settle_time):
    labels = {"cascade": "cascade (ch. 7: §7.2 over (6.19))",
              "cv": "chapter 4 (4.23), own integrators",
              "cv_augmented": "chapter 4 (4.23), noisy augmented states"}

    def make(_series):
        fig, ax = stacked_axes(1, title)
        for run, (t, d) in distances.items():
            late = t >= settle_time
            ax[0].plot(t[late], 1000 * d[late], lw=1, label=labels[run])
        ax[0].set_ylabel(f"distance to the path after {settle_time:g} s [mm]")
        ax[0].legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return fig

    return make


def _versus_scene(config, series):
    labels = (("cascade", "cascade (ch. 7)"), ("cv", "(4.23)"),
              ("cv_augmented", "(4.23), noisy augmented states"))
    bodies = [rigid_body_body(series, f"{run}_state", "quadrotor", label,
                              reference=f"{run}_attitude_reference") for run, label in labels
              if f"{run}_state" in series]
    return Scene(bodies, [curve_of_path(_level_circle(config))]) if bodies else None


register(Scenario(
    name="cv-vs-cascade-noise",
    summary="chapter 4's controller (4.23) against chapter 7's cascade on the same circle, "
            "speed, start and seed under Table 4.1 noise, with and without noisy zeta",
    defaults=_versus_defaults(), simulate=_run_versus,
    ranges={"path.speed": (0.0, 10.0)},
    metric_limits={f"{run}_path_error_max": 0.1 for run in ("cascade", "cv",
                                                            "cv_augmented")},
    scene=_versus_scene,
    thesis="beyond the thesis: §4.6 against §7.3.2 under the same noise"))
