"""The attitude filters in the loop (beyond the thesis, §8.2.4): `filter-vs-raw`.

The demo (the cascade from 178 deg, then the unit circle at 3.3 m/s) and the flips
(`attitude-flips` on the quadrotor) under Table 4.1's noise plus a gyro bias, each closed on
the raw IMU (`none`), the complementary filter, the MEKF and the true attitude and rates at
the IMU's instants (`truth`), with the same seed (`cvdrake.attitude_filters`,
`cvdrake.diagrams.attitude.estimator_from_config`).

Keys: `duration` [s] (the demo's), `flips_duration` [s], `noise` (`profile`, `scale`,
`gyro_bias` [rad/s] (3), `gyro_bias_walk` [rad/s/sqrt(s)]), `filter` (`k_P`, `k_I` of the
complementary filter), `settle_time` [s] (the demo's metrics after it), `log_period`.

Metrics, per estimator E in none, complementary, mekf, truth: `demo_E_position_rms_error`
(m), `demo_E_attitude_error_rms`, `demo_E_recovery_time` (s), `flips_E_steady_state_
attitude_error` (Lambda over the last 20 %), and for the filters `demo_E_estimation_error_
rms`, `flips_E_estimation_error_rms` with the raw `measurement_error_rms` beside them
(rad). `engine`: "fast" (default) or "reference", for every run.
"""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np

from cvdrake.diagrams.attitude import ESTIMATOR_RANGES, ESTIMATORS, FILTER_TABLE
from cvdrake.diagrams.metrics import attitude_errors, estimate_angles, rotations
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import (
    Scenario,
    ScenarioOutput,
    engine_of_runs,
    register,
    registered,
)
from cvdrake.diagrams.scene import Scene, rigid_body_body, trajectory_curve
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR

_COLORS = {"none": "tab:gray", "complementary": "tab:orange", "mekf": "tab:green",
           "truth": "tab:blue"}
_DEMO_METRICS = ("position_rms_error", "attitude_error_rms", "recovery_time",
                 "estimation_error_rms", "measurement_error_rms")
_FLIPS_METRICS = ("steady_state_attitude_error", "estimation_error_rms",
                  "measurement_error_rms")


def _defaults():
    return {
        "duration": 20.0,
        "flips_duration": 10.0,
        "log_period": 0.01,
        "settle_time": 12.0,
        "noise": {"profile": "table-4.1", "scale": 1.0, "gyro_bias": [0.01, -0.02, 0.015],
                  "gyro_bias_walk": 1e-4},
        "filter": dict(FILTER_TABLE),
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
        "engine": "fast",
    }


def _configs(config):
    """(run, estimator, scenario, its resolved config) of every run."""
    common = {"noise": copy.deepcopy(config["noise"]), "filter": dict(config["filter"]),
              "log_period": config["log_period"], "engine": config["engine"], "replay": False,
              "integrator": dict(config["integrator"])}
    runs = []
    for estimator in ESTIMATORS:
        for run, name, extra in (
                ("demo", "demo", {"duration": config["duration"],
                                  "settle_time": config["settle_time"]}),
                ("flips", "attitude-flips", {"duration": config["flips_duration"],
                                             "vehicle": "quadrotor"})):
            scenario = registered()[name]
            cfg = scenario.resolve({**common, **extra, "estimator": estimator})
            runs.append((run, estimator, scenario, cfg))
    return runs


def _simulate(config, *, seed=0, progress=None):
    metrics, series, outputs = {}, {}, {}
    for run, estimator, scenario, cfg in _configs(config):
        out = scenario.simulate(cfg, seed=seed, progress=progress)
        outputs[(run, estimator)] = out
        wanted = _DEMO_METRICS if run == "demo" else _FLIPS_METRICS
        metrics.update({f"{run}_{estimator}_{k}": v for k, v in out.metrics.items()
                        if k in wanted})
        series.update({f"{run}_{estimator}_{k}": v for k, v in out.series.items()})
    return ScenarioOutput(
        diagram=outputs[("demo", "mekf")].diagram, series=series, metrics=metrics,
        sim_time_s=len(ESTIMATORS) * (config["duration"] + config["flips_duration"]),
        figures={"filter_vs_raw": _figure(outputs, config["settle_time"])},
        **engine_of_runs((f"{run}, {estimator}", out.engine, out.engine_note)
                         for (run, estimator), out in outputs.items()))


def _figure(outputs, settle_time):
    def draw(ax, _series):
        for estimator in ESTIMATORS:
            color = _COLORS[estimator]
            demo = outputs[("demo", estimator)].series
            s, tr = demo["state"], demo["trajectory"]
            e = np.linalg.norm(s.block("x", "y", "z") - tr.block("px", "py", "pz"), axis=1)
            late = s.t >= settle_time
            ax[0].semilogy(s.t[late], 1000 * e[late], lw=0.9, color=color, label=estimator)
            flips = outputs[("flips", estimator)].series
            lam = attitude_errors(rotations(flips["state"]), rotations(flips["reference"]))
            ax[2].semilogy(flips["state"].t, np.maximum(lam, 1e-9), lw=0.9, color=color,
                           label=estimator)
            if "estimate" in demo:
                t = demo["estimate"].t
                ax[1].semilogy(t[t >= settle_time], estimate_angles(demo)[t >= settle_time],
                               lw=0.9, color=color, label=f"{estimator} estimate")
                if estimator == "mekf":
                    ax[1].semilogy(t[t >= settle_time],
                                   estimate_angles(demo, "imu_attitude")[t >= settle_time],
                                   color=_COLORS["none"], lw=0.6, alpha=0.6,
                                   label="raw IMU attitude")
        ax[0].set_ylabel(f"demo |chi - chi_d| [mm], t >= {settle_time:g} s")
        ax[1].set_ylabel("demo: angle of the\nattitude read [rad]")
        ax[2].set_ylabel("flips Lambda(R, R_d)")
        for a in ax:
            a.legend(loc="upper right", fontsize=7, ncol=2)

    return stacked_figure(3, "filter-vs-raw: the demo (top two), the flips (bottom)\n"
                             "Table 4.1 noise and a gyro bias", draw, sharex=False)


def _scene(config, series):
    bodies = [rigid_body_body(series, f"demo_{e}_state", "quadrotor", f"demo, {e}",
                              reference=f"demo_{e}_attitude_reference")
              for e in ESTIMATORS if f"demo_{e}_state" in series]
    if not bodies:
        return None
    first = next(e for e in ESTIMATORS if f"demo_{e}_trajectory" in series)
    return Scene(bodies, [trajectory_curve(series, f"demo_{first}_trajectory")],
                 caption="the demo's runs side by side")


register(Scenario(
    name="filter-vs-raw",
    summary="beyond the thesis: the demo and the flips under Table 4.1 noise and a gyro bias, "
            "closed on the raw IMU, the complementary filter, the MEKF and the truth",
    defaults=_defaults(), simulate=_simulate,
    ranges=dict(ESTIMATOR_RANGES),
    scene=_scene,
    thesis="beyond the thesis: §8.2.4, the controllers closed on a geometric filter"))
