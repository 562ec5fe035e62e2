"""`cv-vs-cascade-noise`: chapter 4's controller against chapter 7's cascade (the
path-following outer loop of §7.2 over (6.19), `cascade-pathfollow-circle`) on the same
circle at the same speed from the same start, same seed, Table 4.1 noise: the thesis'
reason for chapters 6-7 (§4.6.3, Remark 4.6.1, §8.1). Chapter 4 flies twice, on its own
integrators and on noisy augmented states (both fly the `body` table, the quadrotor's by
default); the metrics are each run's path error and their ratios to the cascade's,
whatever they show.

Its keys and metrics: `cvdrake.diagrams.cv_runs`.
"""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np

from cvdrake.params import QuadrotorParams
from cvdrake.paths import Path
from cvdrake.diagrams.metrics import path_distances
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.scene import Scene, curve_of_path, rigid_body_body
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR
from cvdrake.diagrams.vehicles import body_table
from cvdrake.diagrams.cv_runs import level_circle, quadrotor_defaults, run_quadrotor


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
        cfg = copy.deepcopy(quadrotor_defaults())
        cfg.update({"duration": config["duration"], "log_period": config["log_period"],
                    "settle_time": config["settle_time"],
                    "noise": dict(noise), "augmented_noise": augmented,
                    "integrator": dict(config["integrator"]), "engine": config["engine"]})
        cfg["path"] = {"radius": p["radius"], "center": list(p["center"]), "speed": p["speed"]}
        cfg["initial"] = {"position": list(config["initial"]["position"])}
        cfg["body"] = dict(config["body"])
        outputs[run] = run_quadrotor(cfg, seed=seed, progress=progress,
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

    def draw(ax, _series):
        for run, (t, d) in distances.items():
            late = t >= settle_time
            ax[0].plot(t[late], 1000 * d[late], lw=1, label=labels[run])
        ax[0].set_ylabel(f"distance to the path after {settle_time:g} s [mm]")
        ax[0].legend(loc="upper right", fontsize=8)

    return stacked_figure(1, title, draw)


def _versus_scene(config, series):
    labels = (("cascade", "cascade (ch. 7)"), ("cv", "(4.23)"),
              ("cv_augmented", "(4.23), noisy augmented states"))
    bodies = [rigid_body_body(series, f"{run}_state", "quadrotor", label,
                              reference=f"{run}_attitude_reference") for run, label in labels
              if f"{run}_state" in series]
    return Scene(bodies, [curve_of_path(level_circle(config))]) if bodies else None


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
