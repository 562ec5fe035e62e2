"""Car-like robot experiments of §3.3: path following by transverse feedback linearisation
through IPS noise, an EKF and an unmodelled steering linkage error.

* `car-circle`: the circle of radius 1.3 m at 0.3 m/s from the first pose of Table 3.2.
* `car-sinusoid`: the non-closed path (lambda, 0.8 cos lambda) at 0.3 m/s.
* `car-six-runs`: the circle from the six initial poses of Table 3.2, a table of
  steady-state errors per run with their mean and standard deviation.

The IPS measures (x1, x2, x3) at 100 Hz; its noise is Table 4.1's positioning noise times
`noise.scale` (100 by default: 1 mm and 0.5 deg, a ground robot tracked over WiFi rather
than the quadrotor of chapter 4). The plant's wheels stand `linkage_error_deg` off the
steering angle (7 deg, the most the Chameleon's linkage permits) and stop at +-27 deg;
the controller knows neither, the EKF knows the stop and learns the linkage error
(`cvdrake.diagrams.car`). `ips_marker_offset` (forward, left) [m] moves the
IPS marker off the rear axle, the calibration error §3.3.2 names as the main error source.
`--set estimator=none --set tfl.period=0 --set linkage_error_deg=0` is the ideal
loop: continuous feedback of the true state.

The `path` table: `speed` [m/s] along it, `kind` ("circle": `radius`, `center`; "sinusoid":
y = c2 + a cos(b (x - c1)) with `amplitude`, `wavenumber`, `center`, over `domain`; "line":
through `center` along `direction`, over `domain`); a key the kind does not read is refused
when changed, and so is a path more curved than the car can turn (1/r or a b^2 above tan(27
deg) / l).
A run stops as diverged when the car gets farther from the path than 10 m plus ten times
the path's size, or faster than ten times the reference speed plus 1 m/s; it ends as
diverged when its steady-state path error exceeds 0.1 m. The controller stops the run where
its decoupling matrix is singular (v + x5 = 0: the car stops), the EKF where its estimate
diverges (NIS or covariance, `cvdrake.estimation`).

`engine` ("fast", the default, or "reference"; `cvdrake.diagrams.car`): the fast engine runs
the sampled loops (with or without the EKF); continuous feedback (`tfl.period=0`)
and a `log_period` off the 10 ms grid run on the reference engine, and the run says so.

Metrics: `steady_state_path_error` (m, lim sup |e| taken as the largest |e| over the last
30 % of the run; e the signed distance to the path, for the circle sqrt(x1^2 + x2^2) - r),
`speed_error_rms` (m/s, v - v_ref over the same stretch), `estimation_error_rms_<x>` (per
state, same stretch, x4 the servo angle; `_linkage` that of the estimate of the linkage
error, rad), `max_steering_deg`.
"""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np

from cvdrake.params import CarParams
from cvdrake.paths import PATH_KINDS, make_path
from cvdrake.sampled import wrap
from cvdrake.sensors import IPS_PERIOD, NoiseProfile
from cvdrake.diagrams.car import ESTIMATE_NAMES, build_car_loop
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.monitor import Bound
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, car_body, curve_of_path
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, simulate_config

__all__ = ["TABLE_3_2_POSES", "car_metrics", "estimation_errors", "path_errors"]

# Table 3.2: initial (x1, x2) [m] and x3 [rad] of the six runs, and the measured
# steady-state error [cm] of the real robot.
TABLE_3_2_POSES = [(3.0267, 0.4083, 1.8153), (-0.1675, -1.7628, 0.1440),
                   (2.7383, 1.2309, 2.3205), (1.4719, 1.8907, 2.9793),
                   (-0.0971, -0.3565, -0.6987), (-2.2894, -0.4131, -1.0454)]
TABLE_3_2_ERRORS_CM = [1.0580, 1.3766, 0.9556, 1.0089, 1.0148, 0.9992]
_LATE = 0.3  # the steady state: the last 30 % of a run


