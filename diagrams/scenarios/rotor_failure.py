"""A rotor failing in flight (beyond the thesis; `cvdrake.diagrams.fault_recovery`).

* `rotor-failure-in-flight`: the quadrotor follows the sinusoid y = a cos(b x) at the height
  z = `path.height` (z down) at `path.speed` under chapter 7's cascade (§7.2 path following, the
  class-C_R inner loop) on four rotors. At `failure.time` rotor 2 stops (its force 0, its
  motor running down with the motor time constant). `RotorFailureDetector` compares each
  motor's measured speed with a model of it driven by the pwm sent, declares the rotor
  whose residual stays beyond `detector.threshold` for `detector.persistence` samples,
  and `detector.latency` s later `FaultTolerantSwitch` hands the vehicle to the chapter-5
  law (5.11) on the same curve at the same speed: the yaw gives way and the vehicle flies
  on, spinning, on three rotors.

The vehicle is chapter 5's (`fault-tolerant-path`): the project's quadrotor at 1.2 kg with
reversible rotors and 5 ms motors (what the chapter-5 law needs of them), with the drag of
(5.2) that the cascade does not model. Sensors with Table 4.1 noise by default.

Keys: `path` (`amplitude` a [m], `wavenumber` b [1/m], `height` [m], z down; `speed`
[m/s]), `initial.position` [m] (level, at rest), `body` (as chapter 5's:
`cvdrake.diagrams.vehicles.fault_tolerant_body`), `rotors` (the quadrotor's own
numbers as chapter 5's, `cvdrake.diagrams.vehicles.FAULT_TOLERANT_ROTORS`;
`motor_time_constant` [s] > 0: the detector models the motors),
`failure.time` [s], `detector` (`threshold` [rad/s], `persistence` [samples], `latency`
[s]), `noise` (`profile`, `scale`), `recovery_radius` [m], `engine` ("fast", the default,
or "reference"; `cvdrake.diagrams.fault_recovery`).

Metrics: `detection_delay` (s, failure to declaration), `residual_max_before_failure`
(rad/s, the detector's largest residual of any sample before it declared: the margin to a
false alarm), `switch_delay` (s, failure to the chapter-5 law in command),
`max_deviation_after_failure` (m, the largest distance to the path from the failure on),
`altitude_loss_after_failure` (m, the most the vehicle sinks below its height at the
failure, from the failure on: the sag the cascade flew with before it is not counted),
`recovery_time_after_switch` (s, from the switch until the distance stays within
`recovery_radius`, 0 if it never left: the run's note says so),
`path_error_rms_after_recovery` (m, 5 s after the switch to the end),
`speed_error_rms_after_recovery` (m/s, the chapter-5 law's speed along the path against
`path.speed`, same window), `path_error_rms_before_failure` (m, the cascade's, the 2 s before
the failure), `yaw_rate_max_after_failure` (rad/s, |psi'| of the true state from the
failure on), `yaw_rate_final` (the mean psi' over the last second),
`rotor_force_max_after_failure` (N, from the failure on),
`opposite_rotor_force_min_after_recovery` (N, rotor 4's, 5 s after the switch on). The
series gain the channels ``path_distance`` and ``yaw_rate``. A run ends as diverged where
`max_deviation_after_failure` exceeds 0.5 m (the tube), `recovery_time_after_switch` 5 s,
or the vehicle is not back within `recovery_radius` by the end; it stops where the vehicle
gets 2 m from the path, where a law meets its singularity, where the failure is never
detected, where the detector declares a failure before it happens (a false alarm), or where
the switch leaves less than 5 s of the run to measure the recovery.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from cvdrake.controllers.fault_tolerant import (
    FAILED_ROTOR,
    OPPOSITE_FAILED,
    steady_yaw_rate,
)
from cvdrake.paths import Path
from cvdrake.plants import RIGID_BODY_STATE, rigid_body_state
from cvdrake.sensors import NoiseProfile
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.fault_recovery import build_fault_recovery_loop, sinusoid_in_space
from cvdrake.diagrams.monitor import Bound
from cvdrake.diagrams.metrics import (
    limit_feasibility,
    path_distances,
    rotations,
    settling_time,
    yaw_rates,
)
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, curve_of_path, rigid_body_body
from cvdrake.diagrams.vehicles import (
    FAULT_TOLERANT_ROTORS,
    fault_tolerant_body,
    fault_tolerant_quadrotor,
    working_rotor_saturation,
)
from cvdrake.diagrams.simulation import (
    RunDiverged,
    SAMPLED_LOOP_INTEGRATOR,
    SimulationError,
    simulate_config,
)

TUBE = 0.5  # m: the run must stay this close to the path after the failure
RECOVERY_LIMIT = 5.0  # s: ... and be back within recovery_radius this soon after the switch
ABORT_DISTANCE = 2.0  # m: farther than this the vehicle has not recovered; the run stops
_WINDOW = 5.0  # s after the switch: the "after recovery" window starts
_LIMITS = {"max_deviation_after_failure": TUBE, "recovery_time_after_switch": RECOVERY_LIMIT}


def _defaults():
    return {
        "duration": 15.0,
        "log_period": 0.01,
        "path": {"amplitude": 1.0, "wavenumber": 0.5, "height": -3.0, "speed": 0.5},
        "initial": {"position": [0.0, 1.0, -3.0]},
        "rotors": dict(FAULT_TOLERANT_ROTORS),
        "body": fault_tolerant_body(),
        "failure": {"time": 5.0},
        "detector": {"threshold": 30.0, "persistence": 2, "latency": 0.0},
        "noise": {"profile": "table-4.1", "scale": 1.0},
        "recovery_radius": 0.05,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
        "engine": "fast",
    }


_RANGES = {
    "path.wavenumber": (0.0, 10.0),
    "path.speed": (0.0, 5.0),
    "rotors.motor_time_constant": (1e-4, 1.0),
}


_DOMAIN_STEP = 25.0  # m: the paths' domain ends on multiples of it (`_paths`)


def _paths(config):
    """(the planar sinusoid the law follows, the same curve in space at its height), over a
    domain from 5 m behind the start to past twice the distance the run can fly, its ends
    rounded out to multiples of `_DOMAIN_STEP`: the domain is structure of the fast
    engine's kernel (its arc-length table), so runs of other durations and starts nearby
    share one compiled kernel."""
    p = config["path"]
    start = np.asarray(config["initial"]["position"], float)
    low = start[0] - 5.0
    high = start[0] + 2.0 * config["path"]["speed"] * config["duration"] + 5.0
    domain = (_DOMAIN_STEP * np.floor(low / _DOMAIN_STEP),
              _DOMAIN_STEP * np.ceil(high / _DOMAIN_STEP))
    return (Path.sinusoid(p["amplitude"], p["wavenumber"], domain=domain),
            sinusoid_in_space(p["amplitude"], p["wavenumber"], p["height"], domain))


def _scene(config, series):
    return Scene([rigid_body_body(series, "state", "quadrotor", "quadrotor",
                                  failed_rotor=FAILED_ROTOR,
                                  failed_from=config["failure"]["time"])],
                 [curve_of_path(_paths(config)[1])])


def _built(config):
    """(quad, the space path, the built loop, its Logs, the run's bounds) of `config`."""
    t_f, duration = config["failure"]["time"], config["duration"]
    if not 0.0 < t_f <= duration - _WINDOW - 1.0:
        raise ConfigError(f"config key 'failure.time': must lie in (0, duration - "
                          f"{_WINDOW + 1.0:g}] s so that the run shows the recovery, got "
                          f"{t_f:g} with duration {duration:g}")
    quad = fault_tolerant_quadrotor(config)
    p = config["path"]
    path, space = _paths(config)
    loop, logs = build_fault_recovery_loop(
        path, p["height"], config["path"]["speed"], quad, space_path=space,
        noise=NoiseProfile(config["noise"]["profile"], config["noise"]["scale"]),
        failure_time=t_f, detector=dict(config["detector"]), log_period=config["log_period"],
        engine=config["engine"])
    within = space.distance_check(ABORT_DISTANCE)
    bounds = (Bound("distance to the path", "m", ABORT_DISTANCE,
                    lambda x: np.array([within(point)
                                        for point in x[:, RIGID_BODY_STATE["chi"]]])),)
    return quad, space, loop, logs, bounds


def _start(config):
    return rigid_body_state(chi=np.asarray(config["initial"]["position"], float))


def _run(config, *, seed=0, progress=None, name="rotor-failure-in-flight"):
    quad, space, loop, logs, bounds = _built(config)
    x0 = _start(config)
    series = simulate_config(loop.diagram, logs, config,
                             initialize=lambda ctx: loop.set_state(ctx, x0), bounds=bounds,
                             seed=seed, label=name, progress=progress, engine=loop.engine,
                             engine_note=loop.engine_note)
    try:
        return _score(config, name, quad, space, loop, series)
    except SimulationError as err:  # a run that stops says which engine ran
        err.engine, err.engine_note = loop.engine, loop.engine_note
        raise


def _batched(config):
    """The scenario's runs of one config (their seeds) as a batch
    (`cvdrake.diagrams.batch.BatchPlan`); a run's verdict that is not a success is raised
    by its `measure` as `_score` raises it (the start sets the path's domain: no key of
    the start is a batch key)."""
    from cvdrake.diagrams.batch import BatchPlan, KernelBatch

    quad, space, loop, logs, bounds = _built(config)
    batch = KernelBatch(loop.diagram, logs)
    return BatchPlan(batch, bounds, lambda run: batch.kernel.initial_state(_start(run)),
                     lambda run, series: _score(run, "rotor-failure-in-flight", quad, space,
                                                loop, series).metrics,
                     lambda series, metrics: _feasibility(series, quad))


def _score(config, name, quad, space, loop, series) -> ScenarioOutput:
    """Check the run's verdicts (module doc) and score it."""
    t_f = config["failure"]["time"]
    declared = float(series["declared_at"].data[-1, 0])
    switched = float(series["switched_at"].data[-1, 0])
    end = float(series["state"].t[-1])
    if declared < 0.0 or switched < 0.0:
        raise SimulationError(f"rotor {FAILED_ROTOR} failed at t = {t_f:g} s and the detector "
                              "did not report it by the end of the run", time=end,
                              series=series)
    if declared < t_f:
        raise SimulationError(f"false alarm: the detector declared rotor {FAILED_ROTOR} "
                              f"failed at t = {declared:.6g} s, before it failed at {t_f:g} "
                              f"s (its residuals peaked at {_peak(series):.3g} rad/s against "
                              f"the threshold {config['detector']['threshold']:g})",
                              time=declared, series=series)
    if switched + _WINDOW >= end:
        raise SimulationError(f"the chapter-5 law took over at t = {switched:.6g} s, less "
                              f"than {_WINDOW:g} s before the end at {end:g} s: no recovery "
                              "to measure (a longer run or a shorter detector latency)",
                              time=end, series=series)
    from cvdrake.diagrams.timeseries import Series

    state = series["state"]
    distances = path_distances(state.block("x", "y", "z"), space)
    series["path_distance"] = Series(state.t, distances[:, None],
                                     ["distance"])
    series["yaw_rate"] = Series(state.t, yaw_rates(rotations(state),
                                                state.data[:, RIGID_BODY_STATE["Omega"]])
                                [:, None], ["psi_dot"])
    after = state.t >= switched
    distance = series["path_distance"]["distance"][after]
    back = settling_time(state.t[after], distance, config["recovery_radius"])
    never_left = back is not None and not (distance >= config["recovery_radius"]).any()
    if never_left:
        back = switched
    if back is None:
        raise RunDiverged(f"not back within {config['recovery_radius']:g} m of the path by "
                          f"the end of the run (the chapter-5 law in command from t = "
                          f"{switched:.6g} s)", time=end, series=series)
    metrics = _metrics(series, config, declared, switched, back)
    marks = {"failure": t_f, "switch": switched}
    figures = {
        "path": _path_figure(f"{name}: the path, rotor {FAILED_ROTOR} failing at "
                             f"{t_f:g} s", space, marks),
        "deviation": _deviation_figure(f"{name}: distance to the path", marks,
                                       config["recovery_radius"]),
        "rotors": _rotor_figure(f"{name}: rotors around the failure", marks),
        "yaw_rate": _yaw_figure(f"{name}: the spin on three rotors", marks,
                                steady_yaw_rate(quad, quad.body)),
    }
    feasibility = _feasibility(series, quad)
    notes = {"recovery_time_after_switch":
             f"never left the {config['recovery_radius']:g} m tube"} \
        if never_left else {}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=loop.engine,
                          engine_note=loop.engine_note, feasibility=feasibility, notes=notes)


