"""A campaign's tables: `runs.csv` and `timings.csv` (`csv_text`, read back by `read_table`),
`summary.json`'s statistics (`summarise`), the directory's identity for a resume
(`campaign_identity`, `previous_rows`) and its cleaning (`remove_previous`); the files'
layout is `cvdrake.analysis.campaign`'s module doc.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from dataclasses import dataclass

import numpy as np

from cvdrake.diagrams.config import ConfigError

from cvdrake.analysis.campaign_spec import Campaign

__all__ = ["CampaignResult", "COLUMNS", "FILES", "KEPT_DIR", "as_float", "csv_text", "read_table",
           "summarise", "campaign_identity", "previous_rows", "remove_previous"]


COLUMNS = ("index", "seed", "status", "reason")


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
        return np.array([as_float(r.get(name)) for r in self.rows])

    @property
    def metrics(self) -> list:
        """The names of the metrics the rows carry (without the `metric.` prefix), sorted."""
        return sorted({k[len("metric."):] for r in self.rows for k in r
                       if k.startswith("metric.")})


def as_float(value):
    """`value` as a float (bools as 0 / 1); nan where it is not a number (a missing metric)."""
    try:
        return float(value)  # bools count as 0 / 1
    except (TypeError, ValueError):
        return float("nan")


def csv_text(rows: list, columns=None) -> str:
    """runs.csv (every column but the wall times), or the given `columns` only."""
    if columns is None:
        columns = list(COLUMNS)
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


def read_table(path: str, columns=COLUMNS) -> list:
    """The rows of a campaign's runs.csv (or timings.csv, `columns` its own), every value
    back as it was written (`_cell`); ConfigError for a file that is not such a table."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise ConfigError(f"campaign: {path} is not a campaign table (no column "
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
            raise ConfigError(f"campaign: {path} line {reader.line_num}: {err}") from None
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


def summarise(campaign, rows, wall, workers, executed) -> dict:
    """The campaign's summary record: per metric its count, mean, spread and extremes over
    the finished runs, the statuses' counts, the wall time [s], the workers and the
    versions."""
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


FILES = ("runs.csv", "timings.csv", "summary.json", "campaign.json")
KEPT_DIR = "runs"  # out/runs/<index>: the output directories of the kept runs (keep_logs)


def campaign_identity(campaign: Campaign) -> dict:
    """What a resume must share with the run it continues: the campaign but its size."""
    table = campaign.as_table()
    table.pop("runs")
    return table


def previous_rows(campaign: Campaign, out: str) -> dict:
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
        raise ConfigError(f"campaign: cannot resume in {shown}: it has a runs.csv but no readable "
                          "campaign.json") from None
    if previous != json.loads(json.dumps(campaign_identity(campaign))):
        raise ConfigError(f"campaign: cannot resume in {shown}: it holds another campaign "
                          f"({previous.get('name')!r} of {previous.get('scenario')!r}); choose "
                          "another --out or run without --resume")
    rows = {r["index"]: r for r in read_table(table) if r["index"] < campaign.size}
    timings = os.path.join(out, "timings.csv")
    if os.path.exists(timings):
        for r in read_table(timings, columns=("index", "wall_time_s")):
            if r["index"] in rows:
                rows[r["index"]]["wall_time_s"] = r["wall_time_s"]
    return rows


def remove_previous(out: str):
    """A new campaign in `out` first removes the files of the one before it (and the run
    directories it kept)."""
    listed = []
    try:
        with open(os.path.join(out, "summary.json")) as f:
            listed = list(json.load(f).get("figures", []))
    except (OSError, ValueError, AttributeError):
        pass
    for name in list(FILES) + [os.path.basename(f) for f in listed]:
        try:
            os.remove(os.path.join(out, name))
        except FileNotFoundError:
            pass
    shutil.rmtree(os.path.join(out, KEPT_DIR), ignore_errors=True)