def _defaults(duration, path, pose):
    return {
        "duration": duration,
        "log_period": 0.01,
        "engine": "fast",
        "path": {**path, "speed": 0.3},
        "initial": {"pose": list(pose), "steering_deg": 0.0},
        "linkage_error_deg": 7.0,
        "ips_marker_offset": [0.0, 0.0],
        "steering_limit": True,
        "estimator": "ekf",
        "tfl": {"period": 0.01, "k_transversal": [30.0, 20.0, 10.0],
                       "k_tangential": [0.0, 30.0, 20.0]},
        "noise": {"profile": "table-4.1", "scale": 100.0},
        "ekf": {"substeps": 2},
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


_CHOICES = {"estimator": ["ekf", "none"], "path.kind": list(PATH_KINDS)}
_RANGES = {
    "path.speed": (0.01, 2.0),
    "tfl.k_transversal": (-1e4, 1e4),
    "tfl.k_tangential": (-1e4, 1e4),
}
_LIMITS = {"steady_state_path_error": 0.1}
# the keys of the `path` table each kind reads (besides `kind`)
_PATH_KEYS = {"circle": ("radius", "center"),
              "sinusoid": ("amplitude", "wavenumber", "center", "domain"),
              "line": ("center", "direction", "domain")}


def _path_table(kind, **values):
    table = {"kind": kind, "radius": 1.3, "center": [0.0, 0.0], "direction": [1.0, 0.0],
             "amplitude": 0.8, "wavenumber": 1.0, "domain": [-2.0, 12.0]}
    table.update(values)
    return table


def _path(config, defaults):
    """The Path of the config's `path` table; ConfigError for a changed key the kind does
    not read, a bad domain or a path more curved than the car can turn."""
    p, kind = config["path"], config["path"]["kind"]
    for key, value in p.items():
        if (key not in ("kind", "speed") and key not in _PATH_KEYS[kind]
                and value != defaults["path"][key]):
            raise ConfigError(f"config key 'path.{key}' does not apply to path.kind {kind!r} "
                              f"(its keys: {', '.join(_PATH_KEYS[kind])})")
    if kind != "circle" and not p["domain"][0] < p["domain"][1]:
        raise ConfigError(f"config key 'path.domain': need lo < hi, got {p['domain']}")
    car = CarParams()
    most = np.tan(np.radians(car.max_steering_deg)) / car.l
    curvature = (1.0 / p["radius"] if kind == "circle" else
                 p["amplitude"] * p["wavenumber"] ** 2 if kind == "sinusoid" else 0.0)
    if curvature > most:
        raise ConfigError(f"config key 'path': curvature {curvature:.3g} 1/m exceeds the car's "
                          f"{most:.3g} 1/m (tan({car.max_steering_deg:g} deg) / l, l = "
                          f"{car.l:g} m): it cannot turn that tightly")
    try:
        return make_path(kind, radius=p["radius"], center=p["center"], point=p["center"],
                         direction=p["direction"], amplitude=p["amplitude"],
                         wavenumber=p["wavenumber"], domain=p["domain"])
    except ValueError as err:
        raise ConfigError(f"config key 'path': {err}") from None


def _path_size(path):
    """A length scale of the path [m]: the circle's radius, the sinusoid's amplitude, 1 m
    at least."""
    return max(1.0, float(getattr(path, "radius", 0.0)),
               abs(float(getattr(path, "amplitude", 0.0))))


def _bounds(path, speed):
    """The distance to `path` beyond 10 m plus 10 path sizes, the speed beyond 10 times
    the nominal `speed` plus 1 m/s, on the logged car state."""
    limit = 10.0 + 10.0 * _path_size(path)
    within = path.distance_check(limit)
    return (Bound("distance to the path", "m", limit,
                  lambda x: np.array([within(point) for point in x[:, :2]])),
            Bound("speed", "m/s", 10.0 * abs(speed) + 1.0, lambda x: np.abs(speed + x[:, 4])))


def _build(config, path):
    """(CarLoop, Logs, the engine that runs, why not the one asked for or None)."""
    c = config["tfl"]
    if config["estimator"] == "ekf" and abs(config["log_period"] - IPS_PERIOD) > 1e-12:
        raise ConfigError(f"config key 'log_period': with the EKF it must be the IPS period "
                          f"{IPS_PERIOD} s, got {config['log_period']}")
    options = dict(
        speed=config["path"]["speed"], linkage_error_deg=config["linkage_error_deg"],
        limit_steering=config["steering_limit"],
        noise=NoiseProfile(config["noise"]["profile"], config["noise"]["scale"]),
        estimator=config["estimator"] == "ekf", period=c["period"],
        gains={"transversal": c["k_transversal"], "tangential": c["k_tangential"]},
        substeps=config["ekf"]["substeps"], ips_marker_offset=config["ips_marker_offset"],
        log_period=config["log_period"])
    loop, logs = build_car_loop(path, engine=config["engine"], **options)
    return loop, logs, loop.engine, loop.engine_note


def _simulate_one(config, path, pose, *, seed, progress, label):
    """(CarLoop, series, engine, engine note) of one run from `pose`."""
    loop, logs, engine, note = _build(config, path)
    steering = np.radians(config["initial"]["steering_deg"])
    series = simulate_config(loop.diagram, logs, config,
                             initialize=lambda ctx: loop.set_state(ctx, pose, steering),
                             bounds=_bounds(path, config["path"]["speed"]), seed=seed,
                             label=label, progress=progress, engine=engine, engine_note=note)
    return loop, series, engine, note


def path_errors(series, path):
    """Signed distance [m] of the rear axle to the path, per logged sample."""
    s = series["state"]
    return path.distances(np.column_stack([s["x1"], s["x2"]]))


def car_metrics(series, path, speed, linkage):
    """The metrics of the module doc, and the path error per sample; `linkage`: the true
    linkage error [rad]."""
    s = series["state"]
    e = path_errors(series, path)
    late = s.t >= (1.0 - _LATE) * s.t[-1]
    v = speed + s["x5"]
    m = {"steady_state_path_error": float(np.max(np.abs(e[late]))),
         "speed_error_rms": float(np.sqrt(np.mean((v[late] - speed) ** 2))),
         "max_steering_deg": float(np.degrees(np.max(np.abs(s["x4"]))))}
    if "estimate" in series:
        err = estimation_errors(series, linkage)
        for k, name in enumerate(ESTIMATE_NAMES):
            m[f"estimation_error_rms_{name}"] = float(np.sqrt(np.mean(err[late, k] ** 2)))
    return m, e


def estimation_errors(series, linkage):
    """x_hat - x per logged sample (N, 7: the EKF's state, `cvdrake.diagrams.car.
    ESTIMATE_NAMES`, the linkage estimate's error against the true `linkage` [rad]),
    heading wrapped. The estimate of x(t_k) is published 0.1 ms after t_k, so the sample
    logged at t_k+1 is compared with the truth logged at t_k (the log period is the IPS
    period); the first row is the initial guess."""
    s, est = series["state"].data, series["estimate"].data
    truth = np.column_stack([s[:, :4], np.full(len(s), float(linkage)), s[:, 4:]])
    err = np.empty_like(est)
    err[0] = est[0] - truth[0]
    err[1:] = est[1:] - truth[:-1]
    err[:, 2] = wrap(err[:, 2], 2 * np.pi)
    return err


def _path_figure(title, path, runs):
    def make(_series):
        import matplotlib.pyplot as plt

        pts = path.points(600)
        span = np.ptp(pts, axis=0) + 1.0
        fig, ax = plt.subplots(figsize=(9, float(np.clip(9 * span[1] / span[0], 3.5, 8))))
        ax.plot(pts[:, 0], pts[:, 1], "k--", lw=1.5, label="path")
        for k, (series, _) in enumerate(runs):
            s = series["state"]
            ax.plot(s["x1"], s["x2"], lw=1, label=f"run {k + 1}" if len(runs) > 1 else "car")
            ax.plot(s["x1"][0], s["x2"][0], "o", color="g", ms=7)
        ax.set_aspect("equal")
        ax.set_xlabel("x1 [m]")
        ax.set_ylabel("x2 [m]")
        ax.legend(fontsize=8)
        ax.set_title(title)
        fig.tight_layout()
        return fig

    return make


def _chains_figure(title, speed, path):
    length = path.arclength(path.domain[1]) if path.closed else None

    def draw(ax, series):
        tr = series["transformed"]
        eta1 = tr["eta1"] % length if length else tr["eta1"]
        for name in ("xi1", "xi2", "xi3"):
            ax[0].plot(tr.t, tr[name], label=name)
        ax[0].set_ylabel("transversal xi")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(tr.t, eta1, "k")
        ax[1].set_ylabel("eta1: position\nalong the path [m]")
        ax[2].plot(tr.t, tr["eta2"], "r", label="eta2 (speed along the path)")
        ax[2].axhline(speed, color="g", ls="--", label="reference")
        ax[2].set_ylabel("speed [m/s]")
        ax[2].legend(loc="lower right", fontsize=8)

    return stacked_figure(3, title, draw)


def _error_figure(title, runs):
    def draw(ax, _series):
        for k, (series, e) in enumerate(runs):
            t = series["state"].t
            late = t >= (1.0 - _LATE) * t[-1]
            label = f"run {k + 1}" if len(runs) > 1 else None
            ax[0].plot(t, e, lw=1, label=label)
            ax[1].plot(t[late], 100 * e[late], lw=1, label=label)
        ax[0].set_ylabel("path error e [m]")
        ax[1].set_ylabel("zoom: e [cm]")
        if len(runs) > 1:
            ax[0].legend(fontsize=8)

    return stacked_figure(2, title, draw, sharex=False)


def _estimation_figure(title, linkage):
    def draw(ax, series):
        s = series["state"]
        err = estimation_errors(series, linkage)
        ax[0].plot(s.t, 1000 * err[:, 0], label="x1")
        ax[0].plot(s.t, 1000 * err[:, 1], label="x2")
        ax[0].set_ylabel("position [mm]")
        ax[1].plot(s.t, np.degrees(err[:, 2]), label="x3 heading")
        ax[1].plot(s.t, np.degrees(err[:, 3]), label="x4 steering")
        ax[1].plot(s.t, np.degrees(err[:, 4]), label="linkage")
        ax[1].set_ylabel("angle [deg]")
        ax[2].plot(s.t, err[:, 5], label="x5 [m/s]")
        ax[2].plot(s.t, err[:, 6], label="x6 [m/s^2]")
        ax[2].set_ylabel("extension states")
        for a in ax:
            a.legend(loc="upper right", fontsize=8)

    return stacked_figure(3, title, draw)


def _run_single(config, defaults, *, seed=0, progress=None, name=""):
    path = _path(config, defaults)
    loop, series, engine, note = _simulate_one(config, path, config["initial"]["pose"],
                                               seed=seed, progress=progress, label=name)
    linkage = np.radians(config["linkage_error_deg"])
    metrics, e = car_metrics(series, path, config["path"]["speed"], linkage)
    figures = {"path": _path_figure(f"{name}: {path.name}", path, [(series, e)]),
               "chains": _chains_figure(f"{name}: transformed states",
                                        config["path"]["speed"], path),
               "path_error": _error_figure(f"{name}: path error", [(series, e)])}
    if "estimate" in series:
        figures["estimation"] = _estimation_figure(f"{name}: EKF estimation errors", linkage)
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=engine,
                          engine_note=note)


