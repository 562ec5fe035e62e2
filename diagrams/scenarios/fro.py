"""The first controller of the family F_{R,Omega} (§8.2.1) on the starts of chapter 6:
`fro-stabilization` (179.94 deg, as `attitude-stabilization`) and `fro-flips` (flips at
2.5 rad/s from 90 deg of pitch, as `attitude-flips`), beyond the thesis
(`cvdrake.controllers.velocity_errors`).

The law `FROmegaController(fro.function, K = fro.K [1/s], a = fro.a)` makes g' = -K g exactly
for g = vee(f) of example `fro.function` ("1".."5"), closed on the vehicle block's IMU at
`fro.rate_hz` like the chapter-6 laws (the same keys otherwise: `vehicle`, `body`,
`noise`, `estimator`, `initial`, `reference`, `thrust_fraction`). It runs on the reference
engine. Metrics: those of the attitude scenarios (`attitude_metrics`) and `g_final` (|g| at
the end). A state where the example's dg/dOmega is singular (A2 fails: example 5 at
R = R_d) stops the run with one line.
"""

from __future__ import annotations

import copy

import numpy as np

from cvdrake.controllers.velocity_errors import FRO_EXAMPLES, FROmegaController
from cvdrake.diagrams.metrics import estimation_metrics
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register, registered
from cvdrake.diagrams.scenarios.attitude import (
    _CHOICES,
    _RANGES,
    CONVERGED_LAMBDA,
    _attitude_figure,
    _euler_figure,
    _scene,
    attitude_metrics,
)
from cvdrake.diagrams.scenarios.attitude import _run as _run_attitude_loop
from cvdrake.diagrams.vehicles import body_follows_vehicle


def _defaults(base: str, function: str):
    d = copy.deepcopy(registered()[base].defaults)
    for key in ("attitude", "replay"):
        del d[key]
    d["engine"] = "reference"
    d["fro"] = {"function": function, "K": 5.0, "a": 1.0, "rate_hz": 1000.0}
    return d


def _run(config, *, seed=0, progress=None, name=""):
    p = config["fro"]

    def make_law(vehicle):
        return (FROmegaController(p["function"], J=vehicle.body.J, K=p["K"], a=p["a"]),
                p["rate_hz"])

    def log_g(builder, logs, controller, period):
        logs.add(builder, "g", controller.GetOutputPort("f"), ["g1", "g2", "g3"], period)

    built, series = _run_attitude_loop(config, label=name, seed=seed, progress=progress,
                                       make_law=make_law, extra_logs=log_g)
    t = series["state"].t
    metrics = {**attitude_metrics(series, config["duration"]),
               "g_final": float(np.linalg.norm(series["g"].data[-1])),
               **estimation_metrics(series, t >= 0.8 * t[-1])}
    figures = {"attitude_error": _attitude_figure(f"{name}: attitude and rate errors"),
               "euler_torques": _euler_figure(f"{name}: Euler angles and torques")}
    return ScenarioOutput(diagram=built.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=built.engine,
                          engine_note=built.engine_note)


def _register(name, summary, base, function, thesis):
    def run(config, *, seed=0, progress=None):
        return _run(config, seed=seed, progress=progress, name=name)

    choices = {k: v for k, v in _CHOICES.items() if not k.startswith("attitude.")}
    choices["engine"] = ["reference"]
    choices["fro.function"] = list(FRO_EXAMPLES)
    ranges = {k: v for k, v in _RANGES.items() if not k.startswith("attitude.")}
    ranges.update({"fro.K": (1e-6, 1e4), "fro.a": (-1e3, 1e3), "fro.rate_hz": (1.0, 1e5)})
    register(Scenario(name=name, summary=summary, defaults=_defaults(base, function),
                      simulate=run, choices=choices, ranges=ranges,
                      matrix_keys={"body.J": 3},
                      metric_limits={"final_attitude_error" if base == "attitude-stabilization"
                                     else "steady_state_attitude_error_max":
                                     CONVERGED_LAMBDA},
                      dependent_defaults=body_follows_vehicle, scene=_scene,
                      thesis=thesis))


_register("fro-stabilization",
          "beyond the thesis (§8.2.1): g' = -K g for an F_R,Omega function (example 2), "
          "the satellite upright from 179.94 deg", "attitude-stabilization", "2",
          "beyond the thesis: §8.2.1's family on the start of §6.5.1")
_register("fro-flips",
          "beyond the thesis (§8.2.1): g' = -K g for an F_R,Omega function (example 3), "
          "flips at 2.5 rad/s from 90 deg of pitch", "attitude-flips", "3",
          "beyond the thesis: §8.2.1's family on the flips of §6.5.3")
