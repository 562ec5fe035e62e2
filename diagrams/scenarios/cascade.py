"""Cascade scenarios of chapter 7: the tracking outer loop over the class-C_R inner loop.

* `cascade-tracking-circle`: the unit circle at `trajectory.speed` (1.2 m/s; `--set
  trajectory.speed=3.3` for the aggressive case), Table 4.1 noise, from a point 0.1 m off
  the circle at rest; the speed rises over `trajectory.ramp_time` s. The heading follows
  the travel (`position.heading_mode`): with a fixed heading the yaw acceleration the
  reference demands at 3.3 m/s (about 10 rad/s^2) is five times what the quadrotor's rotor
  drag can give.
* `cascade-upside-down`: hover target, the vehicle released at 178 deg about b1; rotor forces
  stay in [f(pwm 0), f(pwm cap)] (never negative).
* `demo`: both in one flight: released upside down at the start of the unit circle, held
  there for `trajectory.hold_time` (6 s), then the circle ramps up to 3.3 m/s.
* `cascade-tracking-satellite`, `cascade-tracking-tailsitter`: the unit circle at 1.2 m/s;
  `cascade-reposition-underwater`: a 1.1 m move to a hover point at a fixed heading. The
  underwater vehicle has no yaw torque (tau_z = 0), so its heading stays where it is: a
  curve whose attitude reference turns about b3 is beyond it.
* `cascade-pathfollow-circle`: the path-following outer loop (§7.2) on the trajectory's
  path; `cascade-compare-outer-loops`: both outer loops on the same circle.

Every scenario flies the `trajectory` table of `cvdrake.diagrams.cascade` (kind hover,
circle, line, figure-eight, or sinusoid for path following); a key of that table that the
chosen kind does not read is refused when changed. `body.m` [kg] and `body.J` [kg m^2]
replace the vehicle's own mass and inertia when changed (the vehicle's own otherwise).

Metrics: `position_rms_error`, `position_max_error` (m, after `settle_time`; when following
a path: the distance to the path and the height error), `attitude_error_rms` (Lambda
between R and the commanded R_d, after `settle_time`), `max_tilt_command_deg` (largest
angle of b3d from the vertical after `settle_time`), `saturation_fraction` (share of
samples with a rotor at a force limit); for upside-down also `altitude_loss` (m, the largest
drop below the start) and `recovery_time` (s, from which on Lambda < 0.01 and the position
error < 5 cm). A run whose position or body rates leave the scenario's bounds stops as
diverged; one whose errors after `settle_time` exceed `metric_limits` ends as diverged.
"""

from __future__ import annotations

import copy

import numpy as np

from cvdrake.plants import RIGID_BODY_STATE
from cvdrake.diagrams.cascade import (
    TRAJECTORY_KEYS,
    TRAJECTORY_TABLE_KINDS,
    build_cascade,
    cascade_defaults,
    cascade_start,
    path_from_trajectory,
    trajectory_from_table,
    trajectory_table,
)
from cvdrake.diagrams.attitude import ESTIMATOR_RANGES, ESTIMATORS, law_follows_choice
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.vehicles import body_follows_vehicle, config_vehicle_params
from cvdrake.diagrams.metrics import (
    at_limit,
    attitude_errors,
    estimation_metrics,
    euler_degrees,
    limit_feasibility,
    position_errors,
    rotations,
    tilt_degrees,
)
from cvdrake.diagrams.monitor import Bound, body_rate_bound
from cvdrake.diagrams.plotting import plot_rate_errors, stacked_axes, stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.scene import (
    Scene,
    curve_of_path,
    rigid_body_body,
    trajectory_curve,
    vehicle_kind,
)
from cvdrake.diagrams.simulation import simulate_config

__all__ = ["cascade_metrics", "cascade_position_errors", "cascade_bounds", "fly_cascade",
           "CASCADE_LIMITS"]

POSITION_BOUND_FACTOR = 10.0  # position error bound: this times the trajectory's size [m]
_INF = float("inf")


_CHOICES = {"estimator": list(ESTIMATORS), "trajectory.kind": list(TRAJECTORY_TABLE_KINDS)}
_RANGES = {
    **ESTIMATOR_RANGES,
    "attitude.K1": (1e-6, 1e8), "attitude.K2": (1e-6, 1e8),
    "initial.rotvec": (-10.0, 10.0),
    "initial.omega": (-100.0, 100.0),
}
# a run whose errors after settle_time exceed these did not converge
CASCADE_LIMITS = {"position_max_error": 0.5, "attitude_error_rms": 0.3}