def _six_runs(config, defaults, *, seed=0, progress=None, name="car-six-runs"):
    path = _path(config, defaults)
    runs, metrics, rows = [], {}, []
    diagram = None
    for k, pose in enumerate(TABLE_3_2_POSES):
        cfg = copy.deepcopy(config)
        loop, series, engine, note = _simulate_one(cfg, path, pose, seed=seed + k,
                                                   progress=progress,
                                                   label=f"car-six-runs (run {k + 1})")
        diagram = loop.diagram
        m, e = car_metrics(series, path, config["path"]["speed"],
                           np.radians(config["linkage_error_deg"]))
        runs.append((series, e))
        for key, value in m.items():
            metrics[f"run{k + 1}_{key}"] = value
        rows.append((k + 1, pose, m["steady_state_path_error"], m["speed_error_rms"]))
    errors = np.array([r[2] for r in rows])
    metrics["mean_steady_state_path_error"] = float(errors.mean())
    metrics["std_steady_state_path_error"] = float(errors.std(ddof=1))
    metrics["max_steady_state_path_error"] = float(errors.max())
    lines = ["Steady-state path following error (cf. Table 3.2); initial (x1, x2) [m], "
             "x3 [rad]; errors [cm]",
             f"{'Test':>4}  {'(x1(0), x2(0))':>20}  {'x3(0)':>8}  {'|e_ss| sim':>10}  "
             f"{'|e_ss| thesis':>13}  {'speed err [cm/s]':>16}"]
    for (k, pose, err, sp), thesis in zip(rows, TABLE_3_2_ERRORS_CM):
        lines.append(f"{k:>4}  {f'({pose[0]:.4f}, {pose[1]:.4f})':>20}  {pose[2]:>8.4f}  "
                     f"{100 * err:>10.4f}  {thesis:>13.4f}  {100 * sp:>16.4f}")
    lines.append(f"mean {100 * errors.mean():.4f} cm, standard deviation "
                 f"{100 * errors.std(ddof=1):.4f} cm (thesis: 1.0689 cm, 0.154 cm)")
    series = {f"run{k + 1}_{key}": v for k, (s, _) in enumerate(runs) for key, v in s.items()}
    figures = {"paths": _path_figure("car-six-runs: the six starts of Table 3.2", path, runs),
               "path_errors": _error_figure("car-six-runs: path errors", runs)}
    return ScenarioOutput(diagram=diagram, series=series, metrics=metrics,
                          sim_time_s=len(TABLE_3_2_POSES) * config["duration"],
                          figures=figures, tables={"table_3_2": "\n".join(lines)},
                          engine=engine, engine_note=note)


