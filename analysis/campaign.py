"""Campaigns: many runs of one scenario, sampled or swept, on dask.distributed.

A `Campaign` is a scenario, fixed config overrides (`base`), what varies and how many runs:

* `vary`: dotted config key -> a distribution table,
  `{distribution = "uniform", low, high}`, `"normal"` (`mean`, `std`), `"log-uniform"`
  (`low`, `high` > 0), `"choice"` (`values`), `"rotation"` (a Haar-uniform rotation as a
  rotation vector [rad]; `max_angle` keeps those within that angle), `"direction"` (a
  uniform unit vector; `length` [default 1]), `"ball"` (uniform in the 3-ball of
  `radius`); or `{scale = "uniform" | "normal" | "log-uniform", ...}`: the key's default
  (number or list) times a factor drawn per entry (e.g. an inertia's diagonal per axis);
* `grid`: dotted key -> list of values, swept as a Cartesian product (first key slowest);
  with a grid, run k is grid point k mod G, and `runs` defaults to G;
* `runs`, `seed` (the campaign's), `duration` [s] (default the scenario's).

Run k's noise seed and sample are a pure function of (campaign seed, k) (NumPy's
SeedSequence), so a campaign gives the same table whatever the number of workers, their
order, or how often it was resumed.

`run_campaign(campaign, out=DIR, workers=K, scheduler=ADDR, resume=...)` runs it on a
LocalCluster of K single-threaded worker processes (default one per core) or on the
scheduler at ADDR, in tasks of runs (`batch` runs each; default about four per worker, at
most 50, or 1000 where the scenario runs its runs as batches: `Scenario.batched`, the runs
of one config in a task then one `cvdrake.diagrams.batch` batch); a worker that dies has
its task run elsewhere, a run that fails is a row with its status and reason:
"unsettled", "stopped" or "diverged" (the run's own), "refused" (the scenario refused the
sampled values, e.g. an inertia that is not physical), "error" (anything else a run
raised). Files (atomic, `summary.json` last):

    runs.csv       one row per run: index, seed, every varied value (a list as key[i]),
                   status, reason, `feasible` where the scenario says it (whether its
                   actuators could do what the law asked), every metric (the same
                   campaign gives the same file, whatever ran it)
    timings.csv    index, wall_time_s of each run
    campaign.json  the campaign (but its size), for --resume
    summary.json   the campaign, per metric count / mean / std / min / quantiles / max
                   over the finished runs, success fraction, the runs feasible and not
                   (`feasible`: yes, no; None where no run says), throughput, versions
    *.png          histograms of each metric, each metric against each varied value, and
                   for a rotation key the outcome against the rotation angle

`--resume` (resume=True) reads `runs.csv` and runs only what it lacks (`campaign.json`
says which campaign a directory holds: a resume of another one is refused); the tables
are rewritten as tasks finish (after the first, then at most every 2 s, and at the end),
so a killed client loses at most the tasks in flight and those of its last 2 s.
A new campaign into a directory removes the previous one's files first.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Campaign", "CampaignResult", "campaign_from_table", "sample_run",
           "check_values", "run_campaign", "read_table", "map_tasks", "DISTRIBUTIONS",
           "PILOT_RUNS", "DAY_S", "WorstRuns"]

DISTRIBUTIONS = ("uniform", "normal", "log-uniform", "choice", "rotation", "direction",
                 "ball")
SCALES = ("uniform", "normal", "log-uniform")
_COLUMNS = ("index", "seed", "status", "reason")
_RUN_WALL_S = 600.0  # one run's wall budget inside a campaign


def _error(message):
    from cvdrake.diagrams.config import ConfigError

    return ConfigError(message)


@dataclass(frozen=True)
class Campaign:
    """What a campaign runs (module doc). `base`, `vary`, `grid` use dotted config keys."""

    name: str
    scenario: str
    runs: int | None = None
    seed: int = 0
    duration: float | None = None
    base: dict = field(default_factory=dict)
    vary: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    summary: str = ""

    @property
    def grid_size(self) -> int:
        return int(np.prod([len(v) for v in self.grid.values()])) if self.grid else 1

    @property
    def size(self) -> int:
        """The number of runs."""
        return int(self.runs) if self.runs is not None else self.grid_size

    def as_table(self) -> dict:
        """The campaign as a plain table (TOML/JSON), `campaign_from_table`'s inverse."""
        table = {"name": self.name, "scenario": self.scenario, "runs": self.size,
                 "seed": self.seed, "base": dict(self.base), "vary": dict(self.vary),
                 "grid": dict(self.grid), "summary": self.summary}
        if self.duration is not None:
            table["duration"] = self.duration
        return table


def campaign_from_table(table: dict, *, name: str | None = None) -> Campaign:
    """A Campaign from a table (a TOML file's content); ConfigError (one line) for an
    unknown field, a bad distribution, a bad count or seed."""
    known = {"name", "scenario", "runs", "seed", "duration", "base", "vary", "grid",
             "summary"}
    extra = sorted(set(table) - known)
    if extra:
        raise _error(f"campaign: unknown field {', '.join(extra)} (fields: "
                     f"{', '.join(sorted(known))})")
    if "scenario" not in table:
        raise _error("campaign: needs a 'scenario'")
    for field_name in ("base", "vary", "grid"):
        if not isinstance(table.get(field_name, {}), dict):
            raise _error(f"campaign: '{field_name}' must be a table (key = value), got "
                         f"{type(table[field_name]).__name__}")
    for field_name in ("name", "scenario", "summary"):
        if field_name in table and not isinstance(table[field_name], str):
            raise _error(f"campaign: '{field_name}' must be a string, got "
                         f"{table[field_name]!r}")
    from cvdrake.diagrams.runner import check_run_seed
    from cvdrake.diagrams.scenarios import get_scenario

    get_scenario(table["scenario"])
    seed = check_run_seed(table.get("seed", 0))
    runs = table.get("runs")
    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int)
                             or not 1 <= runs <= 10**7):
        raise _error(f"campaign: runs must be a whole number in [1, 1e7], got {runs!r}")
    duration = table.get("duration")
    if duration is not None and (isinstance(duration, bool) or
                                 not isinstance(duration, (int, float))):
        raise _error(f"campaign: duration must be a number of seconds, got {duration!r}")
    grid = {}
    for key, values in dict(table.get("grid", {})).items():
        if not isinstance(values, list) or not values:
            raise _error(f"campaign: grid '{key}' must be a non-empty list of values")
        grid[key] = list(values)
    vary = {}
    for key, spec in dict(table.get("vary", {})).items():
        _check_distribution(key, spec)
        vary[key] = dict(spec)
    overlap = sorted(set(grid) & set(vary) | set(grid) & set(table.get("base", {}))
                     | set(vary) & set(table.get("base", {})))
    if overlap:
        raise _error(f"campaign: key {', '.join(overlap)} is given twice (base, vary, grid)")
    return Campaign(name=name or table.get("name", "campaign"), scenario=table["scenario"],
                    runs=runs, seed=seed, duration=None if duration is None else
                    float(duration), base=dict(table.get("base", {})), vary=vary, grid=grid,
                    summary=str(table.get("summary", "")))