def _feasibility(series, quad):
    """The working rotors' pwm saturates: how often one sat at a limit."""
    return limit_feasibility(working_rotor_saturation(series["pwm"].data, quad),
                             "working rotors")


def _peak(series):
    return float(series["residual_peak"].data[-1, 0])


def _metrics(series, config, declared, switched, back):
    t_f = config["failure"]["time"]
    state = series["state"]
    t = state.t
    d = series["path_distance"]["distance"]
    after = t >= t_f
    window = t >= switched + _WINDOW
    before = (t >= t_f - 2.0) & (t < t_f)
    rate = series["yaw_rate"]["psi_dot"]
    eta2 = series["transformed"]["eta2"]
    forces = series["rotor_forces"].data
    z = state.data[:, 14]  # down
    z_at_failure = z[np.searchsorted(t, t_f, side="right") - 1]  # the last sample up to it
    return {
        "detection_delay": declared - t_f,
        "residual_max_before_failure": _peak(series),
        "switch_delay": switched - t_f,
        "max_deviation_after_failure": float(d[after].max()),
        "altitude_loss_after_failure": float(max(0.0, (z[after] - z_at_failure).max())),
        "recovery_time_after_switch": float(back - switched),
        "path_error_rms_after_recovery": float(np.sqrt(np.mean(d[window] ** 2))),
        "speed_error_rms_after_recovery": float(np.sqrt(np.mean(
            (eta2[window] - config["path"]["speed"]) ** 2))),
        "path_error_rms_before_failure": float(np.sqrt(np.mean(d[before] ** 2)))
        if before.any() else 0.0,
        "yaw_rate_max_after_failure": float(np.abs(rate[after]).max()),
        "yaw_rate_final": float(np.mean(rate[t >= t[-1] - 1.0])),
        "rotor_force_max_after_failure": float(forces[after].max()),
        "opposite_rotor_force_min_after_recovery":
            float(forces[window, OPPOSITE_FAILED - 1].min()),
    }


