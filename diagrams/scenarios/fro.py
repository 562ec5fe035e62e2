"""The first controller of the family F_{R,Omega} (§8.2.1) on the starts of chapter 6:
`fro-stabilization` (179.94 deg, as `attitude-stabilization`) and `fro-flips` (flips at
2.5 rad/s from 90 deg of pitch, as `attitude-flips`), beyond the thesis
(`cvdrake.controllers.velocity_errors`).

They are the attitude scenarios' runs with the registered law "fro" (`attitude.law`, the
only choice here): `FROmegaController(attitude.function, K = attitude.K [1/s],
a = attitude.a)` makes g' = -K g exactly for g = vee(f) of example `attitude.function`
("1".."5"), closed on the vehicle block's IMU at `attitude.rate_hz` like the chapter-6 laws
(the same keys otherwise: `vehicle`, `body`, `noise`, `estimator`, `initial`, `reference`,
`thrust_fraction`, `engine`; `--set attitude.law=fro` flies the same law in any attitude or
cascade scenario). Metrics: those of the attitude scenarios (`attitude_metrics`) and
`g_final` (|g| at the end). A state where the example's dg/dOmega is singular (A2 fails:
example 5 at R = R_d) stops the run with one line.

`fro-noise` compares the noise sensitivity of the law (`attitude`) with a `baseline` law
((6.19) with K1 = 9, K2 = 6 by default; `baseline.law` and its parameters) on the start of
`fro-stabilization`: `seeds` runs of each under the `noise` table (Table 4.1
by default) with the same seeds (seed, seed + 1, ...), both on the `engine` asked for, for
20 s (the last 20 % lies after both transients: at 16 s the law's e^-t tail is below 1e-6).
Metrics per law L (`fro`, `baseline`), mean and standard deviation over the seeds:
`L_steady_state_attitude_error_mean|_sd`, `L_torque_rms_steady_mean|_sd` (the torque's RMS
over the last 20 %, N m: the noise the law passes to the actuators, the steady torque being
0), `L_settling_time_mean` (a run that never settles counts its duration),
`L_settled_fraction`, `L_max_torque_mean`; and `lambda_ratio`, `torque_ratio` (fro over
the baseline, of the means). Both laws hold their torque at `attitude.rate_hz` and follow
the same `reference`; the scenario's diagram and its logged series (`fro_*`,
`baseline_*`) are those of the first seed's runs.
"""

from __future__ import annotations

import copy

import numpy as np

from cvdrake.diagrams.attitude import law_follows_choice, law_table
from cvdrake.diagrams.metrics import estimation_metrics
from cvdrake.diagrams.scenario import (
    Scenario,
    ScenarioOutput,
    engine_of_runs,
    register,
    registered,
)
from cvdrake.diagrams.attitude_runs import (
    ATTITUDE_CHOICES,
    ATTITUDE_RANGES,
    CONVERGED_LAMBDA,
    FLIPS_START,
    STABILIZATION_START,
    attitude_defaults,
    attitude_figure,
    attitude_metrics,
    attitude_scene,
    euler_figure,
    fly_attitude_loop,
    lambda_series,
)
from cvdrake.diagrams.vehicles import body_follows_vehicle


def _defaults(start: dict, function: str):
    d = attitude_defaults(**start)
    d["attitude"] = law_table({"function": function, "rate_hz": 1000.0}, "fro")
    return d


def _run(config, *, seed=0, progress=None, name=""):
    def log_g(builder, logs, law_port, period):
        logs.add(builder, "g", law_port("f"), ["g1", "g2", "g3"], period)

    built, series = fly_attitude_loop(config, label=name, seed=seed, progress=progress,
                                       extra_logs=log_g)
    t = series["state"].t
    metrics = {**attitude_metrics(series, config["duration"]),
               "g_final": float(np.linalg.norm(series["g"].data[-1])),
               **estimation_metrics(series, t >= 0.8 * t[-1])}
    figures = {"attitude_error": attitude_figure(f"{name}: attitude and rate errors"),
               "euler_torques": euler_figure(f"{name}: Euler angles and torques")}
    return ScenarioOutput(diagram=built.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=built.engine,
                          engine_note=built.engine_note)


