"""Running a named scenario: `run(name, overrides) -> RunResult`, and its files.

Before anything runs, `run` refuses (ConfigError) a bad config (see
`cvdrake.diagrams.config`) and every combination that leaves too few (or too many)
samples: `duration` must lie in (0, 1e6] s, `log_period` in [duration / 1e7,
duration / 10] (from `MIN_SAMPLES` to `MAX_SAMPLES` samples per channel), `settle_time` in
[0, duration - 10 log_period] (the metrics after it see at least `MIN_SAMPLES` samples;
a default `settle_time` that a shorter `duration` leaves no room for moves to that end, so
`--duration` alone makes a short run, "unsettled" if it misses a limit);
the seed must lie in [0, `RUN_SEED_MAX`] and the wall-clock budget `max_wall` in
(0, 1e6] s.

A run ends with a status (`STATUSES`): "ok"; "unsettled" (it finished, but a metric misses
its `Scenario.metric_limits` in a run shorter than the scenario's settling horizon: too
short to judge); "stopped" (the run monitor or a system stopped it: a non-finite state or
signal, a singularity, a step collapse, the wall-clock budget, or a metric that came out
non-finite); "diverged" (a scenario `Bound` was exceeded during the run, or a finished run
at least as long as the settling horizon misses a metric limit). "ok" and "unsettled"
return (the latter with its `reason`); otherwise `run` raises `SimulationError`
(`RunDiverged` for "diverged") whose `result` is the `RunResult` of what ran, after
writing its files, so that no caller takes it for a success.

Output directory layout (written through `cvdrake.diagrams.results`: locked while a run
writes, every file atomic; the previous result's `summary.json` and the files it lists
are removed first and the new `summary.json` is written last, so a directory with a summary
holds one complete result):

    summary.json   scenario, status, reason, stop_time, seed, config, metrics, sim_time_s,
                   wall_time_s, realtime_factor (the whole run), simulation_wall_time_s and
                   simulation_realtime_factor (the simulators alone), engine ("fast" or
                   "reference") and engine_note (why not the one asked for), versions,
                   files, replay (frames, fps, bytes of replay.html; null without one;
                   {"error": ...} if drawing it failed)
    log.npz        time series (see `cvdrake.diagrams.timeseries`); for a stopped or
                   diverged run, the samples up to the stop
    replay.html    the 3-D replay of the run (`cvdrake.diagrams.replay`; also for a stopped or
                   diverged run, up to its stop), unless the config says `replay = false`;
                   `cvdrake replay DIR` (`replay_run`) writes it again from log.npz
    *.png          the scenario's figures (finished runs only), with `path3d.png` for a
                   scenario that tracks or follows a reference in space
    *.txt          the scenario's tables (e.g. the per-run table of `car-six-runs`)
    diagram.dot / .png / .svg   its logical block diagram (`cvdrake.diagrams.picture`; the
                   .svg with Graphviz), diagram.drake.dot Drake's system tree (finished runs)

A stopped or diverged-during-the-run result has no metrics (`metrics` is empty); a run that
finished but exceeds a metric limit keeps its metrics, with status "diverged" or
"unsettled".
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from importlib import metadata

import numpy as np

from cvdrake.diagrams.config import ConfigError, brief, first_line
from cvdrake.diagrams.monitor import DEFAULT_WALL_BUDGET_S, check_wall_budget, wall_budget
from cvdrake.diagrams.results import (
    ENVIRONMENT_ERRNOS,
    atomic_write,
    output_directory,
    remove_listed_files,
    save_figure,
    write_json,
    write_text,
)
from cvdrake.diagrams.scenarios import get_scenario
from cvdrake.diagrams.simulation import (
    MAX_DURATION_S,
    SEED_MAX,
    RunDiverged,
    SimulationError,
    simulation_clock,
)
from cvdrake.diagrams.timeseries import finite_part, load_log, save_log

__all__ = ["RunResult", "run", "replay_run", "run_scene", "resolved_config", "judged",
           "check_run_settings", "check_run_seed", "versions", "MIN_SAMPLES", "MAX_SAMPLES",
           "RUN_SEED_MAX", "SEED_SPAN", "STATUSES"]

STATUSES = {
    "ok": (0, "finished inside every bound, every metric within its limit"),
    "unsettled": (0, "finished inside every bound, but a metric misses its limit in a run "
                     "shorter than the scenario's settling horizon: too short to judge "
                     "(one warning line)"),
    "diverged": (1, "a scenario bound crossed during the run (also where a blow-up or a "
                    "failing integrator left the state), or a metric beyond its limit after "
                    "a run at least as long as the settling horizon"),
    "stopped": (1, "a non-finite state or signal, a system's singularity, an EKF "
                   "divergence, a stalled integrator or the wall-clock budget ended the run"),
}
"""Status of a run -> (the command's exit status, when a run gets it)."""

MIN_SAMPLES = 10
MAX_SAMPLES = 10**7
SEED_SPAN = 1024
"""Seeds a scenario may use from its seed on: one of several runs seeds run k with seed + k."""
RUN_SEED_MAX = SEED_MAX + 1 - SEED_SPAN


@dataclass
class RunResult:
    """A run: everything `summary.json` holds, the series, and the files written.
    `status` is one of `STATUSES`; `reason` (one line) and `stop_time` (simulated s,
    None if the run reached its end) say why a run is not "ok". `feasible` (None where the
    scenario has no actuator limits) says whether its actuators can do what the law asked,
    `feasibility` the one line why (`cvdrake.diagrams.metrics.Feasibility`); `notes`
    (metric -> a few words) what a metric's value means in this run."""

    scenario: str
    seed: int
    config: dict
    metrics: dict
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float | None
    versions: dict
    status: str = "ok"
    reason: str | None = None
    stop_time: float | None = None
    engine: str | None = None
    engine_note: str | None = None
    simulation_wall_time_s: float | None = None
    feasible: bool | None = None
    feasibility: str | None = None
    notes: dict = field(default_factory=dict)
    series: dict = field(repr=False, default_factory=dict)
    tables: dict = field(default_factory=dict)
    out_dir: str | None = None
    files: list = field(default_factory=list)
    replay: dict | None = None

    @property
    def simulation_realtime_factor(self) -> float | None:
        """Simulated time over the wall time of the simulation alone (no building,
        kernel loading or scoring)."""
        wall = self.simulation_wall_time_s
        return self.sim_time_s / wall if wall else None

    def summary(self) -> dict:
        """The content of `summary.json`."""
        return {
            "scenario": self.scenario,
            "status": self.status,
            "reason": self.reason,
            "stop_time": self.stop_time,
            "seed": self.seed,
            "config": self.config,
            "metrics": self.metrics,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.realtime_factor,
            "simulation_wall_time_s": self.simulation_wall_time_s,
            "simulation_realtime_factor": self.simulation_realtime_factor,
            "engine": self.engine,
            "engine_note": self.engine_note,
            "feasible": self.feasible,
            "feasibility": self.feasibility,
            "notes": self.notes,
            "versions": self.versions,
            "files": self.files,
            "replay": self.replay,
        }


def versions() -> dict:
    """Versions of Python and of the packages a result depends on (read once per
    process: installed packages do not change under a running one)."""
    if not _VERSIONS:
        _VERSIONS["python"] = platform.python_version()
        for pkg in ("cvdrake", "drake", "numpy", "matplotlib"):
            try:
                _VERSIONS[pkg] = metadata.version(pkg)
            except metadata.PackageNotFoundError:
                _VERSIONS[pkg] = "not installed"
    return dict(_VERSIONS)


_VERSIONS = {}


def _check_seconds(what: str, value, low_open: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (low_open < value <= high):
        raise ConfigError(f"{what} must be a number of seconds in ({low_open:g}, {high:g}], "
                          f"got {brief(value)}")
    return float(value)


def check_run_settings(config: dict):
    """ConfigError unless `duration`, `log_period` and `settle_time` of a resolved config
    leave at least MIN_SAMPLES samples (see the module doc)."""
    duration = _check_seconds("config key 'duration'", config["duration"], 0.0, MAX_DURATION_S)
    period = config.get("log_period")
    if period is not None:
        least, most = duration / MAX_SAMPLES, duration / MIN_SAMPLES
        if isinstance(period, bool) or not isinstance(period, (int, float)) or \
                not (least * (1 - 1e-9) <= period <= most * (1 + 1e-9)):
            raise ConfigError(f"config key 'log_period': must be in [duration / "
                              f"{MAX_SAMPLES:.0e}, duration / {MIN_SAMPLES}] = [{least:g}, "
                              f"{most:g}] s for {MIN_SAMPLES} to {MAX_SAMPLES:.0e} samples, "
                              f"got {brief(period)}")
    settle = config.get("settle_time")
    if settle is not None:
        most = _latest_settle_time(config)
        if isinstance(settle, bool) or not isinstance(settle, (int, float)) or \
                not (0 <= settle <= most + 1e-9 * duration):
            raise ConfigError(f"config key 'settle_time': must be in [0, {max(most, 0.0):g}] s "
                              f"so that the metrics after it see at least {MIN_SAMPLES} "
                              f"samples of the {duration:g} s run, got {brief(settle)}")


def check_run_seed(seed) -> int:
    """`seed` as an int if it lies in [0, RUN_SEED_MAX], else ConfigError."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or \
            not 0 <= seed <= RUN_SEED_MAX:
        raise ConfigError(f"seed must be an integer in [0, {RUN_SEED_MAX}] (Drake's random "
                          f"generator takes 32-bit seeds and a scenario of several runs seeds "
                          f"run k with seed + k), got {brief(seed)}")
    return int(seed)


def resolved_config(name: str, overrides: dict | None = None,
                    duration: float | None = None) -> dict:
    """The scenario's defaults with `overrides` (nested or dotted keys) and `duration`,
    validated (ConfigError)."""
    scenario = get_scenario(name)
    overrides = dict(overrides or {})
    if duration is not None:
        overrides["duration"] = _check_seconds("duration", duration, 0.0, MAX_DURATION_S)
    config = scenario.resolve(overrides)
    if "settle_time" in config and "settle_time" not in overrides:
        check_run_settings({**config, "settle_time": None})  # duration and log period first
        config["settle_time"] = min(config["settle_time"], _latest_settle_time(config))
    check_run_settings(config)
    return config


def _latest_settle_time(config: dict) -> float:
    """The latest `settle_time` [s] that leaves MIN_SAMPLES log samples after it (not
    below 0: `check_run_settings` refuses the config then)."""
    duration = float(config["duration"])
    period = config.get("log_period") or duration / MIN_SAMPLES / 10
    return max(0.0, duration - MIN_SAMPLES * period)


def run(name: str, overrides: dict | None = None, *, seed: int = 0,
        duration: float | None = None, out: str | None = None, plots: bool = True,
        progress: bool | None = None, max_wall: float = DEFAULT_WALL_BUDGET_S) -> RunResult:
    """Run scenario `name` with config `overrides` and return its result; with `out`, also
    write the files listed in the module doc into that directory (locked meanwhile).

    Refuses bad input with ConfigError before running; stops the run after `max_wall`
    seconds of wall time. A run whose status is not "ok" raises `SimulationError`
    (status "stopped") or `RunDiverged` (status "diverged") with `err.result`, the
    `RunResult` of what ran (its files written with `out`)."""
    scenario = get_scenario(name)
    seed = check_run_seed(seed)
    max_wall = check_wall_budget(max_wall)
    config = resolved_config(name, overrides, duration)
    with contextlib.ExitStack() as stack:
        if out is not None:
            stack.enter_context(output_directory(out))
        start = time.perf_counter()
        try:
            # numpy's floating-point warnings are not needed: every non-finite state,
            # signal and metric is refused by the monitor or below
            with wall_budget(max_wall), np.errstate(divide="ignore", invalid="ignore",
                                                    over="ignore"), simulation_clock() as clock:
                output = _after_start(clock, scenario.simulate, config, seed=seed,
                                      progress=progress)
        except SimulationError as err:
            wall = time.perf_counter() - start
            series = err.series or {}
            stop = err.time if err.time is not None else _last_time(series)
            result = _result(name, seed, config, {}, stop, wall, series, out,
                             status=err.status, reason=err.reason, stop_time=err.time,
                             simulation_wall_time_s=clock.seconds, engine=err.engine,
                             engine_note=err.engine_note)
            if out is not None:
                _write(result, None, out, plots)
            err.result = result
            raise
        wall = time.perf_counter() - start
        metrics, status, reason = judged(scenario, config, output.metrics)
        result = _result(name, seed, config, metrics,
                         float(output.sim_time_s), wall, output.series, out,
                         tables=dict(output.tables), engine=output.engine,
                         engine_note=output.engine_note, **_feasibility(output),
                         notes={k: str(v) for k, v in output.notes.items() if k in metrics},
                         simulation_wall_time_s=clock.seconds, status=status, reason=reason)
        error = None
        if status == "stopped":
            error = SimulationError(reason, series=output.series)
        elif status == "diverged":
            error = RunDiverged(reason, series=output.series)
        stopped = status == "stopped"
        if out is not None:
            _write(result, None if stopped else output, out, plots)
    if error is not None:
        error.result = result
        raise error
    return result


def _after_start(clock, simulate, config, **kwargs):
    """`simulate(config, **kwargs)`, where a ValueError, ArithmeticError or RuntimeError
    raised once a simulation has started (`clock.started`) is the run's failure: a
    `SimulationError` (status "stopped") with its cause, never bad input. Before that,
    errors pass unchanged: the input checks of building a loop."""
    try:
        return simulate(config, **kwargs)
    except (SimulationError, ConfigError):
        raise
    except (ValueError, ArithmeticError, RuntimeError) as err:
        if not clock.started:
            raise
        raise SimulationError(f"{type(err).__name__} after the run started: "
                              f"{first_line(err)}") from err


def _last_time(series: dict) -> float:
    ends = [float(s.t[-1]) for s in series.values() if len(s.t)]
    return max(ends) if ends else 0.0


def _feasibility(output) -> dict:
    """RunResult's `feasible` and `feasibility` from a ScenarioOutput's `feasibility`."""
    found = output.feasibility
    return {} if found is None else {"feasible": bool(found.feasible),
                                     "feasibility": found.reason}


def _result(name, seed, config, metrics, sim_time, wall, series, out, **extra) -> RunResult:
    return RunResult(
        scenario=name,
        seed=seed,
        config=config,
        metrics=metrics,
        sim_time_s=float(sim_time),
        wall_time_s=wall,
        realtime_factor=float(sim_time) / wall if wall > 0 else None,
        versions=versions(),
        series=series,
        out_dir=out,
        **extra,
    )


def judged(scenario, config: dict, raw: dict) -> tuple[dict, str, str | None]:
    """(metrics as floats, status, reason or None) of a finished run of `scenario` with the
    resolved `config` whose scenario measured `raw` (module doc: "stopped" on a metric that
    is not a finite number, with no metrics; "unsettled" or "diverged" on one beyond its
    limit)."""
    metrics, stopped = _finite_metrics(raw)
    if stopped:
        return {}, "stopped", stopped
    exceeded = _exceeded(metrics, scenario.metric_limits)
    duration, horizon = float(config["duration"]), scenario.horizon(config)
    if exceeded and duration < horizon:
        return metrics, "unsettled", (f"{exceeded} after {duration:g} s, shorter than the "
                                      f"{horizon:g} s the scenario needs to settle")
    if exceeded:
        return metrics, "diverged", exceeded
    return metrics, "ok", None


def _finite_metrics(raw: dict) -> tuple[dict, str | None]:
    """(metrics as floats, None) or (partial metrics, the one-line reason of a bad one)."""
    metrics = {}
    for key, value in raw.items():
        try:
            value = float(value)
        except (TypeError, ValueError):
            return metrics, f"metric '{key}' is not a number ({brief(value)})"
        if not math.isfinite(value):
            return metrics, f"metric '{key}' came out {value}"
        metrics[key] = value
    return metrics, None


def _exceeded(metrics: dict, limits: dict) -> str | None:
    """The one-line reason of the first metric above its limit (None if none is)."""
    over = [(k, metrics[k], limits[k]) for k in limits if k in metrics and metrics[k] > limits[k]]
    if not over:
        return None
    key, value, limit = over[0]
    more = f" (and {len(over) - 1} more: {', '.join(k for k, _, _ in over[1:])})" \
        if len(over) > 1 else ""
    return f"{key} = {value:.4g} exceeds its limit {limit:g}{more}"


def run_scene(name: str, config: dict, series: dict):
    """The Scene of a run of scenario `name` (its `scene` function over the config and the
    series up to their first non-finite sample, titled with the name), or None if the
    scenario has none or nothing finite was logged."""
    scenario = get_scenario(name)
    series = finite_part(series)  # a stopped run replays up to its last finite sample
    if scenario.scene is None or not series or not any(len(s.t) for s in series.values()):
        return None
    scene = scenario.scene(config, series)
    if scene is not None:
        scene.title = name
    return scene


def _status_line(status: str, reason: str | None, stop_time: float | None) -> str:
    if status == "ok":
        return "status: ok"
    at = f" at t = {stop_time:.4g} s" if stop_time is not None else ""
    return f"status: {status}{at}: {reason}"


def _write_replay(scene, out: str, note: str) -> dict:
    from cvdrake.diagrams.replay import write_replay

    info = write_replay(scene, os.path.join(out, "replay.html"), note=note)
    return {"frames": info.frames, "fps": info.fps, "bytes": info.bytes}


def _write(result: RunResult, output, out: str, plots: bool):
    """Write the result's files into the locked directory `out` (see the module doc);
    `output` (the ScenarioOutput) is None for a run that stopped. A failure to write is
    never bad input: an OSError passes as it is (a full disk says so), anything else
    becomes a RuntimeError naming the writing."""
    try:
        _write_files(result, output, out, plots)
    except (OSError, KeyboardInterrupt):
        raise
    except Exception as err:
        raise RuntimeError(f"writing the results into '{brief(out)}' failed: "
                           f"{type(err).__name__}: {first_line(err)}") from err


def _write_files(result: RunResult, output, out: str, plots: bool):
    remove_listed_files(out, "summary.json")
    files = []
    if result.series:
        atomic_write(os.path.join(out, "log.npz"), lambda tmp: save_log(tmp, result.series))
        files.append("log.npz")
    for stem, text in result.tables.items():
        write_text(os.path.join(out, stem + ".txt"), text)
        files.append(stem + ".txt")
    try:
        scene = run_scene(result.scenario, result.config, result.series)
        if scene is not None and result.config.get("replay", True):
            result.replay = _write_replay(scene, out, _status_line(
                result.status, result.reason, result.stop_time))
            files.append("replay.html")
    except Exception as err:  # a replay that fails costs the replay, never the result
        if isinstance(err, OSError) and err.errno in ENVIRONMENT_ERRNOS:
            raise  # a full disk costs the result too: it is reported, not swallowed
        scene = None
        result.replay = {"error": f"{type(err).__name__}: {brief(str(err))}"}
    if plots and output is not None:
        for stem, make_figure in output.figures.items():
            save_figure(make_figure(result.series), os.path.join(out, stem + ".png"))
            files.append(stem + ".png")
        if scene is not None and scene.references:
            from cvdrake.diagrams.scene import path3d_figure

            save_figure(path3d_figure(scene), os.path.join(out, "path3d.png"))
            files.append("path3d.png")
        from cvdrake.diagrams.picture import write_diagram_pictures

        written = write_diagram_pictures(output.diagram, os.path.join(out, "diagram"),
                                         title=f"{result.scenario} diagram")
        files.extend(os.path.basename(path) for path in written)
    result.files = files
    write_json(os.path.join(out, "summary.json"), result.summary())


def replay_run(out: str) -> dict:
    """Write `out/replay.html` again from the run's `summary.json` and `log.npz` (the
    scenario's scene over the logged series) and list it in the summary; returns the
    summary's `replay` entry (frames, fps, bytes). ConfigError for a directory that holds
    no complete run result."""
    shown = brief(str(out))
    summary_path, log_path = os.path.join(out, "summary.json"), os.path.join(out, "log.npz")
    if not os.path.isfile(summary_path):
        raise ConfigError(f"'{shown}' holds no run result (no summary.json)")
    with output_directory(out):
        try:
            with open(summary_path) as fh:
                summary = json.load(fh)
            name, config = summary["scenario"], summary["config"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ConfigError(f"'{shown}/summary.json' is not a run summary: {err}") from None
        if "log.npz" not in summary.get("files", []) or not os.path.isfile(log_path):
            raise ConfigError(f"'{shown}' holds no log.npz: the run logged nothing to replay")
        scene = run_scene(name, config, load_log(log_path))
        if scene is None:
            raise ConfigError(f"scenario '{name}' draws no scene to replay")
        summary["replay"] = _write_replay(scene, out, _status_line(
            summary.get("status", "ok"), summary.get("reason"), summary.get("stop_time")))
        if "replay.html" not in summary["files"]:
            summary["files"].append("replay.html")
        write_json(summary_path, summary)
    return summary["replay"]