def _mark(ax, marks):
    ax.axvline(marks["failure"], color="k", ls="--", lw=0.8, label="rotor fails")
    ax.axvline(marks["switch"], color="m", ls=":", lw=1.0, label="chapter-5 law takes over")


def _path_figure(title, space, marks):
    def draw(ax, series):
        state = series["state"]
        pos = state.data[:, RIGID_BODY_STATE["chi"]]
        pts = space.points(800)
        keep = (pts[:, 0] >= pos[:, 0].min() - 0.5) & (pts[:, 0] <= pos[:, 0].max() + 0.5)
        for k, (col, label) in enumerate(((1, "y [m]"), (2, "z [m] (down)"))):
            ax[k].plot(pts[keep, 0], pts[keep, col], "g--", lw=2, label="desired path")
            ax[k].plot(pos[:, 0], pos[:, col], "r", lw=1.2, label="quadrotor")
            ax[k].scatter(pos[0, 0], pos[0, col], color="k", s=30, label="start")
            for key, color in (("failure", "k"), ("switch", "m")):
                j = min(np.searchsorted(state.t, marks[key]), len(state.t) - 1)
                ax[k].scatter(pos[j, 0], pos[j, col], color=color, marker="x", s=60,
                              label=f"{key} at {marks[key]:.3f} s")
            ax[k].set_ylabel(label)
        ax[0].set_title("seen from above", fontsize=9)
        ax[1].set_title("seen from the side (height to scale: 0.1 m at least)", fontsize=9)
        z = pos[:, 2]
        mid, half = 0.5 * (z.min() + z.max()), max(0.05, 0.6 * (z.max() - z.min()))
        ax[1].set_ylim(mid + half, mid - half)  # z down: up is up
        ax[1].set_xlabel("x [m]")
        ax[0].legend(loc="lower left", fontsize=7, ncol=2)

    return stacked_figure(2, title, draw, height_per_axis=2.8)


