"""Named time series logged from Diagram ports, and their `log.npz` form.

`log.npz` holds, for each channel NAME: `NAME.t` (N,), `NAME.data` (N, k) and
`NAME.columns` (k,) strings. `load_log(path)` reads it back into `Series` objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput

__all__ = ["Series", "Logs", "save_log", "load_log", "finite_part", "up_to", "passed_on"]


@dataclass
class Series:
    """Samples `data` (N, k) at times `t` (N,) with one name per column."""

    t: np.ndarray
    data: np.ndarray
    columns: list

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(column)]
        except ValueError:
            raise KeyError(f"no column {column!r}; columns: {', '.join(self.columns)}") from None

    def block(self, *columns: str) -> np.ndarray:
        """Columns stacked as (N, len(columns))."""
        return np.column_stack([self[c] for c in columns])


def passed_on(port):
    """(leaf system, its output port index, first entry, size) of the leaf system's output
    whose entries `port` shows unchanged, through Diagram exports and Demultiplexer
    outputs; None where a port on the way computes them otherwise."""
    system, index, start, size = port.get_system(), port.get_index(), 0, port.size()
    parents = []  # the Diagrams around `system`, innermost last
    while True:
        if isinstance(system, Diagram):
            parents.append(system)
            system, index = system.get_output_port_locator(index)
            continue
        if not (isinstance(system, Demultiplexer) and parents):
            return system, int(index), start, size
        start += sum(system.get_output_port(i).size() for i in range(int(index)))
        source = [out for (sink, i), out in parents[-1].connection_map().items()
                  if sink is system and int(i) == 0]
        if not source:  # its input comes from outside the innermost Diagram
            return None
        system, index = source[0]


class Logs:
    """Adds loggers for named ports while a Diagram is built; collects them after. A port
    that passes on a fast kernel's observables (`passed_on`; a system with
    `log_channel(port index, start, size, period)`) is logged by the kernel itself, at the
    same instants as a Drake logger would log it; any other by Drake's LogVectorOutput."""

    def __init__(self):
        self._sinks: dict[str, tuple] = {}

    def add(self, builder, name: str, port, columns, period: float | None = None):
        """Log output `port` as channel `name` with column names `columns`
        (every `period` seconds, or at every step when None)."""
        if name in self._sinks:
            raise ValueError(f"log channel {name!r} added twice")
        columns = list(columns)
        if len(columns) != port.size():
            raise ValueError(f"log channel {name!r}: {len(columns)} column names for a port "
                             f"of size {port.size()}")
        if period is not None and not (isinstance(period, (int, float))
                                       and 0 < period < float("inf")):
            raise ValueError(f"log channel {name!r}: period must be a positive number of "
                             f"seconds or None, got {period!r}")
        source = passed_on(port) if period else None
        sink = None
        if source is not None and hasattr(source[0], "log_channel"):
            sink = source[0].log_channel(*source[1:], period)
        if sink is None:
            sink = LogVectorOutput(port, builder, publish_period=period or 0.0)
            sink.set_name(f"log_{name}")
        self._sinks[name] = (sink, columns, period, port)
        return sink

    def channels(self) -> list[tuple]:
        """(name, logger sink (its `FindLog(root_context)` gives the log), column names, the
        port it logs) of every channel."""
        return [(name, sink, columns, port)
                for name, (sink, columns, _, port) in self._sinks.items()]

    def min_period(self) -> float | None:
        """The shortest logging period (s), None if every channel logs at every step."""
        periods = [p for _, _, p, _ in self._sinks.values() if p]
        return min(periods) if periods else None

    def collect(self, root_context) -> dict[str, Series]:
        """The logged series of a finished simulation."""
        out = {}
        for name, (sink, columns, _, _) in self._sinks.items():
            log = sink.FindLog(root_context)
            out[name] = Series(np.array(log.sample_times()), np.array(log.data()).T, columns)
        return out


def save_log(path: str, series: dict[str, Series]):
    """Write channels to an open file-like object or path as `.npz` (see module doc)."""
    arrays = {}
    for name, s in series.items():
        arrays[f"{name}.t"] = s.t
        arrays[f"{name}.data"] = s.data
        arrays[f"{name}.columns"] = np.array(s.columns, dtype=str)
    np.savez_compressed(path, **arrays)


def load_log(path: str) -> dict[str, Series]:
    """Read a `log.npz` written by `save_log`; ConfigError (one line) for a file that is
    not one (cut short, corrupted, or another kind of file): it is never unpickled."""
    import zipfile

    from cvdrake.diagrams.config import ConfigError, brief, first_line

    try:
        with np.load(path, allow_pickle=False) as npz:
            names = sorted({k.rsplit(".", 1)[0] for k in npz.files})
            out = {n: Series(np.asarray(npz[f"{n}.t"], float), np.asarray(npz[f"{n}.data"],
                                                                         float),
                             [str(c) for c in npz[f"{n}.columns"]]) for n in names}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, AttributeError) as err:
        raise ConfigError(f"'{brief(str(path))}' is not a log.npz of a run (cut short or "
                          f"corrupted: {type(err).__name__}: {first_line(err, 80)})") from None
    for n, s in out.items():
        if s.data.ndim != 2 or len(s.t) != len(s.data) or s.data.shape[1] != len(s.columns):
            raise ConfigError(f"'{brief(str(path))}' is not a log.npz of a run (channel "
                              f"'{brief(n)}' has inconsistent shapes)")
    return out


def finite_part(series: dict[str, Series]) -> dict[str, Series]:
    """The channels up to (not including) the first instant at which any of them holds a
    non-finite sample: what a stopped run logged before it went wrong."""
    first = np.inf
    for s in series.values():
        bad = ~np.all(np.isfinite(s.data), axis=1) if s.data.size else np.zeros(0, bool)
        if np.any(bad):
            first = min(first, float(s.t[int(np.argmax(bad))]))
    if first == np.inf:
        return series
    return {n: Series(s.t[s.t < first], s.data[s.t < first], s.columns)
            for n, s in series.items()}


def up_to(series: dict[str, Series], t: float) -> dict[str, Series]:
    """The channels' samples at instants up to `t` [s] (included)."""
    return {n: Series(s.t[s.t <= t], s.data[s.t <= t], s.columns) for n, s in series.items()}