def _check_distribution(key, spec):
    if not isinstance(spec, dict):
        raise _error(f"campaign: vary '{key}' must be a table with 'distribution' or "
                     "'scale'")
    kind = spec.get("distribution", spec.get("scale"))
    if ("distribution" in spec) == ("scale" in spec):
        raise _error(f"campaign: vary '{key}' needs one of 'distribution' or 'scale'")
    allowed = DISTRIBUTIONS if "distribution" in spec else SCALES
    if kind not in allowed:
        raise _error(f"campaign: vary '{key}': unknown {'distribution' if 'distribution' in spec else 'scale'} "
                     f"{kind!r}; known: {', '.join(allowed)}")
    need = {"uniform": ("low", "high"), "log-uniform": ("low", "high"),
            "normal": ("mean", "std"), "choice": ("values",), "rotation": (),
            "direction": (), "ball": ("radius",)}[kind]
    optional = {"rotation": ("max_angle",), "direction": ("length",)}.get(kind, ())
    missing = [n for n in need if n not in spec]
    if missing:
        raise _error(f"campaign: vary '{key}' ({kind}) needs {', '.join(missing)}")
    unknown = sorted(set(spec) - set(need) - set(optional) - {"distribution", "scale"})
    if unknown:
        raise _error(f"campaign: vary '{key}' ({kind}): unknown field {', '.join(unknown)} "
                     f"(fields: {', '.join(need + optional)})")
    numbers = [n for n in ("low", "high", "mean", "std", "radius", "max_angle", "length")
               if n in spec]
    for n in numbers:
        value = spec[n]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise _error(f"campaign: vary '{key}': {n} must be a finite number, got {value!r}")
    if kind in ("uniform", "log-uniform") and not spec["low"] <= spec["high"]:
        raise _error(f"campaign: vary '{key}': need low <= high")
    if kind == "log-uniform" and not spec["low"] > 0:
        raise _error(f"campaign: vary '{key}': log-uniform needs low > 0")
    if kind == "choice" and (not isinstance(spec["values"], list) or not spec["values"]):
        raise _error(f"campaign: vary '{key}': values must be a non-empty list")
    if spec.get("std", 0.0) < 0 or spec.get("radius", 0.0) < 0:
        raise _error(f"campaign: vary '{key}': std and radius must be >= 0")
    if "max_angle" in spec and not 0.0 < spec["max_angle"] <= math.pi:
        raise _error(f"campaign: vary '{key}': max_angle must lie in (0, pi] rad, got "
                     f"{spec['max_angle']!r}")


_NORMAL_REACH = 6.0  # a normal's support, checked as mean +- 6 std (2e-9 of its mass beyond)


def _extremes(spec, default):
    """(value, where) pairs at the edges of the support of the distribution table `spec`
    (`default`: the key's base value, for a scale): what `check_values` sends through the
    scenario's checks. A normal reaches mean +- 6 std; a vector or matrix scale every
    combination of its per-axis extremes."""
    import itertools

    def edges(s):
        if "low" in s:
            return [(s["low"], "low"), (s["high"], "high")]
        reach = _NORMAL_REACH * s["std"]
        return [(s["mean"] - reach, "mean - 6 std"), (s["mean"] + reach, "mean + 6 std")]

    if "scale" in spec:
        value = np.asarray(default, float)
        matrix = value.shape == (3, 3)
        out = []
        axes = 3 if matrix or value.shape == (3,) else 1
        for combo in itertools.product(edges(spec), repeat=axes):
            factor = np.array([f for f, _ in combo])
            where = "factor " + ", ".join(w for _, w in combo)
            if matrix and np.any(factor <= 0):
                out.append((factor.tolist(), where + " (a matrix needs factors > 0)"))
                continue
            if matrix:
                S = np.diag(np.sqrt(factor))
                out.append(((S @ value @ S).tolist(), where))
            else:
                out.append(((value * (factor if axes == 3 else factor[0])).tolist(), where))
        return out
    kind = spec["distribution"]
    if kind in ("uniform", "log-uniform", "normal"):
        return [(float(v), w) for v, w in edges(spec)]
    if kind == "choice":
        return [(v, f"values[{i}]") for i, v in enumerate(spec["values"])]
    reach = {"direction": float(spec.get("length", 1.0)), "ball": float(spec.get("radius", 0)),
             "rotation": float(spec.get("max_angle", math.pi))}[kind]
    return [((sign * reach * np.eye(3)[i]).tolist(), f"{'+-'[sign < 0]}{reach:g} along axis "
             f"{i}") for i in range(3) for sign in (1.0, -1.0)]


def check_values(campaign: Campaign, defaults: dict):
    """Before any run: every grid value and the edges of every distribution's support
    (`_extremes`) pass the scenario's own checks of range, type and shape, each with the
    other keys at their base values; ConfigError (one line) naming the key, the value and
    where it comes from otherwise. `defaults`: the resolved base config."""
    from cvdrake.diagrams.config import ConfigError, brief, first_line
    from cvdrake.diagrams.runner import resolved_config

    def check(key, value, what):
        try:
            resolved_config(campaign.scenario, {**campaign.base, key: value},
                            campaign.duration)
        except ConfigError as err:
            raise _error(f"campaign: {what} gives {key} = {brief(value, 40)}, which the "
                         f"scenario refuses: {first_line(err, 160)}") from None

    for key, values in campaign.grid.items():
        for i, value in enumerate(values):
            check(key, value, f"grid '{key}' value {i}")
    for key in sorted(campaign.vary):
        spec = campaign.vary[key]
        default = _scaled_default(campaign, key, defaults)
        kind = spec.get("distribution", spec.get("scale"))
        for value, where in _extremes(spec, default):
            check(key, value, f"vary '{key}' ({kind}) at its {where}")