def _register(name, summary, start, function, thesis):
    def run(config, *, seed=0, progress=None):
        return _run(config, seed=seed, progress=progress, name=name)

    register(Scenario(name=name, summary=summary, defaults=_defaults(start, function),
                      simulate=run, choices={**ATTITUDE_CHOICES, "attitude.law": ["fro"]},
                      ranges=ATTITUDE_RANGES,
                      metric_limits={"final_attitude_error" if start is STABILIZATION_START
                                     else "steady_state_attitude_error_max":
                                     CONVERGED_LAMBDA},
                      dependent_defaults=(body_follows_vehicle, law_follows_choice),
                      scene=attitude_scene, thesis=thesis))


def _noise_defaults():
    d = copy.deepcopy(registered()["fro-stabilization"].defaults)
    d["noise"]["profile"] = "table-4.1"
    d["baseline"] = law_table({}, "6.19")
    d["seeds"] = 6
    d["duration"] = 20.0  # the steady window (the last 20 %) after both transients
    d.pop("replay", None)  # several runs: no replay
    return d


NOISE_LAWS = ("fro", "baseline")
"""The runs of `fro-noise`: the F_R,Omega law and the baseline law ((6.19) by default)."""
_NOISE_METRICS = ("steady_state_attitude_error", "torque_rms_steady", "settling_time",
                  "max_torque", "settled")


def _noise_configs(config):
    """(law, its resolved config) of `fro-noise`'s two runs per seed."""
    common = {k: copy.deepcopy(config[k]) for k in
              ("duration", "log_period", "noise", "body", "initial", "reference", "integrator",
               "vehicle", "estimator", "filter", "thrust_fraction")}
    common.update(engine=config["engine"], replay=False)
    fro = registered()["fro-stabilization"]
    base = registered()["attitude-stabilization"]
    rate = config["attitude"]["rate_hz"]
    return [("fro", fro.resolve({**common, "attitude": copy.deepcopy(config["attitude"])})),
            ("baseline", base.resolve({**common, "attitude": {
                **copy.deepcopy(config["baseline"]), "rate_hz": rate}}))]


def _simulate_noise(config, *, seed=0, progress=None):
    runs = _noise_configs(config)
    per = {law: {k: [] for k in _NOISE_METRICS} for law in NOISE_LAWS}
    lam = {law: [] for law in NOISE_LAWS}
    series, diagram = {}, None
    engines = []  # (run, engine, note) of each run
    n = int(config["seeds"])
    for k in range(n):
        for law, cfg in runs:
            label = f"fro-noise, {law}, seed {k + 1}/{n}"
            if law == "fro":
                out = _run(cfg, seed=seed + k, progress=progress, name=label)
            else:
                built, run_series = fly_attitude_loop(cfg, label=label, seed=seed + k,
                                                       progress=progress)
                out = ScenarioOutput(diagram=built.diagram, series=run_series,
                                     metrics=attitude_metrics(run_series, cfg["duration"]),
                                     sim_time_s=cfg["duration"], engine=built.engine,
                                     engine_note=built.engine_note)
            engines.append((label, out.engine, out.engine_note))
            t, torque = out.series["torque"].t, out.series["torque"].data
            tail = t >= 0.8 * t[-1]
            values = {**out.metrics, "torque_rms_steady":
                      float(np.sqrt(np.mean(np.sum(torque[tail] ** 2, axis=1))))}
            for key in _NOISE_METRICS:
                per[law][key].append(values[key])
            lam[law].append((out.series["state"].t, lambda_series(out.series)))
            if k == 0:
                series.update({f"{law}_{name}": v for name, v in out.series.items()})
                diagram = diagram or out.diagram  # the F_R,Omega loop's
    metrics = {}
    for law in NOISE_LAWS:
        for key in _NOISE_METRICS[:2]:
            metrics[f"{law}_{key}_mean"] = float(np.mean(per[law][key]))
            metrics[f"{law}_{key}_sd"] = float(np.std(per[law][key]))
        for key in _NOISE_METRICS[2:4]:
            metrics[f"{law}_{key}_mean"] = float(np.mean(per[law][key]))
        metrics[f"{law}_settled_fraction"] = float(np.mean(per[law]["settled"]))
    metrics["lambda_ratio"] = (metrics["fro_steady_state_attitude_error_mean"]
                               / metrics["baseline_steady_state_attitude_error_mean"])
    metrics["torque_ratio"] = (metrics["fro_torque_rms_steady_mean"]
                               / metrics["baseline_torque_rms_steady_mean"])
    return ScenarioOutput(
        diagram=diagram, series=series, metrics=metrics,
        sim_time_s=2 * n * config["duration"],
        figures={"fro_noise": _noise_figure(lam, per, config)}, **engine_of_runs(engines))


