"""Campaigns: many runs of one scenario, sampled or swept, on dask.distributed.

Campaigns: the spec and its sampling are `cvdrake.analysis.campaign_spec`'s (`Campaign`,
`campaign_from_table`, `sample_run`, `check_values`), the tables `...campaign_tables`'s,
the figures `...campaign_figures`'s; this module runs them and is where they are all
imported from.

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
import json
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from cvdrake.diagrams.config import ConfigError

from cvdrake.analysis.campaign_figures import write_figures
from cvdrake.analysis.campaign_spec import (
    DISTRIBUTIONS,
    Campaign,
    campaign_from_table,
    check_values,
    sample_run,
    varied_columns,
)
from cvdrake.analysis.campaign_tables import (
    KEPT_DIR,
    CampaignResult,
    as_float,
    campaign_identity,
    csv_text,
    previous_rows,
    read_table,
    remove_previous,
    summarise,
)

__all__ = ["Campaign", "CampaignResult", "campaign_from_table", "sample_run", "check_values",
           "run_campaign", "read_table", "map_tasks", "DISTRIBUTIONS", "PILOT_RUNS", "DAY_S",
           "WorstRuns"]


_RUN_WALL_S = 600.0  # one run's wall budget inside a campaign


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
    row = {"index": k, "seed": seed, **varied_columns(campaign, overrides),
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
                raise ConfigError(f"campaign: no dask scheduler answers at '{scheduler}' within "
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
    run says takes more than a day (`PILOT_RUNS`); `batched`: run what the scenario can
    run as batches so (`_batched_rows`: the same rows, faster), else every run on its own; `keep_logs`: the
    indices of runs whose own output directory (`cvdrake.diagrams.run`'s: log.npz,
    replay.html, figures) to write into `out`/runs/<index> once the table is done (each
    run again on its own, the same run as its row's), or `WorstRuns` (the worst k of the
    table, chosen when it is done)."""
    from cvdrake.diagrams.results import output_directory, write_json, write_text
    from cvdrake.diagrams.runner import resolved_config

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= 1024):
        raise ConfigError(f"campaign: workers must be a whole number in [1, 1024], got "
                          f"{workers!r}")
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int)
                              or batch < 1):
        raise ConfigError(f"campaign: batch (runs per task) must be a whole number >= 1, got "
                          f"{batch!r}")
    if workers is not None and scheduler is not None:
        raise ConfigError("campaign: give either workers (a local cluster) or a scheduler, not "
                          "both")
    if resume and out is None:
        raise ConfigError("campaign: resume needs an output directory")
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
            done = previous_rows(campaign, out) if resume else {}
            if not resume:
                remove_previous(out)
            write_json(os.path.join(out, "campaign.json"), campaign_identity(campaign))
        todo = [k for k in range(campaign.size) if k not in done]
        rows = dict(done)
        start = time.perf_counter()
        meter = _Progress(campaign.name, campaign.size, len(done), progress)
        n_workers = 0

        def save():
            ordered = [rows[k] for k in sorted(rows)]
            write_text(os.path.join(out, "runs.csv"), csv_text(ordered))
            timed = [r for r in ordered if "wall_time_s" in r]
            write_text(os.path.join(out, "timings.csv"),
                       csv_text(timed, ["index", "wall_time_s"]))

        if todo:
            client = stack.enter_context(_dask_client(workers, scheduler))
            n_workers = max(1, len(client.scheduler_info()["workers"]))
            if len(todo) >= PILOT_RUNS:
                pilot = time.perf_counter()
                first = _run_batch(campaign.as_table(), todo[:1], batched)
                took = time.perf_counter() - pilot
                estimate = took * len(todo) / n_workers
                if estimate > DAY_S and not yes:
                    raise ConfigError(f"campaign: {len(todo)} runs take about "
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
        summary = summarise(campaign, ordered, wall, n_workers or None, len(rows) - len(done))
        if out is not None:
            save()
            result = CampaignResult(campaign, ordered, summary, out)
            if plots:
                summary["figures"] = write_figures(result, out)
            if isinstance(keep_logs, WorstRuns):
                from cvdrake.diagrams.scenarios import get_scenario

                keep_logs = keep_logs.chosen(ordered, get_scenario(campaign.scenario))
            if keep_logs:
                summary["kept_runs"] = _write_kept_runs(campaign, keep_logs, out, plots)
            write_json(os.path.join(out, "summary.json"), summary)
            return result
    return CampaignResult(campaign, ordered, summary, None)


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
        """The policy `worst:K[:METRIC]` written on the command line; ConfigError naming the
        form otherwise."""
        parts = text.split(":")
        if len(parts) not in (2, 3) or parts[0] != "worst" or not parts[1].isdigit() \
                or int(parts[1]) < 1 or (len(parts) == 3 and not parts[2]):
            raise ConfigError(f"--keep-logs takes run indices K,K,... or worst:K[:METRIC] (K >= "
                              f"1), "
                              f"got {text!r}")
        return cls(int(parts[1]), parts[2] if len(parts) == 3 else None)

    def checked(self, scenario) -> "WorstRuns":
        """This spec with its metric resolved for `scenario` (ConfigError for a count
        below 1, a metric the scenario does not report, or none to default to)."""
        from cvdrake.diagrams.glossary import metric_doc

        if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) \
                or self.count < 1:
            raise ConfigError(f"campaign: keep_logs keeps the worst K >= 1 runs, got "
                              f"{self.count!r}")
        metric = self.metric or next(iter(scenario.metric_limits), None)
        if metric is None:
            raise ConfigError(f"campaign: keep_logs worst:{self.count} needs a metric "
                              f"(worst:{self.count}:METRIC): {scenario.name} has none with "
                              "a limit")
        try:
            metric_doc(metric)
        except KeyError:
            raise ConfigError(f"campaign: keep_logs ranks by {metric!r}, which {scenario.name} "
                              "does not report") from None
        return WorstRuns(int(self.count), metric)

    def chosen(self, rows, scenario) -> list:
        """The indices of the worst `count` of the table's `rows`, in index order."""
        spec = self.checked(scenario)

        def badness(row):
            value = as_float(row.get(f"metric.{spec.metric}"))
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
            raise ConfigError("campaign: keep_logs needs an output directory")
        return keep_logs.checked(get_scenario(campaign.scenario))
    keep = list(keep_logs or ())
    if keep and out is None:
        raise ConfigError("campaign: keep_logs needs an output directory")
    for k in keep:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or \
                not 0 <= k < campaign.size:
            raise ConfigError(f"campaign: keep_logs names run {k!r}, not one of the campaign's "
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
        where = os.path.join(KEPT_DIR, str(k))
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