def _scaled_default(campaign: Campaign, key: str, defaults: dict):
    """The base value a `scale` on `key` multiplies (None for a distribution), from the
    resolved base config `defaults`; ConfigError if the scenario has no such value or it is
    not a number (or list of numbers)."""
    if "scale" not in campaign.vary[key]:
        return None
    from cvdrake.diagrams.config import brief

    try:
        default = _get(defaults, key)
    except (KeyError, TypeError):
        raise _error(f"campaign: vary '{key}': scenario {campaign.scenario} has no "
                     f"config value '{key}' to scale") from None
    try:
        numbers = np.asarray(default, float)
    except (TypeError, ValueError):
        numbers = None
    if numbers is None or isinstance(default, bool):
        raise _error(f"campaign: vary '{key}' (scale): its value {brief(default, 40)} "
                     "is not a number (or list of numbers) to scale")
    return default


def _get(config: dict, key: str):
    value = config
    for part in key.split("."):
        value = value[part]
    return value


def _draw(rng, spec, default):
    """One value of the distribution table `spec` (`default`: the key's base value)."""
    if "scale" in spec:
        value = np.asarray(default, float)
        matrix = value.shape == (3, 3)  # an inertia or a gain matrix: S M S per axis
        shape = (3,) if matrix else value.shape
        kind = spec["scale"]
        if kind == "uniform":
            factor = rng.uniform(spec["low"], spec["high"], size=shape)
        elif kind == "normal":
            factor = rng.normal(spec["mean"], spec["std"], size=shape)
        else:
            factor = np.exp(rng.uniform(math.log(spec["low"]), math.log(spec["high"]),
                                        size=shape))
        if matrix:
            S = np.diag(np.sqrt(factor))
            return (S @ value @ S).tolist()
        return (value * factor).tolist()
    kind = spec["distribution"]
    if kind == "uniform":
        return float(rng.uniform(spec["low"], spec["high"]))
    if kind == "normal":
        return float(rng.normal(spec["mean"], spec["std"]))
    if kind == "log-uniform":
        return float(math.exp(rng.uniform(math.log(spec["low"]), math.log(spec["high"]))))
    if kind == "choice":
        return spec["values"][int(rng.integers(len(spec["values"])))]
    if kind == "direction":
        v = rng.normal(size=3)
        return (float(spec.get("length", 1.0)) * v / np.linalg.norm(v)).tolist()
    if kind == "ball":
        v = rng.normal(size=3)
        r = spec["radius"] * rng.uniform() ** (1.0 / 3.0)
        return (r * v / np.linalg.norm(v)).tolist()
    # rotation: Haar-uniform, i.e. a uniform axis and an angle of density (1 - cos a) / pi
    # on [0, pi] (CDF (a - sin a) / pi), drawn by inverting the CDF up to max_angle
    limit = float(spec.get("max_angle", math.pi))
    target = rng.uniform(0.0, limit - math.sin(limit))
    angle = min(limit, (6.0 * target) ** (1.0 / 3.0))  # a - sin a ~ a^3 / 6 near 0
    for _ in range(60):  # Newton on a - sin a = target, monotone on [0, pi]
        slope = 1.0 - math.cos(angle)
        if slope < 1e-300:
            break
        step = (angle - math.sin(angle) - target) / slope
        angle = min(limit, max(0.0, angle - step))
        if abs(step) < 1e-15:
            break
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return (angle * axis).tolist()


def _generator(campaign_seed: int, k: int, stream: int):
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([campaign_seed, k,
                                                                       stream])))


def sample_run(campaign: Campaign, k: int, defaults: dict | None = None):
    """(noise seed, overrides) of run `k`: a pure function of (campaign.seed, k). The
    overrides are `base`, the grid point and the drawn values (dotted keys); `defaults`:
    the resolved base config (for `scale` draws; resolved here when omitted)."""
    from cvdrake.diagrams.runner import RUN_SEED_MAX, resolved_config

    if not 0 <= k < campaign.size:
        raise _error(f"campaign {campaign.name}: run {k} outside 0..{campaign.size - 1}")
    if defaults is None:
        defaults = resolved_config(campaign.scenario, campaign.base, campaign.duration)
    overrides = dict(campaign.base)
    if campaign.grid:
        point = k % campaign.grid_size
        sizes = [len(v) for v in campaign.grid.values()]
        for key, i in zip(campaign.grid, np.unravel_index(point, sizes)):
            overrides[key] = campaign.grid[key][int(i)]
    rng = _generator(campaign.seed, k, 1)
    for key in sorted(campaign.vary):
        overrides[key] = _draw(rng, campaign.vary[key],
                               _scaled_default(campaign, key, defaults))
    seed = int(_generator(campaign.seed, k, 0).integers(0, RUN_SEED_MAX + 1))
    return seed, overrides


def _varied_columns(campaign, overrides) -> dict:
    """The varied values of a run as flat columns (a list as key[i])."""
    row = {}
    for key in list(campaign.grid) + sorted(campaign.vary):
        value = overrides[key]
        if isinstance(value, list):
            for i, v in enumerate(np.ravel(np.asarray(value, dtype=object))):
                row[f"{key}[{i}]"] = v
        else:
            row[key] = value
    return row


def _run_batch(table: dict, indices: list, batched: bool = True) -> list:
    """Worker task: the rows of runs `indices` of the campaign `table` (plain data, so a
    task pickles small). With `batched`, the runs a scenario can run as a batch
    (`_batched_rows`) run so, the others one by one."""
    from cvdrake.diagrams.runner import resolved_config

    campaign = campaign_from_table(table)
    defaults = resolved_config(campaign.scenario, campaign.base, campaign.duration)
    runs = [(k, *sample_run(campaign, k, defaults)) for k in indices]
    rows = _batched_rows(campaign, runs) if batched else {}
    for k, seed, overrides in runs:
        if k not in rows:
            rows[k] = _single_row(campaign, k, seed, overrides)
    return [rows[k] for k in indices]


