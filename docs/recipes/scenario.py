"""Recipe: add a scenario. Put this file in `diagrams/scenarios/` (every module of
`cvdrake.diagrams.scenarios` is imported before the registry's first look-up): `cvdrake run
attitude-step` then runs it with every key of the attitude scenarios (vehicle, body, law and
its parameters, noise, estimator, engine) and its own `step_deg`, declared here. Render its
docs page's picture with `python docs/render_scenarios.py attitude-step`."""

import numpy as np

from cvdrake.declarations import Key
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.attitude import law_follows_choice
from cvdrake.diagrams.attitude_runs import (
    ATTITUDE_CHOICES,
    ATTITUDE_RANGES,
    CONVERGED_LAMBDA,
    attitude_defaults,
    attitude_figure,
    attitude_metrics,
    attitude_scene,
    fly_attitude_loop,
)
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.vehicles import body_follows_vehicle

NAME = "attitude-step"


def _defaults():
    config = attitude_defaults(duration=6.0, rotvec=[0.0, 0.0, 0.0], reference={})
    config["step_deg"] = 90.0
    return config


def _check(config):
    """The start is `step_deg`'s: a changed `initial.rotvec` is refused, not ignored."""
    if config["initial"]["rotvec"] != [0.0, 0.0, 0.0]:
        raise ConfigError("config key 'initial.rotvec': attitude-step starts from step_deg")


def _simulate(config, *, seed=0, progress=None):
    """The registered law of `attitude` from a roll of `step_deg` back to upright."""
    config = {**config, "initial": {**config["initial"], "rotvec": [
        float(np.radians(config["step_deg"])), 0.0, 0.0]}}
    built, series = fly_attitude_loop(config, label=NAME, seed=seed, progress=progress)
    return ScenarioOutput(
        diagram=built.diagram, series=series,
        metrics=attitude_metrics(series, config["duration"]),
        sim_time_s=config["duration"], engine=built.engine, engine_note=built.engine_note,
        figures={"attitude_step": attitude_figure(f"{NAME}: attitude and rate errors")})


register(Scenario(
    name=NAME, summary="the attitude law back to upright from a roll step of step_deg",
    defaults=_defaults(), simulate=_simulate,
    keys={"step_deg": Key("deg", "the roll the run starts from", range=(0.0, 179.0))},
    choices=ATTITUDE_CHOICES, ranges=ATTITUDE_RANGES, check=_check,
    metric_limits={"final_attitude_error": CONVERGED_LAMBDA},
    dependent_defaults=(body_follows_vehicle, law_follows_choice), scene=attitude_scene,
    thesis="beyond the thesis: a recipe on the attitude loop of chapter 6"))