def _scene(defaults, runs):
    def scene(config, series):
        linkage = float(np.radians(config["linkage_error_deg"]))
        bodies = [car_body(series, f"{prefix}state", label, wheelbase=CarParams().l,
                           linkage_error=linkage) for prefix, label in runs
                  if f"{prefix}state" in series]
        return Scene(bodies, [curve_of_path(_path(config, defaults))], planar=True) \
            if bodies else None

    return scene


_THESIS = {
    "car-circle": "§3.3.2, Figures 3.5-3.6",
    "car-sinusoid": "§3.3.2, Figures 3.7-3.8",
    "car-six-runs": "§3.3.2, Table 3.2, Figures 3.9-3.10",
}


def _batched(defaults):
    """A single-run scenario's runs of one config but their `initial` table as a batch
    (`cvdrake.diagrams.batch.BatchPlan`)."""
    def plan(config):
        from cvdrake.diagrams.batch import BatchPlan, KernelBatch

        path = _path(config, defaults)
        loop, logs, _, _ = _build(config, path)
        linkage = np.radians(config["linkage_error_deg"])
        return BatchPlan(KernelBatch(loop.diagram, logs), _bounds(path, config["path"]["speed"]),
                         lambda run: loop.kernel_state(
                             run["initial"]["pose"], np.radians(run["initial"]["steering_deg"])),
                         lambda run, series: car_metrics(series, path, run["path"]["speed"],
                                                         linkage)[0])

    return plan