def _check(config, defaults):
    """ConfigError for a changed `trajectory` key that the chosen kind does not read, or
    vehicle parameters that do not suit the vehicle."""
    config_vehicle_params(config)
    table, kind = config["trajectory"], config["trajectory"]["kind"]
    used = TRAJECTORY_KEYS[kind]
    for key, value in table.items():
        if key != "kind" and key not in used and value != defaults["trajectory"][key]:
            raise ConfigError(f"config key 'trajectory.{key}' does not apply to trajectory.kind "
                              f"{kind!r} (its keys: {', '.join(used)})")


def cascade_bounds(build):
    """The divergence bounds of a built cascade: the position (or path) error beyond
    POSITION_BOUND_FACTOR times the trajectory's size, body rates beyond MAX_BODY_RATE."""
    limit = POSITION_BOUND_FACTOR * build.size
    if build.path is None:
        position = Bound("position error", "m", limit,
                         lambda x, p: np.linalg.norm(x[:, RIGID_BODY_STATE["chi"]] - p[:, 0:3],
                                                     axis=1),
                         channels=("state", "trajectory"))
    else:
        position = Bound("position error", "m", limit, lambda e: np.hypot(e[:, 0], e[:, 2]),
                         channels=("path_errors",))
    return position, body_rate_bound()


def cascade_position_errors(series, path=None):
    """Per sample (N, 3): chi - chi_d when tracking; when following `path`, the signed
    distance to the path in the plane, 0 and the height error f_z."""
    chi = series["state"].data[:, RIGID_BODY_STATE["chi"]]
    if path is not None:
        d = path.distances(chi[:, :2])
        return np.column_stack([d, np.zeros(len(d)), series["path_errors"]["f_z"]])
    return position_errors(chi, series["trajectory"].data[:, 0:3])


def _saturated(series, vehicle):
    if "rotor_forces" in series:
        active = np.ones(4, bool)
        if vehicle.motors is not None and vehicle.motors.failed_rotor:
            active[vehicle.motors.failed_rotor - 1] = False
        return at_limit(series["rotor_forces"].data, vehicle.model.lower[0],
                        vehicle.model.upper[0], active)
    return at_limit(series["vehicle_input"].data, vehicle.model.lower, vehicle.model.upper)


def cascade_metrics(series, vehicle, settle_time, path=None):
    """The metrics of the module doc (upside-down ones are added by that scenario), the
    position error norm and Lambda per sample."""
    s, ref = series["state"], series["attitude_reference"]
    err = np.linalg.norm(cascade_position_errors(series, path), axis=1)
    R_d = rotations(ref)
    lam = attitude_errors(rotations(s), R_d)
    tilt = tilt_degrees(R_d)
    late = s.t >= min(settle_time, s.t[-1])
    return {
        "position_rms_error": float(np.sqrt(np.mean(err[late] ** 2))),
        "position_max_error": float(np.max(err[late])),
        "attitude_error_rms": float(np.sqrt(np.mean(lam[late] ** 2))),
        "max_tilt_command_deg": float(np.max(tilt[late])),
        "saturation_fraction": float(np.mean(_saturated(series, vehicle))),
    }, err, lam


def _path_figure(title, path):
    def make(series):
        import matplotlib.pyplot as plt

        s = series["state"]
        if "trajectory" in series:
            px, py = series["trajectory"]["px"], series["trajectory"]["py"]
        else:
            px, py = path.points(600).T
        fig, ax = plt.subplots(figsize=(6.5, 6))
        ax.plot(px, py, "g", lw=2, label="desired")
        ax.plot(s["x"], s["y"], "r", lw=1, label="actual")
        ax.plot(s["x"][0], s["y"][0], "ro")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend()
        ax.set_title(title)
        fig.tight_layout()
        return fig

    return make


def _errors_figure(title, path):
    def draw(ax, series):
        s, ref = series["state"], series["attitude_reference"]
        e = cascade_position_errors(series, path)
        for k, a in enumerate("xyz"):
            ax[0].plot(s.t, e[:, k], label=f"e_{a}")
        ax[0].set_ylabel("position error [m]")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(s.t, attitude_errors(rotations(s), rotations(ref)), "k")
        ax[1].set_ylabel("Lambda(R, R_d)")
        plot_rate_errors(ax[2], s, ref)

    return stacked_figure(3, title, draw)