def _brief(value) -> str:
    """A gain as the figure's legend gives it: a number, else its list."""
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def _noise_figure(lam, per, config):
    def make(_series):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        colors = {"fro": "tab:purple", "baseline": "tab:blue"}
        labels = {"fro": f"F_R,Omega example {config['attitude']['function']} (K = "
                         f"{_brief(config['attitude']['K'])})",
                  "baseline": f"({config['baseline']['law']}) (" + ", ".join(
                      f"{k} = {_brief(v)}" for k, v in config["baseline"].items()
                      if k != "law") + ")"}
        for law in NOISE_LAWS:
            for i, (t, y) in enumerate(lam[law]):
                ax[0].semilogy(t, np.maximum(y, 1e-9), color=colors[law], lw=0.7, alpha=0.7,
                               label=labels[law] if i == 0 else None)
            x = per[law]["steady_state_attitude_error"]
            y = per[law]["torque_rms_steady"]
            ax[1].plot(x, y, "o", color=colors[law], label=labels[law])
        ax[0].set_xlabel("t [s]")
        ax[0].set_ylabel("Lambda(R, R_d)")
        ax[0].set_title(f"from 179.94 deg, {len(lam['fro'])} noise seeds each")
        ax[1].set_xlabel("steady Lambda (mean over the last 20 %)")
        ax[1].set_ylabel("steady torque RMS [N m]")
        ax[1].set_title("per seed: attitude error against actuator noise")
        for a in ax:
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8)
        fig.suptitle(f"noise sensitivity under {config['noise']['profile']} noise "
                     f"(x {config['noise']['scale']:g}), same seeds")
        fig.tight_layout()
        return fig

    return make


_register("fro-stabilization",
          "beyond the thesis (§8.2.1): g' = -K g for an F_R,Omega function (example 2), "
          "the satellite upright from 179.94 deg", STABILIZATION_START, "2",
          "beyond the thesis: §8.2.1's family on the start of §6.5.1")
_register("fro-flips",
          "beyond the thesis (§8.2.1): g' = -K g for an F_R,Omega function (example 3), "
          "flips at 2.5 rad/s from 90 deg of pitch", FLIPS_START, "3",
          "beyond the thesis: §8.2.1's family on the flips of §6.5.3")


def _register_noise():
    fro = registered()["fro-stabilization"]
    register(Scenario(
        name="fro-noise",
        summary="beyond the thesis (§8.2.1): the F_R,Omega law and (6.19) from 179.94 deg over "
                "noise seeds (Table 4.1): steady attitude error and torque noise",
        defaults=_noise_defaults(), simulate=_simulate_noise,
        choices=dict(fro.choices), ranges=dict(fro.ranges),
        dependent_defaults=(body_follows_vehicle, law_follows_choice),
        thesis="beyond the thesis: §8.2.1's law against (6.19) on the start of §6.5.1, "
               "under noise"))


_register_noise()