def _deviation_figure(title, marks, radius):
    def draw(ax, series):
        state = series["state"]
        d = series["path_distance"]["distance"]
        ax[0].semilogy(state.t, np.maximum(d, 1e-7), "r", label="distance to the path")
        ax[0].axhline(TUBE, color="k", lw=0.8, label=f"tube {TUBE:g} m")
        ax[0].axhline(radius, color="g", ls="--", lw=0.8, label=f"recovered: {radius:g} m")
        _mark(ax[0], marks)
        ax[0].set_ylabel("distance [m]")
        ax[0].legend(loc="lower right", fontsize=7)
        z = state.data[:, 14]
        ax[1].plot(state.t, z, "b", label="z (down)")
        _mark(ax[1], marks)
        ax[1].set_ylabel("z [m]")
        ax[1].invert_yaxis()
        ax[1].legend(loc="lower right", fontsize=7)

    return stacked_figure(2, title, draw)


def _rotor_figure(title, marks):
    def draw(ax, series):
        lo, hi = marks["failure"] - 0.2, marks["switch"] + 1.0
        for k, (channel, unit) in enumerate((("rotor_forces", "force [N]"),
                                             ("motor_speeds", "speed [rad/s]"),
                                             ("residuals", "residual [rad/s]"))):
            s = series[channel]
            keep = (s.t >= lo) & (s.t <= hi)
            for i in range(4):
                ax[k].plot(s.t[keep], s.data[keep, i], label=f"rotor {i + 1}")
            _mark(ax[k], marks)
            ax[k].set_ylabel(unit)
        ax[0].legend(loc="upper right", fontsize=7, ncol=3)

    return stacked_figure(3, title, draw)


def _yaw_figure(title, marks, predicted):
    def draw(ax, series):
        t = series["state"].t
        ax[0].plot(t, series["yaw_rate"]["psi_dot"], "r", label="yaw rate psi'")
        ax[0].axhline(predicted, color="k", ls=":", label=f"d m g / k_r = {predicted:.3g}")
        _mark(ax[0], marks)
        ax[0].set_ylabel("psi' [rad/s]")
        ax[0].legend(loc="lower right", fontsize=8)

    return stacked_figure(1, title, draw)


register(Scenario(
    name="rotor-failure-in-flight",
    summary="beyond the thesis: a rotor fails while the cascade flies a path; a detector "
            "notices it from the motor speeds and the chapter-5 law flies on, on three rotors",
    defaults=_defaults(), simulate=_run, ranges=_RANGES,
    metric_limits=_LIMITS, scene=_scene, batched=_batched,
    # the limits judge the recovery: the failure plus the recovery_time_after_switch limit
    settling_horizon=lambda config: (config["failure"]["time"]
                                     + _LIMITS["recovery_time_after_switch"]),
    thesis="beyond the thesis: chapter 7's cascade handing over to chapter 5's law"))
