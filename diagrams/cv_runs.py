"""The chapter-4 runs from a config, shared by the C_V scenarios
(`cvdrake.diagrams.scenarios.cv_spline`, `cv_quadrotor`, `cv_others`, `cv_versus`).

Chapter-4 experiments: path following for the C_V class by dynamic extension and
transverse feedback linearisation (controller (4.23), `cvdrake.controllers.cv`).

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

import dataclasses
from dataclasses import asdict
from typing import Callable, NamedTuple

import numpy as np

from cvdrake.controllers.cv import (
    CV_GAINS,
    CV_INTEGRAL_LIMIT,
    cv_path_following,
    speed_profile,
    yaw_reference,
)
from cvdrake.params import QuadrotorParams, RigidBodyParams
from cvdrake.paths import SPLINE_COEFFICIENTS, Path
from cvdrake.plants import rigid_body_state
from cvdrake.sampled import wrap
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.cv import build_cv_loop, cv_bounds, fly_cv_loop, hover_thrust
from cvdrake.diagrams.metrics import limit_feasibility, path_distances
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import ScenarioOutput
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR
from cvdrake.diagrams.vehicles import (
    body_from_table,
    body_table,
    model_error_bodies,
    model_error_table,
)

__all__ = ["CV_LIMITS", "CV_RANGES", "CVSetup", "spline_defaults", "spline_path", "profile_of",
           "yaw_of", "profile_metrics", "path_error_figure", "build_setup", "cv_batched",
           "QUADROTOR_GAINS", "QUADROTOR_RANGES", "quadrotor_defaults", "quadrotor_metrics",
           "quadrotor_case", "quadrotor_setup", "quadrotor_setup_metrics", "run_quadrotor",
           "quadrotor_feasibility", "level_circle", "TFL_INTEGRAL", "tfl_integral"]


_SETTLE_IN_SEGMENT = 3.0  # s: the speed metrics start this long into each segment
CV_LIMITS = {"path_error_max": 0.1}
TFL_INTEGRAL = {"k_integral": 0.0, "integral_limit": CV_INTEGRAL_LIMIT}
"""The `tfl` table's integral action by default: none (`cvdrake.controllers.cv`)."""


def tfl_integral(c: dict) -> dict:
    """The keyword arguments of `cv_path_following` for a `tfl` config table's integral
    action (`tfl.k_integral` [1/s^5], `tfl.integral_limit` [m/s^4])."""
    return {"integral_gain": c["k_integral"], "integral_limit": c["integral_limit"]}


def spline_defaults():
    """The config of `cv-spline-profiles` (§4.5; the module doc's keys)."""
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
                       "k_yaw": list(CV_GAINS["yaw"]), **TFL_INTEGRAL},
        "settle_time": 10.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


CV_RANGES = {
    "tfl.period": (0.0, 0.1), "tfl.k_transversal": (0.0, 1e8),
    "tfl.k_tangential": (0.0, 1e8),
}


def spline_path(config):
    """The spline Path of a config's `path` table; ConfigError for a bad domain or spline."""
    p = config["path"]
    if not p["domain"][0] < p["domain"][1]:
        raise ConfigError(f"config key 'path.domain': need lo < hi, got {p['domain']}")
    try:
        return Path.spline(p["coefficients"], p["height"], p["domain"])
    except ValueError as err:
        raise ConfigError(f"config key 'path': {err}") from None


def profile_of(config):
    """The speed profile [(time [s], speed [m/s]), ...] of a config's `speed_profile`;
    ConfigError where its times do not start at 0 and increase."""
    times, speeds = config["speed_profile"]["times"], config["speed_profile"]["speeds"]
    if len(times) != len(speeds) or times[0] != 0.0 or any(
            b <= a for a, b in zip(times, times[1:])):
        raise ConfigError("config key 'speed_profile': need as many times as speeds, "
                          f"increasing from 0, got times {times}")
    return list(zip(times, speeds))


def yaw_of(config):
    """The yaw reference of a config's `yaw` table (sine or constant) [rad]."""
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


def path_error_figure(title, distances, settle_time):
    """The figure maker of the distance to the path [m] over time, `settle_time` marked."""
    def draw(ax, series):
        t = series["state"].t
        late = t >= settle_time
        ax[0].semilogy(t, np.maximum(distances, 1e-12))
        ax[0].set_ylabel("distance to the path [m]")
        ax[1].plot(t[late], 1000 * distances[late])
        ax[1].set_ylabel(f"after {settle_time:g} s [mm]")

    return stacked_figure(2, title, draw, sharex=False)


def build_setup(config, path, controller, **options):
    """(CVLoop, Logs) of the loop on `config["engine"]` (`build_cv_loop` falls back where
    the fast engine cannot run it)."""
    return build_cv_loop(path, controller, engine=config["engine"],
                         log_period=config["log_period"], **options)


class CVSetup(NamedTuple):
    """A scenario's loop before it is built: the `path`, the `controller`, `build_setup`'s
    `options` and `start(config)` -> (the rigid-body state x0 (18), the law's thrust [N])."""

    path: object
    controller: object
    options: dict
    start: Callable