def _batched_rows(campaign: Campaign, runs: list) -> dict:
    """index -> row of the `runs` ((index, seed, overrides)) that ran as batches: those
    whose scenario has a batch plan (`Scenario.batched`), grouped by their config but the
    scenario's `batch_keys`, each group one batch (`cvdrake.diagrams.batch`), its plan
    made when the group runs and dropped after it (a task holds one built diagram at a
    time). A run the monitor stops in its batch is its row there (its status and reason,
    as the run alone ends); one whose sample failed in the kernel, a start the plan
    refuses and a config it refuses are left to `_single_row`, so every row is what the
    run alone gives."""
    from cvdrake.diagrams.batch import BatchUnavailable
    from cvdrake.diagrams.config import ConfigError
    from cvdrake.diagrams.runner import resolved_config
    from cvdrake.diagrams.scenarios import get_scenario

    scenario = get_scenario(campaign.scenario)
    if scenario.batched is None:
        return {}
    groups = {}
    for k, seed, overrides in runs:
        try:
            config = resolved_config(campaign.scenario, overrides, campaign.duration)
        except (ConfigError, ValueError):
            continue  # refused: its row says why
        groups.setdefault(_without(config, scenario.batch_keys), []).append(
            (k, seed, overrides, config))
    rows = {}
    for members in groups.values():
        start = time.perf_counter()
        try:
            plan = scenario.batched(members[0][3])
        except (BatchUnavailable, ConfigError, ValueError):
            continue  # each run on its own
        rows.update(_rows_of_batch(campaign, scenario, plan, members, start))
    return rows


def _rows_of_batch(campaign, scenario, plan, members, start) -> dict:
    """index -> row of the `members` ((index, seed, overrides, config)) run as one batch
    of `plan` (`_batched_rows`); `start`: when the group began [s, perf_counter], for
    the runs' wall times."""
    from cvdrake.diagrams.config import ConfigError
    from cvdrake.diagrams.runner import judged
    from cvdrake.diagrams.simulation import SimulationError

    started, starts = [], []
    for member in members:
        try:
            starts.append(plan.start(member[3]))
        except (ConfigError, ValueError):  # a start the scenario refuses: its row says why
            continue
        started.append(member)
    members = started
    if not members:
        return {}

    def verdict(i, run):
        """(metrics, status, reason, feasible or None) of member i as the run alone ends;
        None: a sample that failed in the kernel, which the run alone names."""
        stop = run.stop
        if stop is not None and (run.failed_at is None or stop.time < run.failed_at):
            return {}, stop.status, stop.reason, None  # the monitor stops the run alone there
        if run.clean:
            config = members[i][3]
            try:
                raw = plan.measure(config, run.series)
            except SimulationError as err:  # the scenario's verdict on the run
                return {}, err.status, err.reason, None
            feasible = None if plan.feasibility is None else \
                plan.feasibility(run.series, raw).feasible
            return (*judged(scenario, config, raw), feasible)
        return None

    done = plan.batch.run([seed for _, seed, _, _ in members], starts,
                          float(members[0][3]["duration"]), bounds=plan.bounds, threads=1,
                          reduce=verdict)
    each = (time.perf_counter() - start) / len(members)
    return {k: _row(campaign, k, seed, overrides, *judgement, each)
            for (k, seed, overrides, _), judgement in zip(members, done)
            if judgement is not None}


def _row(campaign, k, seed, overrides, metrics, status, reason, feasible, wall) -> dict:
    """A run's row, its columns in the order runs.csv writes them (batched or alone)."""
    row = {"index": k, "seed": seed, **_varied_columns(campaign, overrides),
           "status": status, "reason": reason or "", "wall_time_s": wall}
    if feasible is not None:
        row["feasible"] = bool(feasible)
    row.update({f"metric.{name}": value for name, value in metrics.items()})
    return row


def _without(config: dict, keys) -> str:
    """`config` without the dotted `keys`, as a canonical text (a batch's key)."""
    config = copy.deepcopy(config)
    for key in keys:
        *path, last = key.split(".")
        table = config
        for part in path:
            table = table[part]
        table.pop(last)
    return json.dumps(config, sort_keys=True)


def _single_row(campaign: Campaign, k: int, seed: int, overrides: dict) -> dict:
    """The row of run `k` run on its own (`cvdrake.diagrams.run`)."""
    from cvdrake import diagrams
    from cvdrake.diagrams.config import ConfigError, first_line
    from cvdrake.diagrams.simulation import SimulationError

    start = time.perf_counter()
    metrics, status, reason, feasible = {}, "ok", "", None
    try:
        with open(os.devnull, "w") as sink, contextlib.redirect_stderr(sink):
            result = diagrams.run(campaign.scenario, overrides, seed=seed,
                                  duration=campaign.duration, plots=False,
                                  progress=False, max_wall=_RUN_WALL_S)
        metrics, status, reason = result.metrics, result.status, result.reason or ""
        feasible = result.feasible
    except SimulationError as err:
        status, reason = err.status, err.reason
        if getattr(err, "result", None) is not None:
            status, metrics = err.result.status, err.result.metrics
            feasible = err.result.feasible
    except (ConfigError, ValueError) as err:  # the scenario refused the sampled values
        status, reason = "refused", first_line(err)
    except Exception as err:  # noqa: BLE001 - a run's own failure is its row, not the campaign's
        status, reason = "error", f"{type(err).__name__}: {first_line(err)}"
    return _row(campaign, k, seed, overrides, metrics, status, reason, feasible,
                time.perf_counter() - start)


@dataclass
class CampaignResult:
    """A campaign's outcome: its `rows` (one dict per run, by index), `summary` (the
    content of summary.json) and the `out` directory (or None)."""

    campaign: Campaign
    rows: list
    summary: dict
    out: str | None = None

    def column(self, name: str) -> np.ndarray:
        """A column as floats (NaN where a run has no value), by run index."""
        return np.array([_as_float(r.get(name)) for r in self.rows])

    @property
    def metrics(self) -> list:
        return sorted({k[len("metric."):] for r in self.rows for k in r
                       if k.startswith("metric.")})


