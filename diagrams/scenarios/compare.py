"""`compare-attitude-laws`: every registered attitude law (`cvdrake.controllers.law_names()`:
the thesis' (6.19), (6.23) and exact class-C_R laws, F_R,Omega, the SE(3) baseline of
Lee, Leok and McClamroch and the linear state feedback of the hover LQR) flies the same start on the same satellite block, each with the
`attitude` table's gains where it takes them (its own defaults for its other parameters).

Metrics per law L (prefix `law_L_`, L the law's name with "." and "-" as "_"): `settled`,
`settling_time` [s] (Lambda below 0.01 for good), `max_torque` [N m], `revolutions`, and
the step metrics of the rotation angle from its start to 0 (`rise_time` [s], 90 % to 10 %
of the start; `overshoot`, past 0 as a share of the start: `cvdrake.diagrams.metrics.
step_metrics`). A law whose run stops, or that refuses the start (one on its excluded
set), has `settled` = 0 and a note saying why; `laws_unsettled` counts them. The
comparison is "ok" while at least one law settles, "diverged" when none does, and
"stopped" when no law could fly at all. The default start is 150 deg
about (1, 2, 2) / 3, outside (6.23)'s domain (Lambda = 2.73 > 2): (6.23) turns the body to
its other equilibrium, the half turn (`settled` = 0), while the others right it; the SE(3)
law, whose e_R is small near a half turn, starts slowly and asks for a fifth of (6.19)'s
torque.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from cvdrake.controllers import law_names
from cvdrake.diagrams.attitude_runs import (
    ATTITUDE_CHOICES,
    ATTITUDE_RANGES,
    attitude_defaults,
    attitude_metrics,
    attitude_scene,
    fly_attitude_loop,
    lambda_series,
)
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.glossary import law_prefix
from cvdrake.diagrams.metrics import step_metrics
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.simulation import SimulationError
from cvdrake.diagrams.vehicles import body_follows_vehicle

__all__ = ["angle_degrees"]

_START = list(np.radians(150.0) * np.array([1.0, 2.0, 2.0]) / 3.0)


def angle_degrees(series) -> np.ndarray:
    """The rotation angle [deg] from R_d to R per sample (from Lambda = 2 sqrt 2 sin(a / 2))."""
    lam = lambda_series(series)
    return np.degrees(2.0 * np.arcsin(np.minimum(1.0, lam / (2.0 * math.sqrt(2.0)))))


def _compare(config, *, seed=0, progress=None):
    runs, metrics, series, notes, done = {}, {}, {}, {}, {}
    for law in law_names():
        prefix = law_prefix(law)
        try:
            built, logged = fly_attitude_loop(copy.deepcopy(config), law=law, seed=seed,
                                              progress=progress,
                                              label=f"compare-attitude-laws ({law})")
        except ConfigError:
            raise
        except (SimulationError, ValueError) as err:  # it stopped, or refused its start
            metrics[prefix + "settled"] = 0.0
            notes[prefix + "settled"] = str(err).splitlines()[0] if isinstance(
                err, SimulationError) else f"refused the start: {str(err).splitlines()[0]}"
            continue
        runs[law] = built
        done[law] = logged
        series.update({prefix + name: value for name, value in logged.items()})
        measured = attitude_metrics(logged, config["duration"])
        angle = angle_degrees(logged)
        step = step_metrics(logged["state"].t, angle, float(angle[0]), 0.0)
        for name in ("settled", "settling_time", "max_torque", "revolutions"):
            metrics[prefix + name] = measured[name]
        metrics[prefix + "rise_time"] = config["duration"] if step.rise_time is None \
            else step.rise_time
        metrics[prefix + "overshoot"] = step.overshoot

    def draw(ax, _series):
        for law, logged in done.items():
            ax[0].plot(logged["state"].t, angle_degrees(logged), label=law)
            ax[1].plot(logged["torque"].t, np.linalg.norm(logged["torque"].data, axis=1),
                       label=law)
        ax[0].set_ylabel("rotation angle from R_d [deg]")
        ax[1].set_ylabel("|torque| [N m]")
        ax[1].set_yscale("log")
        ax[0].legend(fontsize=8)

    metrics["laws_unsettled"] = float(sum(metrics[law_prefix(law) + "settled"] == 0.0
                                          for law in law_names()))
    if not runs:  # nothing flew to compare
        raise SimulationError("every law stopped or refused the start; "
                              + "; ".join(f"{k[:-len('settled')].rstrip('_')}: {v}"
                                          for k, v in notes.items()))
    first = next(iter(runs.values()))
    return ScenarioOutput(diagram=first.diagram, series=series, metrics=metrics,
                          **engine_of_runs((law, built.engine, built.engine_note)
                                           for law, built in runs.items()),
                          sim_time_s=len(runs) * config["duration"],
                          figures={"compare_attitude_laws": stacked_figure(
                              2, "Every registered attitude law from the same start", draw)},
                          notes=notes)


def _scene(config, series):
    return attitude_scene(config, series, tuple(
        (law, law_prefix(law) + "state", law_prefix(law) + "reference")
        for law in law_names()))


_DEFAULTS = attitude_defaults(duration=8.0, rotvec=_START, reference={})
del _DEFAULTS["attitude"]["law"]  # it flies every law, with these gains where they apply

register(Scenario(
    name="compare-attitude-laws",
    summary="every registered attitude law (the thesis' and the SE(3) baseline) from the "
            "same 150 deg start: settling, rise, overshoot, torque, turns",
    defaults=_DEFAULTS,
    simulate=_compare,
    choices=ATTITUDE_CHOICES,
    ranges=ATTITUDE_RANGES,
    dependent_defaults=body_follows_vehicle,
    # a comparison in which no law settled has nothing to show: "diverged"
    metric_limits={"laws_unsettled": len(law_names()) - 0.5},
    scene=_scene,
    thesis="beyond the thesis: §6.5-6.6's laws and §8.2's beside a textbook baseline",
))