def _euler_figure(title):
    def draw(ax, series):
        s, ref = series["state"], series["attitude_reference"]
        eul, eul_d = euler_degrees(rotations(s)), euler_degrees(rotations(ref))
        for k, name in enumerate(["phi", "theta", "psi"]):
            ax[k].plot(s.t, eul_d[:, k], "g", lw=2, label=f"{name}_d")
            ax[k].plot(s.t, eul[:, k], "r", lw=1, label=name)
            ax[k].set_ylabel(f"{name} [deg]")
            ax[k].legend(loc="upper right", fontsize=8)

    return stacked_figure(3, title, draw)


def _overview_figure(title, path):
    """Log-scale position error and Lambda, with tilt and speed: a whole flight at a glance."""
    def draw(ax, series):
        s, ref = series["state"], series["attitude_reference"]
        R = rotations(s)
        ax[0].semilogy(s.t, np.linalg.norm(cascade_position_errors(series, path), axis=1)
                       + 1e-9, "k")
        ax[0].set_ylabel("|position error| [m]")
        ax[1].semilogy(s.t, attitude_errors(R, rotations(ref)) + 1e-12, "k")
        ax[1].set_ylabel("Lambda(R, R_d)")
        ax[2].plot(s.t, tilt_degrees(R), "r", label="tilt of b3 [deg]")
        speed = np.sqrt(s["vx"] ** 2 + s["vy"] ** 2 + s["vz"] ** 2)
        ax[2].plot(s.t, 10.0 * speed, "b", label="10 x speed [m/s]")
        ax[2].legend(loc="upper right", fontsize=8)

    return stacked_figure(3, title, draw)


def _trajectory(config):
    """The reference of the config's `trajectory` table (ConfigError for a bad one)."""
    try:
        return trajectory_from_table(config["trajectory"])
    except ValueError as err:
        raise ConfigError(f"config key 'trajectory': {err}") from None


def fly_cascade(name, config, defaults, *, seed, progress, recovery_metrics=False):
    """Build, run and measure one cascade flight: (ScenarioOutput, CascadeBuild)."""
    _check(config, defaults)
    build = build_cascade(config, trajectory=_trajectory(config), label=name)
    series = simulate_config(build.diagram, build.logs, config, initialize=build.initialize,
                             bounds=cascade_bounds(build), seed=seed, label=name,
                             progress=progress, engine=build.engine,
                             engine_note=build.engine_note)
    metrics = _measured(config, build, series, recovery_metrics)
    figures = {"overview": _overview_figure(f"{name}: errors, tilt and speed", build.path),
               "path": _path_figure(f"{name}: path seen from above (in 3-D: path3d.png)",
                                    build.path),
               "errors": _errors_figure(f"{name}: translational and attitude errors",
                                        build.path),
               "attitude": _euler_figure(f"{name}: desired and actual attitude")}
    return ScenarioOutput(diagram=build.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures,
                          engine=build.engine, engine_note=build.engine_note,
                          feasibility=cascade_feasibility(series, metrics)), build


def cascade_feasibility(series, metrics):
    """The vehicle's actuators clip what they are sent: how often one sat at a limit."""
    return limit_feasibility(metrics["saturation_fraction"],
                             "rotors" if "rotor_forces" in series else "actuators")


def _measured(config, build, series, recovery_metrics) -> dict:
    """The metrics of a flight of `build` (a CascadeBuild) logged as `series`."""
    metrics, err, lam = cascade_metrics(series, build.vehicle, config["settle_time"],
                                        build.path)
    metrics.update(estimation_metrics(series, series["state"].t >= config["settle_time"]))
    if recovery_metrics:
        z = series["state"]["z"]
        t = series["state"].t
        metrics["altitude_loss"] = float(max(0.0, np.max(z - z[0])))
        bad = np.nonzero((lam >= 0.01) | (err >= 0.05))[0]
        recovered = bad.size == 0 or bad[-1] < len(t) - 1
        metrics["recovery_time"] = (0.0 if bad.size == 0 else
                                    float(t[bad[-1] + 1]) if recovered else
                                    float(config["duration"]))
        metrics["recovered"] = float(recovered)
        metrics["min_rotor_force"] = float(series["rotor_forces"].data.min()) \
            if "rotor_forces" in series else 0.0
    return metrics


_BATCH_KEYS = ("initial.rotvec", "initial.omega")  # a batch's runs: the start's attitude, rates