def _as_float(value):
    try:
        return float(value)  # bools count as 0 / 1
    except (TypeError, ValueError):
        return float("nan")


def _csv_text(rows: list, columns=None) -> str:
    """runs.csv (every column but the wall times), or the given `columns` only."""
    if columns is None:
        columns = list(_COLUMNS)
        for row in rows:
            columns += [k for k in row if k not in columns and k != "wall_time_s"]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n",
                            extrasaction="ignore")
    writer.writeheader()
    for row in sorted(rows, key=lambda r: r["index"]):
        writer.writerow({k: v if k in ("status", "reason") else _cell(v)
                         for k, v in row.items()})
    return buffer.getvalue()


def _cell(value) -> str:
    """A value as runs.csv writes it, so that `read_table` gives it back exactly: floats by
    repr, true/false, integers, and strings or lists as JSON."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return json.dumps(value)


def read_table(path: str, columns=_COLUMNS) -> list:
    """The rows of a campaign's runs.csv (or timings.csv, `columns` its own), every value
    back as it was written (`_cell`); ConfigError for a file that is not such a table."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise _error(f"campaign: {path} is not a campaign table (no column "
                         f"{', '.join(missing)})")
        rows = []
        try:
            for raw in reader:
                row = {}
                for key, text in raw.items():
                    if key is None or (text == "" and key not in ("reason", "status")):
                        continue
                    row[key] = _parse_cell(key, text)
                rows.append(row)
        except ValueError as err:
            raise _error(f"campaign: {path} line {reader.line_num}: {err}") from None
    return rows


def _parse_cell(key, text):
    if key in ("status", "reason"):
        return text
    if text in ("true", "false"):
        return text == "true"
    try:
        if text[:1] in ('"', "[", "{"):
            return json.loads(text)
        try:
            return int(text)
        except ValueError:
            return float(text)
    except ValueError:
        raise ValueError(f"column '{key}': {text[:40]!r} is not a value runs.csv writes (a "
                         "number, true/false or JSON)") from None


def _summary(campaign, rows, wall, workers, executed) -> dict:
    from cvdrake.diagrams.runner import versions

    finished = [r for r in rows if r["status"] in ("ok", "unsettled", "diverged")]
    metrics = {}
    names = sorted({k for r in finished for k in r if k.startswith("metric.")})
    for name in names:
        values = np.array([r[name] for r in finished if name in r], float)
        values = values[np.isfinite(values)]
        if not len(values):
            continue
        q = np.quantile(values, [0.05, 0.25, 0.5, 0.75, 0.95])
        metrics[name[len("metric."):]] = {
            "count": int(len(values)), "mean": float(values.mean()),
            "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
            "min": float(values.min()), "q05": float(q[0]), "q25": float(q[1]),
            "median": float(q[2]), "q75": float(q[3]), "q95": float(q[4]),
            "max": float(values.max())}
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    said = [r["feasible"] for r in rows if r.get("feasible") is not None]
    feasible = {"yes": sum(said), "no": len(said) - sum(said)} if said else None
    return {"campaign": campaign.as_table(), "runs": len(rows), "statuses": statuses,
            "success_fraction": statuses.get("ok", 0) / len(rows) if rows else 0.0,
            "feasible": feasible, "metrics": metrics, "executed": executed,
            "wall_time_s": wall,
            "workers": workers,
            "runs_per_second": executed / wall if wall > 0 and executed else None,
            "versions": versions()}


class _Progress:
    def __init__(self, name, total, done, enabled):
        self.name, self.total, self.done, self.failed = name, total, done, 0
        self.enabled, self.start, self.started_at = enabled, time.perf_counter(), done

    def update(self, rows):
        self.done += len(rows)
        self.failed += sum(r["status"] != "ok" for r in rows)
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = (self.done - self.started_at) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        sys.stderr.write(f"\r{self.name}  {self.done}/{self.total} runs, {self.failed} "
                         f"failed, {rate:.1f} runs/s, ETA {eta:.0f} s ")
        sys.stderr.flush()
        if self.done >= self.total:
            sys.stderr.write("\n")


_RETRIES = 2  # a task whose worker died is run again elsewhere this often
_TASK_RUNS = 50  # runs per task at most, by default: one diagram built per run
_BATCHED_TASK_RUNS = 1000  # the same where a scenario runs batches: one diagram per config
_SAVE_EVERY_S = 2.0  # the tables are rewritten at most this often while tasks finish


_CONNECT_S = 5.0  # s: how long a scheduler may take to answer
PILOT_RUNS = 1000
"""A campaign with this many runs to do or more times its first one before starting the
rest; if they would take longer than `DAY_S` on its workers it needs `yes=True`."""
DAY_S = 86400.0


@contextlib.contextmanager
def _dask_client(workers, scheduler):
    """A dask Client of the scheduler at `scheduler`, or of a LocalCluster of `workers`
    single-threaded processes (default one per core); both closed on leaving."""
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            try:
                client = stack.enter_context(Client(scheduler, timeout=f"{_CONNECT_S}s"))
            except (OSError, TimeoutError) as err:
                raise _error(f"campaign: no dask scheduler answers at '{scheduler}' within "
                             f"{_CONNECT_S:g} s ({type(err).__name__})") from None
            yield client
            return
        cluster = stack.enter_context(LocalCluster(
            n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
            dashboard_address="127.0.0.1:0", silence_logs=50))
        yield stack.enter_context(Client(cluster))


def map_tasks(fn, batches, *, workers: int | None = None, scheduler: str | None = None):
    """[fn(batch) for batch in batches] computed on dask as `run_campaign` runs (a
    LocalCluster of `workers` processes, or the scheduler at `scheduler`; a task of a dead
    worker is run elsewhere), in the order of `batches`. `fn` must be importable by the
    workers (a module-level function)."""
    with _dask_client(workers, scheduler) as client:
        futures = [client.submit(fn, batch, pure=False, retries=_RETRIES) for batch in batches]
        return client.gather(futures)