def cv_batched(setup_of, measure, feasibility=None):
    """The scenario's runs of one config but their `initial` table as a batch
    (`cvdrake.diagrams.batch.BatchPlan`): `setup_of(config)` -> CVSetup, `measure(config,
    setup, series)` -> its metrics, `feasibility` the plan's."""
    def plan(config):
        from cvdrake.diagrams.batch import BatchPlan, KernelBatch

        setup = setup_of(config)
        loop, logs = build_setup(config, setup.path, setup.controller, **setup.options)
        return BatchPlan(KernelBatch(loop.diagram, logs), cv_bounds(setup.path),
                         lambda run: loop.kernel_state(*setup.start(run)),
                         lambda run, series: measure(run, setup, series), feasibility)

    return plan


# §4.6: gentler than CV_GAINS (no model error to reject; the IPS holds position for 10 ms):
# (s + 5)^4 on xi, (s + 3)^3 on the speed error, (s + 3)^2 on the yaw error
QUADROTOR_GAINS = {"transversal": [625.0, 500.0, 150.0, 20.0],
                    "tangential": [0.0, 27.0, 27.0, 9.0], "yaw": [9.0, 6.0]}


def quadrotor_defaults():
    """The config of `cv-quadrotor-circle` (§4.6; the module doc's keys)."""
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
        "tfl": {"period": 0.001, "k_transversal": QUADROTOR_GAINS["transversal"],
                       "k_tangential": QUADROTOR_GAINS["tangential"],
                       "k_yaw": QUADROTOR_GAINS["yaw"], **TFL_INTEGRAL},
        "settle_time": 10.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


QUADROTOR_RANGES = {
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
    def draw(ax, series):
        tr = series["transformed"]
        for j, a in ((1, ax[0]), (2, ax[1])):
            for i in range(1, 5):
                a.plot(tr.t, tr[f"xi{j}{i}"], lw=1, label=f"xi{j}{i}")
            a.set_ylabel(f"xi{j}")
            a.legend(loc="upper right", fontsize=8, ncol=4)

    return stacked_figure(2, title, draw)


def _augmented_figure(title):
    def draw(ax, series):
        ext, pwm = series["extended"], series["pwm"]
        ax[0].plot(ext.t, ext["zeta1"], "b")
        ax[0].set_ylabel("zeta1 = thrust [N]")
        ax[1].plot(ext.t, ext["zeta2"], "b", lw=0.8)
        ax[1].set_ylabel("zeta2 [N/s]")
        for k in range(4):
            ax[2].plot(pwm.t, pwm.data[:, k], lw=0.8, label=f"rotor {k + 1}")
        ax[2].set_ylabel("pwm")
        ax[2].legend(loc="upper right", fontsize=8, ncol=4)

    return stacked_figure(3, title, draw)


def quadrotor_case(config):
    """(the noise case, the numbers of the thesis' figures of path, transformed and
    augmented states) of a `cv-quadrotor-circle` config."""
    if config["noise"]["profile"] == "none":
        return "no noise", (3, 4, 5)
    if config["augmented_noise"]:
        return "sensor noise, noisy zeta", (9, 10, 11)
    return "sensor noise", (6, 7, 8)


def quadrotor_setup(config) -> CVSetup:
    """The quadrotor block's loop of a config (`cv-quadrotor-circle`) before it is built."""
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
        yaw=yaw_reference(config["yaw"]), period=c["period"], **tfl_integral(c))
    options = {"vehicle": vehicle, "measurement": config["measurement"],
               "augmented": "thrust-sensor" if config["augmented_noise"] else "integrators"}
    return CVSetup(path, controller, options, lambda config: (
        rigid_body_state(chi=np.asarray(config["initial"]["position"], float)),
        hover_thrust(flown, [0.0, 0.0])))


def quadrotor_setup_metrics(config, setup, series) -> dict:
    """The metrics of a quadrotor run (`quadrotor_metrics`) from its setup and series."""
    return quadrotor_metrics(series, setup.path, setup.options["vehicle"],
                             config["settle_time"])[0]


def run_quadrotor(config, *, seed=0, progress=None, name="cv-quadrotor-circle"):
    """One `cv-quadrotor-circle` run of a resolved config: its ScenarioOutput."""
    setup = quadrotor_setup(config)
    path, vehicle = setup.path, setup.options["vehicle"]
    x0, thrust = setup.start(config)
    loop, series, engine, note = fly_cv_loop(config, path, setup.controller, x0, thrust, seed=seed,
                                      progress=progress, label=name, **setup.options)
    metrics, distances = quadrotor_metrics(series, path, vehicle, config["settle_time"])
    case, figs = quadrotor_case(config)
    figures = {"path_error": path_error_figure(f"{name}, {case}: distance to the path", distances,
                                           config["settle_time"]),
               "transformed": _xi_figure(f"{name}, {case}: transformed states (cf. Figure "
                                         f"4.{figs[1]})"),
               "augmented": _augmented_figure(f"{name}, {case}: zeta and pwm (cf. Figure "
                                              f"4.{figs[2]})")}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=engine,
                          engine_note=note,
                          feasibility=quadrotor_feasibility(series, metrics))


def quadrotor_feasibility(series, metrics):
    """The quadrotor's pwm saturates: how often a rotor sat at a limit."""
    return limit_feasibility(metrics["saturation_fraction"], "rotors")


def level_circle(config):
    """The level circle Path of a config's `path` table (radius, center)."""
    p = config["path"]
    return Path.level_circle(p["radius"], p["center"])
