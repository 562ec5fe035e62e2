"""The registry of the named analyses behind `cvdrake analyze NAME` and their runner: each
computes a JSON-ready result and its figures; `run_analysis(name, out=DIR)` writes the
figures as PNG and `result.json` (last), through `cvdrake.diagrams.results` (a locked
directory, atomic files).

An analysis is one module of `cvdrake.analysis.analyses` (the catalogue of the project's is
that package's doc), registered there with the decorator `analysis(name, summary, thesis)`
on its `compute() -> (result dict, {stem: fn() -> Figure})`; every module of the package is
imported before the first look-up, so a new analysis is one new module.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from cvdrake.registry import Registry
from cvdrake.diagrams.plotting import select_backend
from cvdrake.diagrams.results import (
    output_directory,
    remove_listed_files,
    save_figure,
    write_json,
)

select_backend()  # analyses draw into files (a notebook keeps its inline figures)

__all__ = ["Analysis", "analysis", "register_analysis", "unregister_analysis",
           "analysis_names", "get_analysis", "run_analysis", "headline_rows", "HEARTBEAT_S"]

HEARTBEAT_S = 5.0
"""A running analysis says it is still at work this often (s) when asked for progress."""


@dataclass(frozen=True)
class Analysis:
    """A named analysis: `compute() -> (result dict, {stem: fn() -> Figure})`, a one-line
    `summary` and what of the thesis it checks (`thesis`)."""

    name: str
    summary: str
    compute: Callable[[], tuple]
    thesis: str = ""


_ANALYSES = Registry("analysis", Analysis, "cvdrake.analysis.analyses")
register_analysis, unregister_analysis = _ANALYSES.register, _ANALYSES.unregister
"""`register_analysis(Analysis)`, `unregister_analysis(name)`: `cvdrake.registry.Registry`'s
methods for the analyses."""


def analysis(name: str, summary: str, thesis: str = ""):
    """Decorator registering `compute() -> (result, figures)` as the analysis `name`."""
    def add(compute):
        register_analysis(Analysis(name, summary, compute, thesis))
        return compute
    return add


def analysis_names() -> list:
    """The names of the registered analyses, sorted."""
    return sorted(_ANALYSES.names())


def get_analysis(name) -> Analysis:
    """The analysis `name`; ConfigError naming the closest ones otherwise."""
    from cvdrake.diagrams.config import unknown_name

    if name not in _ANALYSES.names():
        raise unknown_name("analysis", name, analysis_names(), "cvdrake analyze --list")
    return _ANALYSES.get(name)


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": float(value.real), "im": float(value.imag)}
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else str(v)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


INLINE_LIST = 8  # a list of at most this many numbers is shown in full


def _number(value) -> str | None:
    """A number as a headline shows it (4 digits; a complex one, which `result.json` holds
    as {"re", "im"}, as a+bj); None for anything else."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return f"{value:.4g}"
    if isinstance(value, dict) and set(value) == {"re", "im"}:
        re_, im = float(value["re"]), float(value["im"])
        return f"{re_:.4g}" if im == 0.0 else f"{re_:.4g}{im:+.4g}j"
    return None


def _records(values) -> bool:
    """Whether `values` are dicts with the same fields, each field a number."""
    return all(isinstance(v, dict) and v.keys() == values[0].keys() and
               all(_number(x) is not None for x in v.values()) for v in values)


def headline_rows(result: dict, limit: int = 20) -> list:
    """(dotted key, shown value) of a result's headline numbers: every number (complex ones
    as a+bj), flag and string in full, a list of at most `INLINE_LIST` numbers inline, one
    of at most as many records with the same fields (e.g. modes: eigenvalue, damping, time
    constant) as one such list per field, a longer list or one of lists as its size; at
    most `limit` rows (the last one says how many more there are)."""
    rows = []

    def walk(value, key):
        shown = _number(value)
        if shown is not None:
            rows.append((key, shown))
        elif isinstance(value, dict):
            for k, v in value.items():
                if k not in ("analysis", "files", "wall_time_s"):
                    walk(v, f"{key}.{k}" if key else k)
        elif isinstance(value, list):
            numbers = [_number(v) for v in value]
            if len(value) <= INLINE_LIST and None not in numbers:
                rows.append((key, "[" + ", ".join(numbers) + "]"))
            elif 0 < len(value) <= INLINE_LIST and _records(value):
                for field in value[0]:
                    walk([v[field] for v in value], f"{key}.{field}")
            elif value and all(isinstance(v, list) for v in value):
                rows.append((key, f"({len(value)} x {len(value[0])})"))
            else:
                rows.append((key, f"({len(value)} entries)"))
        else:
            rows.append((key, str(value).lower() if isinstance(value, bool) or value is None
                         else str(value)))

    walk(result, "")
    if len(rows) > limit:
        rows = rows[:limit - 1] + [("...", f"{len(rows) - limit + 1} more")]
    return rows


@contextlib.contextmanager
def _heartbeat(name, say):
    """Call `say(line)` every HEARTBEAT_S seconds while the block runs."""
    import threading

    done = threading.Event()
    start = time.perf_counter()

    def beat():
        while not done.wait(HEARTBEAT_S):
            say(f"{name}: running, {time.perf_counter() - start:.0f} s")

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def run_analysis(name, out=None, plots=True, progress=None):
    """Compute analysis `name`; with `out`, write its figures and `result.json` there (the
    directory is checked and locked before the computation starts); with `progress` (a
    function of one line), say every HEARTBEAT_S seconds that it is still running. Returns
    the result dict (with `wall_time_s` and, with `out`, `files`)."""
    analysis = get_analysis(name)
    with contextlib.ExitStack() as stack:
        if out is not None:
            stack.enter_context(output_directory(out, "analysis"))
        start = time.perf_counter()
        with _heartbeat(name, progress) if progress else contextlib.nullcontext():
            result, figures = analysis.compute()
        result = _plain(result)
        result["analysis"] = name
        result["wall_time_s"] = time.perf_counter() - start
        if out is not None:
            remove_listed_files(out, "result.json")
            files = []
            if plots:
                for stem, make in figures.items():
                    save_figure(make(), os.path.join(out, stem + ".png"))
                    files.append(stem + ".png")
            result["files"] = files
            write_json(os.path.join(out, "result.json"), result)
    return result