def run_campaign(campaign: Campaign, *, out: str | None = None, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, progress=None,
                 batch: int | None = None, plots: bool = True,
                 yes: bool = False, batched: bool = True,
                 keep_logs=()) -> CampaignResult:
    """Run `campaign` (module doc) and return its result; with `out`, write its files.
    `workers`: LocalCluster worker processes (default one per core); `scheduler`: the
    address of a running dask scheduler instead; `resume`: keep the rows of `out`'s
    runs.csv and run the rest; `batch`: runs per task (default: about four tasks per
    worker, at most 50 runs, 1000 where the scenario runs batches); `progress`: a progress
    line on stderr (default: when stderr is a terminal); `yes`: start a campaign its first
    run says takes more than a day (`PILOT_RUNS`); `batched`: run what the scenario can run as batches so
    (`_batched_rows`: the same rows, faster), else every run on its own; `keep_logs`: the
    indices of runs whose own output directory (`cvdrake.diagrams.run`'s: log.npz,
    replay.html, figures) to write into `out`/runs/<index> once the table is done (each
    run again on its own, the same run as its row's), or `WorstRuns` (the worst k of the
    table, chosen when it is done)."""
    from cvdrake.diagrams.results import output_directory, write_json, write_text
    from cvdrake.diagrams.runner import resolved_config

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= 1024):
        raise _error(f"campaign: workers must be a whole number in [1, 1024], got {workers!r}")
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int)
                              or batch < 1):
        raise _error(f"campaign: batch (runs per task) must be a whole number >= 1, got "
                     f"{batch!r}")
    if workers is not None and scheduler is not None:
        raise _error("campaign: give either workers (a local cluster) or a scheduler, not both")
    if resume and out is None:
        raise _error("campaign: resume needs an output directory")
    keep_logs = _kept_runs(campaign, keep_logs, out)
    defaults = resolved_config(campaign.scenario, campaign.base, campaign.duration)
    # a bad key or value stops here, before any worker starts
    check_values(campaign, defaults)
    resolved_config(campaign.scenario, sample_run(campaign, 0, defaults)[1], campaign.duration)
    progress = sys.stderr.isatty() if progress is None else progress
    with contextlib.ExitStack() as stack:
        done = {}
        if out is not None:
            stack.enter_context(output_directory(out, "campaign"))
            done = _previous_rows(campaign, out) if resume else {}
            if not resume:
                _remove_previous(out)
            write_json(os.path.join(out, "campaign.json"), _identity(campaign))
        todo = [k for k in range(campaign.size) if k not in done]
        rows = dict(done)
        start = time.perf_counter()
        meter = _Progress(campaign.name, campaign.size, len(done), progress)
        n_workers = 0

        def save():
            ordered = [rows[k] for k in sorted(rows)]
            write_text(os.path.join(out, "runs.csv"), _csv_text(ordered))
            timed = [r for r in ordered if "wall_time_s" in r]
            write_text(os.path.join(out, "timings.csv"),
                       _csv_text(timed, ["index", "wall_time_s"]))

        if todo:
            client = stack.enter_context(_dask_client(workers, scheduler))
            n_workers = max(1, len(client.scheduler_info()["workers"]))
            if len(todo) >= PILOT_RUNS:
                pilot = time.perf_counter()
                first = _run_batch(campaign.as_table(), todo[:1], batched)
                took = time.perf_counter() - pilot
                estimate = took * len(todo) / n_workers
                if estimate > DAY_S and not yes:
                    raise _error(f"campaign: {len(todo)} runs take about "
                                 f"{estimate / 3600:.0f} h on {n_workers} workers (the first "
                                 f"took {took:.1f} s); pass --yes to start it")
                rows[todo[0]] = first[0]
                meter.update(first)
                todo = todo[1:]
            from cvdrake.diagrams.scenarios import get_scenario

            most = _BATCHED_TASK_RUNS if batched and get_scenario(
                campaign.scenario).batched is not None else _TASK_RUNS
            size = batch or max(1, min(most, math.ceil(len(todo) / (4 * n_workers))))
            table = campaign.as_table()
            futures = [client.submit(_run_batch, table, todo[i:i + size], batched,
                                     pure=False, retries=_RETRIES)
                       for i in range(0, len(todo), size)]
            from distributed import as_completed

            saved = -math.inf  # the first task's rows at once, then every _SAVE_EVERY_S
            for future in as_completed(futures):
                new = future.result()
                for row in new:
                    rows[row["index"]] = row
                meter.update(new)
                if out is not None and time.perf_counter() - saved >= _SAVE_EVERY_S:
                    save()
                    saved = time.perf_counter()
        wall = time.perf_counter() - start
        ordered = [rows[k] for k in sorted(rows)]
        summary = _summary(campaign, ordered, wall, n_workers or None, len(rows) - len(done))
        if out is not None:
            save()
            result = CampaignResult(campaign, ordered, summary, out)
            if plots:
                summary["figures"] = _write_figures(result, out)
            if isinstance(keep_logs, WorstRuns):
                from cvdrake.diagrams.scenarios import get_scenario

                keep_logs = keep_logs.chosen(ordered, get_scenario(campaign.scenario))
            if keep_logs:
                summary["kept_runs"] = _write_kept_runs(campaign, keep_logs, out, plots)
            write_json(os.path.join(out, "summary.json"), summary)
            return result
    return CampaignResult(campaign, ordered, summary, None)


_FILES = ("runs.csv", "timings.csv", "summary.json", "campaign.json")
_KEPT_DIR = "runs"  # out/runs/<index>: the output directories of the kept runs (keep_logs)


def _identity(campaign: Campaign) -> dict:
    """What a resume must share with the run it continues: the campaign but its size."""
    table = campaign.as_table()
    table.pop("runs")
    return table


def _previous_rows(campaign: Campaign, out: str) -> dict:
    """The rows of `out`'s runs.csv (with their timings) for a resume: ConfigError if they
    belong to another campaign; rows beyond the campaign's size are dropped."""
    table = os.path.join(out, "runs.csv")
    if not os.path.exists(table):
        return {}
    shown = f"'{out}'"
    try:
        with open(os.path.join(out, "campaign.json")) as f:
            previous = json.load(f)
    except (OSError, ValueError):
        raise _error(f"campaign: cannot resume in {shown}: it has a runs.csv but no readable "
                     "campaign.json") from None
    if previous != json.loads(json.dumps(_identity(campaign))):
        raise _error(f"campaign: cannot resume in {shown}: it holds another campaign "
                     f"({previous.get('name')!r} of {previous.get('scenario')!r}); choose "
                     "another --out or run without --resume")
    rows = {r["index"]: r for r in read_table(table) if r["index"] < campaign.size}
    timings = os.path.join(out, "timings.csv")
    if os.path.exists(timings):
        for r in read_table(timings, columns=("index", "wall_time_s")):
            if r["index"] in rows:
                rows[r["index"]]["wall_time_s"] = r["wall_time_s"]
    return rows