def _batched(name, defaults, recovery_metrics):
    """The scenario's runs of one config but `_BATCH_KEYS` as a batch
    (`cvdrake.diagrams.batch.BatchPlan`)."""
    def plan(config):
        from cvdrake.diagrams.batch import BatchPlan, KernelBatch

        _check(config, defaults)
        build = build_cascade(config, trajectory=_trajectory(config), label=name)
        batch = KernelBatch(build.diagram, build.logs)
        return BatchPlan(batch, cascade_bounds(build),
                         lambda run: batch.kernel.initial_state(cascade_start(run,
                                                                              build.heading)),
                         lambda run, series: _measured(run, build, series, recovery_metrics),
                         cascade_feasibility)

    return plan


def _scene(config, series, runs=(("", ""),)):
    """The flights in space: per (label, channel prefix) the vehicle with its R_d; the
    tracking reference as logged (moving), the followed path from the config."""
    kind, failed = vehicle_kind(config["vehicle"])
    bodies, references = [], []
    for label, prefix in runs:
        if f"{prefix}state" not in series:  # a run that stopped before this one
            continue
        bodies.append(rigid_body_body(series, f"{prefix}state", kind, label or config["vehicle"],
                                      reference=f"{prefix}attitude_reference",
                                      failed_rotor=failed))
        if f"{prefix}trajectory" in series:
            references.append(trajectory_curve(series, f"{prefix}trajectory"))
        elif f"{prefix}path_errors" in series:
            path, height, _ = path_from_trajectory(trajectory_from_table(config["trajectory"]))
            references.append(curve_of_path(path, height=height))
    caption = ""
    if len(runs) == 1 and kind == "quadrotor" and config["trajectory"]["kind"] == "circle":
        caption = ("the path (cf. Figures 7.8, 7.11)" if "path_errors" in series else
                   "the trajectory (cf. Figures 7.2b, 7.5)")
    return Scene(bodies, references, caption=caption) if bodies else None


def _compare_scene(config, series):
    return _scene(config, series, (("tracking (7.5)", "tracking_"),
                                   ("path following", "pathfollow_")))


_THESIS = {
    "cascade-tracking-circle": "§7.3.1, Figures 7.2-7.7",
    "cascade-pathfollow-circle": "§7.3.2, Figures 7.8-7.13",
    "cascade-compare-outer-loops": "§7.3.2: the two outer loops of §7.1 and §7.2 compared",
    "cascade-upside-down": "beyond the thesis: chapter 7's cascade from 178 deg",
    "demo": "beyond the thesis: chapter 7's cascade from 178 deg, then §7.3.1 at 3.3 m/s",
    "cascade-tracking-satellite": "beyond the thesis: chapter 7's cascade on the satellite "
                                  "of §2.3.1",
    "cascade-tracking-tailsitter": "beyond the thesis: chapter 7's cascade on the tailsitter "
                                   "of §2.3.4",
    "cascade-reposition-underwater": "beyond the thesis: chapter 7's cascade on the "
                                     "underwater vehicle of §2.3.3",
}


def _register(name, summary, defaults, *, recovery_metrics=False):
    def run(config, *, seed=0, progress=None):
        return fly_cascade(name, config, defaults, seed=seed, progress=progress,
                       recovery_metrics=recovery_metrics)[0]

    register(Scenario(name=name, summary=summary, defaults=defaults, simulate=run,
                      choices=_CHOICES, ranges=_RANGES,
                      metric_limits=CASCADE_LIMITS,
                      dependent_defaults=(body_follows_vehicle, law_follows_choice),
                      check=lambda config: _check(config, defaults),
                      scene=_scene, thesis=_THESIS[name],
                      batched=_batched(name, defaults, recovery_metrics),
                      batch_keys=_BATCH_KEYS))


_UPSIDE_DOWN = {"position": [0.0, 0.0, -1.0], "rotvec": [float(np.radians(178.0)), 0.0, 0.0]}

_register("cascade-tracking-circle",
          "tracking outer loop (7.5) over (6.19) on the unit circle, Table 4.1 noise "
          "(--set trajectory.speed=3.3 for ~48 deg of tilt)",
          cascade_defaults(20.0))

_register("cascade-upside-down",
          "hover target, released at 178 deg about b1: attitude-priority mixing, no "
          "negative rotor force",
          cascade_defaults(10.0, trajectory=trajectory_table("hover"),
                           initial=dict(_UPSIDE_DOWN), settle_time=8.0),
          recovery_metrics=True)

_register("demo",
          "the headline: the quadrotor released upside down (178 deg) recovers, then flies "
          "the unit circle at 3.3 m/s (~48 deg of tilt), Table 4.1 noise throughout",
          cascade_defaults(20.0, trajectory=trajectory_table(speed=3.3, hold_time=6.0),
                           settle_time=12.0,
                           initial={"position": [1.0, 0.0, -1.0],
                                    "rotvec": [float(np.radians(178.0)), 0.0, 0.0]}),
          recovery_metrics=True)

