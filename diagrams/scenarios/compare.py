"""The comparisons of laws and controllers.

`compare-attitude-laws`: every registered attitude law (`cvdrake.controllers.law_names()`:
the thesis' (6.19), (6.23) and exact class-C_R laws, F_R,Omega, the SE(3) baseline of
Lee, Leok and McClamroch and the linear state feedback of the hover LQR) flies the same
start on the same satellite block, each with the `attitude` table's gains where it takes
them (its own defaults for its other parameters).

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

`compare-controllers`: the controllers of `cvdrake.diagrams.baselines` on the cascade
through the `CASES`, each `duration` s (errors after `settle_time`; upside down, which
recovers first, over the last fifth; the steps' metrics from their start): per run
(prefix `controller_prefix`) the tracking errors, the actual tilt, the peaks of torque
and rotor force, saturation, for upside down its recovery, for the steps their rise,
overshoot and settling (`step_metrics` of the distance to the hover point or the angle
from R_d), and `converged`; a run that diverges is a row with its note,
`runs_not_converged` counts them. `case` flies one case; `step.position_m`,
`step.attitude_deg` size the steps.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from cvdrake.controllers import law_names
from cvdrake.params import RigidBodyParams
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
from cvdrake.diagrams.plotting import stacked_axes, stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.simulation import SimulationError
from cvdrake.diagrams.vehicles import body_follows_vehicle

__all__ = ["angle_degrees", "CASES", "controller_prefix"]

_START = list(np.radians(150.0) * np.array([1.0, 2.0, 2.0]) / 3.0)


def angle_degrees(series, reference: str = "reference") -> np.ndarray:
    """The rotation angle [deg] from R_d to R per sample (from Lambda = 2 sqrt 2 sin(a / 2))
    of the logged ``state`` and the R_d of the series `reference` (a cascade's:
    ``attitude_reference``)."""
    from cvdrake.diagrams.metrics import attitude_errors, rotations

    lam = lambda_series(series) if reference == "reference" else attitude_errors(
        rotations(series["state"]), rotations(series[reference]))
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


# --- compare-controllers: the thesis' cascade against the baselines, case by case -----------

CASES = {
    "circle": "the unit circle at 1.2 m/s, Table 4.1 noise",
    "fast_circle": "the unit circle at 3.3 m/s, Table 4.1 noise",
    "model_error": "the 1.2 m/s circle flown with 10 % more mass and 20 % more inertia than "
                   "the controllers assume, Table 4.1 noise",
    "upside_down": "released at 178 deg about b1 over its hover point, Table 4.1 noise",
    "position_step": "a step of step.position_m in x at hover, no noise",
    "attitude_step": "released at step.attitude_deg about b1 at hover, no noise",
}
"""The cases of `compare-controllers` (the metric prefix `<controller>_<case>_`)."""

_STEPS = ("position_step", "attitude_step")


def controller_prefix(controller: str, case: str) -> str:
    """The metric prefix of one run of `compare-controllers`: "lee_se3_circle_"."""
    return f"{controller.replace('-', '_')}_{case}_"


def _case_config(config: dict, case: str, controller: str) -> dict:
    """A cascade config (`cvdrake.diagrams.cascade` tables) for one run: the comparison's
    own keys, the case's reference, start, noise and model error, the controller's tables."""
    from cvdrake.diagrams.baselines import controller_tables
    from cvdrake.diagrams.cascade import cascade_defaults, trajectory_table
    from cvdrake.diagrams.vehicles import model_error_table

    cfg = cascade_defaults(config["duration"], config["vehicle"])
    for key in ("log_period", "settle_time", "engine", "plant", "mixer", "noise", "estimator",
                "filter", "body", "vehicle_params", "integrator"):
        cfg[key] = copy.deepcopy(config[key])
    hover = [0.0, 0.0, -1.0]
    if case == "fast_circle":
        cfg["trajectory"] = trajectory_table(speed=3.3)
    elif case == "model_error":
        cfg["model_error"] = model_error_table("plant", 1.1, (1.2, 1.2, 1.2))
    elif case in ("upside_down",) + _STEPS:
        cfg["trajectory"] = trajectory_table("hover", center=hover)
        turn = {"upside_down": 178.0, "attitude_step": config["step"]["attitude_deg"]}
        cfg["initial"].update(position=[hover[0] - (config["step"]["position_m"]
                                                    if case == "position_step" else 0.0),
                                        hover[1], hover[2]],
                              rotvec=[float(np.radians(turn.get(case, 0.0))), 0.0, 0.0])
        if case in _STEPS:
            cfg["noise"]["profile"] = "none"
        else:  # upside down: measured once it is back, over the last fifth
            cfg["settle_time"] = max(cfg["settle_time"], 0.8 * config["duration"])
    tables = controller_tables(controller, RigidBodyParams(**cfg["body"]))
    cfg["attitude"] = tables["attitude"]
    cfg["position"].update(tables["position"])
    return cfg


def _step_response(case, series):
    """(t, error): the step case's signed error along the step, so that an overshoot
    crosses zero: x - x_d [m] (the position step is along x), or the roll of R_d^T R about
    the body's x axis [deg] (the attitude step's axis)."""
    from cvdrake.diagrams.metrics import rotations
    from cvdrake.so3 import log

    state = series["state"]
    if case == "position_step":
        return state.t, state.data[:, 12] - series["trajectory"].data[:, 0]
    errors = zip(rotations(series["attitude_reference"]), rotations(state))
    return state.t, np.degrees([log(R_d.T @ R)[0] for R_d, R in errors])


def _run_metrics(case, out, config) -> dict:
    """The comparison's metrics of one flight (`fly_cascade`'s, with the actual tilt, the
    peaks of torque and rotor force, and for a step its step metrics)."""
    from cvdrake.diagrams.metrics import rotations, tilt_degrees
    from cvdrake.diagrams.scenarios.cascade import CASCADE_LIMITS

    s = out.series
    m = {name: out.metrics[name] for name in ("position_rms_error", "position_max_error",
                                              "attitude_error_rms", "saturation_fraction")}
    m["max_tilt_deg"] = float(np.max(tilt_degrees(rotations(s["state"]))))
    m["max_torque"] = float(np.max(np.linalg.norm(s["torque"].data, axis=1)))
    if "rotor_forces" in s:
        m["max_rotor_force"] = float(np.max(s["rotor_forces"].data))
    if case == "upside_down":
        for name in ("recovered", "recovery_time", "altitude_loss"):
            m[name] = out.metrics[name]
    if case in _STEPS:
        t, error = _step_response(case, s)
        step = step_metrics(t, error, float(error[0]), 0.0)
        m["step_rise_time"] = config["duration"] if step.rise_time is None else step.rise_time
        m["step_overshoot"] = step.overshoot
        m["step_settling_time"] = config["duration"] if step.settling_time is None \
            else step.settling_time
    m["converged"] = float(all(out.metrics[k] <= v for k, v in CASCADE_LIMITS.items()))
    return m


def _compare_controllers(config, *, seed=0, progress=None):
    from cvdrake.diagrams.baselines import CONTROLLERS
    from cvdrake.diagrams.scenarios.cascade import fly_cascade

    cases = list(CASES) if config["case"] == "all" else [config["case"]]
    metrics, series, notes, runs, flown, statuses = {}, {}, {}, [], {}, []
    for case in cases:
        for controller in CONTROLLERS:
            prefix = controller_prefix(controller, case)
            cfg = _case_config(config, case, controller)
            try:
                out, _ = fly_cascade(f"compare-controllers ({controller}, {case})", cfg, cfg,
                                     seed=seed, progress=progress,
                                     recovery_metrics=case == "upside_down")
            except ConfigError:
                raise
            except SimulationError as err:  # it diverged or stopped: a row with its note
                metrics[prefix + "converged"] = 0.0
                notes[prefix + "converged"] = str(err).splitlines()[0]
                statuses.append(err.status)
                continue
            measured = _run_metrics(case, out, cfg)
            metrics.update({prefix + k: v for k, v in measured.items()})
            series.update({prefix + k: v for k, v in out.series.items()})
            runs.append((f"{controller}, {case}", out.engine, out.engine_note))
            flown[(controller, case)] = out
    metrics["runs_not_converged"] = float(sum(
        metrics[controller_prefix(c, k) + "converged"] == 0.0
        for k in cases for c in CONTROLLERS))
    if not flown:  # diverged where every run did, else stopped
        status = "diverged" if set(statuses) == {"diverged"} else "stopped"
        raise SimulationError(f"every run of the comparison {status}; " + "; ".join(
            f"{k[:-len('converged')].rstrip('_')}: {v}" for k, v in notes.items()),
                              status=status)
    headline = {"circle": "position_rms_error", "fast_circle": "position_rms_error",
                "model_error": "position_rms_error", "upside_down": "recovery_time",
                "position_step": "step_settling_time", "attitude_step": "step_settling_time"}
    units = {"position_rms_error": "m", "recovery_time": "s", "step_settling_time": "s"}

    def bars(_series):
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), squeeze=False)
        for ax, case in zip(axes.ravel(), CASES):
            name = headline[case]
            # a run that did not converge is its note, not a bar that sets the scale
            values = [metrics.get(controller_prefix(c, case) + name, np.nan)
                      if metrics.get(controller_prefix(c, case) + "converged") != 0.0
                      else np.nan for c in CONTROLLERS]
            ax.bar(range(len(CONTROLLERS)), values,
                   color=[f"C{i}" for i in range(len(CONTROLLERS))])
            for k, c in enumerate(CONTROLLERS):
                if metrics.get(controller_prefix(c, case) + "converged") == 0.0:
                    ax.text(k, 0, "did not\nconverge", ha="center", va="bottom", fontsize=8)
            ax.set_xticks(range(len(CONTROLLERS)),
                          [c.replace("-", "-\n") for c in CONTROLLERS])
            ax.set_title(f"{case}: {name.replace('_', ' ')}", fontsize=10)
            ax.set_ylabel(units[name])
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle("compare-controllers: each controller on the same cases")
        fig.tight_layout()
        return fig

    def steps(_series):
        fig, ax = stacked_axes(2, "compare-controllers: the step responses")
        for row, case in enumerate(_STEPS):
            for controller in CONTROLLERS:
                if (controller, case) in flown:
                    out = flown[(controller, case)]
                    t, error = _step_response(case, out.series)
                    ax[row].plot(t, error, label=controller)
            ax[row].set_ylabel("x - x_d [m]" if case == "position_step"
                               else "roll error about x [deg]")
            ax[row].legend(fontsize=8)
        ax[-1].set_xlabel("t [s]")
        fig.tight_layout()
        return fig

    first = next(iter(flown.values()))
    return ScenarioOutput(diagram=first.diagram, series=series, metrics=metrics,
                          sim_time_s=len(flown) * config["duration"],
                          figures={"compare_controllers": bars, "step_responses": steps},
                          notes=notes, **engine_of_runs(runs))


def _controllers_defaults():
    from cvdrake.diagrams.cascade import cascade_defaults

    d = cascade_defaults(10.0)
    for key in ("attitude", "position", "trajectory", "initial", "model_error"):
        del d[key]  # each case's and each controller's own
    d["case"] = "all"
    d["step"] = {"position_m": 1.0, "attitude_deg": 30.0}
    return d


register(Scenario(
    name="compare-controllers",
    summary="the thesis' cascade ((7.5) over (6.19)) against the SE(3) law and the hover "
            "LQR on the quadrotor: two circles, model error, upside down, position and "
            "attitude steps",
    defaults=_controllers_defaults(),
    simulate=_compare_controllers,
    choices={"case": ["all", *CASES]},
    ranges={"step.position_m": (0.01, 5.0), "step.attitude_deg": (1.0, 179.0)},
    dependent_defaults=body_follows_vehicle,
    # a comparison where no run converged has nothing to show
    metric_limits={"runs_not_converged": 3 * len(CASES) - 0.5},
    thesis="beyond the thesis: §7.3's cascade beside textbook controllers",
))