def _remove_previous(out: str):
    """A new campaign in `out` first removes the files of the one before it (and the run
    directories it kept)."""
    listed = []
    try:
        with open(os.path.join(out, "summary.json")) as f:
            listed = list(json.load(f).get("figures", []))
    except (OSError, ValueError, AttributeError):
        pass
    for name in list(_FILES) + [os.path.basename(f) for f in listed]:
        try:
            os.remove(os.path.join(out, name))
        except FileNotFoundError:
            pass
    shutil.rmtree(os.path.join(out, _KEPT_DIR), ignore_errors=True)


@dataclass(frozen=True)
class WorstRuns:
    """`keep_logs` as the `count` worst runs of a campaign, chosen once its table is done:
    those that did not end ok first (an error, stopped, diverged, unsettled; a refused run
    has nothing to keep), then within each status the largest `metric` (default: the
    scenario's first metric with a limit, `Scenario.metric_limits`), then the lower
    index. `parse("worst:K[:METRIC]")` reads the command line's form."""

    count: int
    metric: str | None = None

    _ORDER = ("error", "stopped", "diverged", "unsettled", "ok")

    @classmethod
    def parse(cls, text: str) -> "WorstRuns":
        parts = text.split(":")
        if len(parts) not in (2, 3) or parts[0] != "worst" or not parts[1].isdigit() \
                or int(parts[1]) < 1 or (len(parts) == 3 and not parts[2]):
            raise _error(f"--keep-logs takes run indices K,K,... or worst:K[:METRIC] (K >= 1), "
                         f"got {text!r}")
        return cls(int(parts[1]), parts[2] if len(parts) == 3 else None)

    def checked(self, scenario) -> "WorstRuns":
        """This spec with its metric resolved for `scenario` (ConfigError for a count
        below 1, a metric the scenario does not report, or none to default to)."""
        from cvdrake.diagrams.glossary import metric_doc

        if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) \
                or self.count < 1:
            raise _error(f"campaign: keep_logs keeps the worst K >= 1 runs, got {self.count!r}")
        metric = self.metric or next(iter(scenario.metric_limits), None)
        if metric is None:
            raise _error(f"campaign: keep_logs worst:{self.count} needs a metric "
                         f"(worst:{self.count}:METRIC): {scenario.name} has none with a limit")
        try:
            metric_doc(metric)
        except KeyError:
            raise _error(f"campaign: keep_logs ranks by {metric!r}, which {scenario.name} "
                         "does not report") from None
        return WorstRuns(int(self.count), metric)

    def chosen(self, rows, scenario) -> list:
        """The indices of the worst `count` of the table's `rows`, in index order."""
        spec = self.checked(scenario)

        def badness(row):
            value = _as_float(row.get(f"metric.{spec.metric}"))
            return (self._ORDER.index(row["status"]),
                    -value if math.isfinite(value) else math.inf, row["index"])

        ranked = sorted((r for r in rows if r["status"] in self._ORDER), key=badness)
        return sorted(r["index"] for r in ranked[:spec.count])


def _kept_runs(campaign: Campaign, keep_logs, out):
    """The run indices of `keep_logs`, checked (ConfigError: not whole numbers in the
    campaign's range, or no output directory to write them into), or its `WorstRuns`
    checked for the scenario."""
    if isinstance(keep_logs, WorstRuns):
        from cvdrake.diagrams.scenarios import get_scenario

        if out is None:
            raise _error("campaign: keep_logs needs an output directory")
        return keep_logs.checked(get_scenario(campaign.scenario))
    keep = list(keep_logs or ())
    if keep and out is None:
        raise _error("campaign: keep_logs needs an output directory")
    for k in keep:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or \
                not 0 <= k < campaign.size:
            raise _error(f"campaign: keep_logs names run {k!r}, not one of the campaign's "
                         f"0 ... {campaign.size - 1}")
    return sorted({int(k) for k in keep})


def _write_kept_runs(campaign: Campaign, keep: list, out: str, plots: bool) -> list:
    """Each kept run again on its own into out/runs/<index> (its run directory, whatever
    its status); returns those directories, relative to `out`."""
    from cvdrake import diagrams
    from cvdrake.diagrams.config import ConfigError
    from cvdrake.diagrams.runner import resolved_config
    from cvdrake.diagrams.simulation import SimulationError

    defaults = resolved_config(campaign.scenario, campaign.base, campaign.duration)
    written = []
    for k in keep:
        seed, overrides = sample_run(campaign, k, defaults)
        where = os.path.join(_KEPT_DIR, str(k))
        try:
            with open(os.devnull, "w") as sink, contextlib.redirect_stderr(sink):
                diagrams.run(campaign.scenario, overrides, seed=seed,
                             duration=campaign.duration, out=os.path.join(out, where),
                             plots=plots, progress=False, max_wall=_RUN_WALL_S)
        except SimulationError:
            pass  # a stopped or diverged run's directory holds what ran, up to its stop
        except (ConfigError, ValueError):
            continue  # a refused run: no directory (its row says why)
        written.append(where)
    return written


def _norms(result: CampaignResult, key: str) -> np.ndarray:
    """The Euclidean norm per run of a varied 3-vector key (its columns key[0..2])."""
    return np.linalg.norm(np.stack([result.column(f"{key}[{i}]") for i in range(3)],
                                   axis=1), axis=1)


_SCATTER_RUNS = 2000  # a success map of more runs than this shows cells, not points
_CELL_RUNS = 40  # runs per cell of a success map, on average
_CELL_MIN_RUNS = 5  # a cell of fewer runs is left blank