# --- the other vehicles, on references they can physically follow ---------------------------

_register("cascade-tracking-satellite",
          "the satellite with its b3 thruster on the unit circle at 1.2 m/s (full torque "
          "authority: a quadrotor's task without rotor limits)",
          cascade_defaults(20.0, "satellite"))

_register("cascade-tracking-tailsitter",
          "the tailsitter on the unit circle at 1.2 m/s (yaw from differential flap "
          "deflection in the slipstream)",
          cascade_defaults(20.0, "tailsitter"))

_register("cascade-reposition-underwater",
          "the underwater vehicle moves 1.1 m to a hover point at a fixed heading (it has "
          "no yaw torque, so it cannot turn its heading or fly a curve that needs it)",
          cascade_defaults(10.0, "underwater", trajectory=trajectory_table("hover"),
                           settle_time=6.0,
                           initial={"position": [1.0, 0.5, -1.0], "rotvec": [0.0, 0.0, 0.0]},
                           position={**cascade_defaults(0.0)["position"],
                                     "heading_mode": "fixed"}),
          recovery_metrics=True)

# --- path following (§7.2) and the comparison of the two outer loops ------------------------

_pathfollow = cascade_defaults(20.0)
_pathfollow["position"]["type"] = "pathfollow"
_register("cascade-pathfollow-circle",
          "path-following outer loop (§7.2) over (6.19) on the unit circle, Table 4.1 noise "
          "(--set trajectory.speed=3.3; trajectory.kind line or sinusoid for other paths)",
          _pathfollow)


def _compare_defaults():
    d = cascade_defaults(20.0, trajectory=trajectory_table(speed=3.3))
    del d["position"]["type"]  # both, on the same trajectory
    return d


def _compare(config, *, seed=0, progress=None):
    defaults = _COMPARE_DEFAULTS
    outputs = {}
    for kind in ("tracking", "pathfollow"):
        cfg = copy.deepcopy(config)
        cfg["position"]["type"] = kind
        outputs[kind] = fly_cascade(f"cascade-compare-outer-loops ({kind})", cfg, defaults,
                                seed=seed, progress=progress)
    metrics = {}
    for kind, (out, _) in outputs.items():
        metrics.update({f"{kind}_{k}": v for k, v in out.metrics.items()})
    metrics["attitude_error_ratio"] = (metrics["pathfollow_attitude_error_rms"]
                                       / max(metrics["tracking_attitude_error_rms"], 1e-300))
    series = {f"{kind}_{k}": v for kind, (out, _) in outputs.items()
              for k, v in out.series.items()}
    speed = config["trajectory"]["speed"]

    def figure(_series):
        fig, ax = stacked_axes(2, f"Outer loops at {speed:g} m/s: tracking (7.5) "
                                  "against path following (§7.2)")
        for kind, (out, build) in outputs.items():
            s, ref = out.series["state"], out.series["attitude_reference"]
            lam = attitude_errors(rotations(s), rotations(ref))
            e = cascade_position_errors(out.series, build.path)
            ax[0].semilogy(s.t, np.linalg.norm(e, axis=1) + 1e-9, label=kind)
            ax[1].semilogy(s.t, lam + 1e-12, label=kind)
        ax[0].set_ylabel("position / path error [m]")
        ax[1].set_ylabel("Lambda(R, R_d)")
        ax[0].legend()
        fig.tight_layout()
        return fig

    return ScenarioOutput(diagram=outputs["tracking"][0].diagram, series=series,
                          metrics=metrics, sim_time_s=2 * config["duration"],
                          figures={"compare_outer_loops": figure},
                          **engine_of_runs((kind, out.engine, out.engine_note)
                                           for kind, (out, _) in outputs.items()))


_COMPARE_DEFAULTS = _compare_defaults()
register(Scenario(
    name="cascade-compare-outer-loops",
    summary="tracking and path-following outer loops on the same circle at 3.3 m/s, errors "
            "side by side (§7.3.2)",
    defaults=_COMPARE_DEFAULTS,
    simulate=_compare,
    choices={**_CHOICES, "trajectory.kind": ["circle", "line"]},
    ranges=_RANGES,
    dependent_defaults=(body_follows_vehicle, law_follows_choice),
    metric_limits={f"{kind}_{k}": v for kind in ("tracking", "pathfollow")
                   for k, v in CASCADE_LIMITS.items()},
    scene=_compare_scene,
    thesis=_THESIS["cascade-compare-outer-loops"],
))