def _register(name, summary, defaults, simulate_fn):
    def run(config, *, seed=0, progress=None):
        return simulate_fn(config, defaults, seed=seed, progress=progress, name=name)

    runs = (("", "car"),) if simulate_fn is _run_single else \
        tuple((f"run{k + 1}_", f"run {k + 1}") for k in range(len(TABLE_3_2_POSES)))

    register(Scenario(name=name, summary=summary, defaults=defaults, simulate=run,
                      choices=_CHOICES, ranges=_RANGES, metric_limits=_LIMITS
                      if simulate_fn is _run_single else
                      {f"run{k + 1}_steady_state_path_error": v for k in range(6)
                       for v in _LIMITS.values()}, scene=_scene(defaults, runs),
                      check=lambda config: _path(config, defaults), thesis=_THESIS[name],
                      **({"batched": _batched(defaults),
                          "batch_keys": ("initial.pose", "initial.steering_deg")}
                         if simulate_fn is _run_single else {})))


_register("car-circle",
          "the car on the r = 1.3 m circle at 0.3 m/s: IPS noise, EKF, 7 deg linkage error "
          "(§3.3.2)",
          _defaults(60.0, _path_table("circle"), TABLE_3_2_POSES[0]), _run_single)

_register("car-sinusoid",
          "the car on the non-closed path (lambda, 0.8 cos lambda) at 0.3 m/s (§3.3.2)",
          _defaults(30.0, _path_table("sinusoid"), (0.0, 0.3, 0.0)), _run_single)

_register("car-six-runs",
          "the circle from the six initial poses of Table 3.2: steady-state errors per run, "
          "mean and standard deviation",
          _defaults(60.0, _path_table("circle"), TABLE_3_2_POSES[0]), _six_runs)