def _success_cells(x, y, ok):
    """(x edges, y edges, fraction ok per cell; NaN where a cell has fewer than
    `_CELL_MIN_RUNS` runs) of a success map: as many cells along each axis, about
    `_CELL_RUNS` runs each on average, over the runs' range."""
    side = max(4, min(60, int(math.sqrt(len(x) / _CELL_RUNS))))
    xs = np.linspace(np.min(x), np.max(x), side + 1)
    ys = np.linspace(np.min(y), np.max(y), side + 1)
    runs, _, _ = np.histogram2d(x, y, bins=(xs, ys))
    good, _, _ = np.histogram2d(x[ok], y[ok], bins=(xs, ys))
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(runs >= _CELL_MIN_RUNS, good / runs, np.nan)
    return xs, ys, fraction.T


def _write_figures(result: CampaignResult, out: str) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cvdrake.diagrams.results import save_figure

    files = []
    metrics = result.metrics
    ok = np.array([r["status"] == "ok" for r in result.rows])
    if metrics:
        n = len(metrics)
        cols = min(3, n)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
        for ax, name in zip(axes.ravel(), metrics):
            values = result.column(f"metric.{name}")
            values = values[np.isfinite(values)]
            ax.hist(values, bins=min(30, max(5, len(values) // 5)), color="tab:blue")
            ax.set_title(name, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        fig.suptitle(f"{result.campaign.name}: {len(result.rows)} runs, {ok.sum()} ok")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "histograms.png"))
        plt.close(fig)
        files.append("histograms.png")
    varied = [c for c in result.rows[0] if c not in _COLUMNS + ("wall_time_s",)
              and not c.startswith("metric.")] \
        if result.rows else []
    for column in varied:
        x = result.column(column)
        if not np.isfinite(x).any() or not metrics:
            continue
        shown = metrics[:6]
        fig, axes = plt.subplots(len(shown), 1, figsize=(7, 2.0 * len(shown) + 0.8),
                                 sharex=True, squeeze=False)
        for ax, name in zip(axes[:, 0], shown):
            y = result.column(f"metric.{name}")
            ax.plot(x[ok], y[ok], ".", ms=3, label="ok")
            if (~ok).any():
                ax.plot(x[~ok], y[~ok], "x", color="tab:red", ms=4, label="not ok")
            ax.set_ylabel(name, fontsize=7)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel(column)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"{result.campaign.name}: metrics against {column}")
        fig.tight_layout()
        stem = "vs_" + "".join(c if c.isalnum() else "_" for c in column).strip("_")
        save_figure(fig, os.path.join(out, f"{stem}.png"))
        plt.close(fig)
        files.append(f"{stem}.png")
    grid = result.campaign.grid
    if len(grid) == 2 and metrics:
        (kx, xs), (ky, ys) = grid.items()
        shown = metrics[:6]
        cols = min(3, len(shown))
        nrows = math.ceil(len(shown) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.4 * cols, 3.4 * nrows),
                                 squeeze=False)
        index = np.array([r["index"] for r in result.rows]) % result.campaign.grid_size
        for ax, name in zip(axes.ravel(), shown):
            values = result.column(f"metric.{name}")
            image = np.full((len(ys), len(xs)), np.nan)
            for i in range(len(xs)):
                for j in range(len(ys)):
                    cell = values[index == i * len(ys) + j]
                    cell = cell[np.isfinite(cell)]
                    image[j, i] = np.median(cell) if len(cell) else np.nan
            shown_image = ax.imshow(image, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, (int, float)) else
                                           str(x) for x in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, (int, float)) else
                                           str(y) for y in ys], fontsize=7)
            ax.set_xlabel(kx, fontsize=8)
            ax.set_ylabel(ky, fontsize=8)
            ax.set_title(f"{name} (median)", fontsize=8)
            fig.colorbar(shown_image, ax=ax)
        for ax in axes.ravel()[len(shown):]:
            ax.axis("off")
        fig.suptitle(f"{result.campaign.name}: {kx} x {ky}")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "grid_map.png"))
        plt.close(fig)
        files.append("grid_map.png")
    vectors = [k for k, spec in result.campaign.vary.items()
               if spec.get("distribution") in ("ball", "direction")]
    grid = result.campaign.grid
    panels = [(None, np.ones(len(ok), bool))]
    if len(grid) == 1 and len(next(iter(grid.values()))) <= 4:  # one panel per grid value
        (gkey, gvalues), = grid.items()
        point = np.array([r["index"] for r in result.rows]) % len(gvalues)
        panels = [(f"{gkey} = {v}", point == i) for i, v in enumerate(gvalues)]
    for key, spec in result.campaign.vary.items():
        if spec.get("distribution") != "rotation":
            continue
        angle = np.degrees(_norms(result, key))
        other = _norms(result, vectors[0]) if vectors else None
        fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.2),
                                 squeeze=False, sharey=True)
        for ax, (title, mine) in zip(axes[0], panels):
            good, poor = mine & ok, mine & ~ok
            if other is not None and mine.sum() > _SCATTER_RUNS:
                # the fraction ok per cell of (angle, size of the other vector)
                cells = _success_cells(angle[mine], other[mine], ok[mine])
                shown = ax.pcolormesh(*cells, cmap="RdYlGn", vmin=0.0, vmax=1.0)
                fig.colorbar(shown, ax=ax, label="fraction of the runs ok")
                ax.set_ylabel(f"|{vectors[0]}|")
            elif other is not None:  # the outcome over (angle, size of the other vector)
                ax.plot(angle[good], other[good], "o", color="tab:green", ms=3, label="ok")
                ax.plot(angle[poor], other[poor], "x", color="tab:red", ms=4, label="not ok")
                ax.set_ylabel(f"|{vectors[0]}|")
            else:
                ax.plot(angle[good], np.ones(good.sum()), "|", color="tab:green", ms=20,
                        label="ok")
                ax.plot(angle[poor], np.zeros(poor.sum()), "|", color="tab:red", ms=20,
                        label="not ok")
                ax.set_yticks([0, 1], ["not ok", "ok"])
                ax.set_ylim(-0.5, 1.5)
            ax.set_xlabel(f"rotation angle of {key} [deg]")
            ax.set_title(f"{title + ': ' if title else ''}{good.sum()} of {mine.sum()} runs ok",
                         fontsize=9)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, loc="upper left")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{result.campaign.name}: outcome against the initial rotation")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "success_map.png"))
        plt.close(fig)
        files.append("success_map.png")
    return files
