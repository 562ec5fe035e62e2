"""Batched runs: many runs of one built fast-engine diagram in compiled code, each with its
own noise seed and start, with no Drake simulation per run.

`KernelBatch(diagram, logs)` takes a built diagram whose only dynamics are one fast
kernel (`cvdrake.diagrams.fast.BlockKernel`: the attitude loop, the cascade with its outer
loop fused into the kernel, the car's loop, chapter 4's and 5's loops) and the noise
blocks it reads (`cvdrake.diagrams.sensors.noise_block`: RandomSource, Gain, Saturation),
and `logs` (its `Logs`, every channel one of the kernel's). `batch.run(seeds, starts,
duration, threads=...)` returns one `BatchRun` per run: what `simulate(diagram, logs,
duration, seed=seed, initialize=...)` logs from the kernel state `start` (the kernel's
`initial_state`, what its `set_state` sets), computed as the simulator would compute it:

* each source's noise is drawn by `cvdrake.random_streams` from the seed that
  `SetRandomContext` gives it (the diagram's sources in order; checked against Drake's own
  draw once, where the batch is made), through its Gain and Saturation;
* the kernel's state starts as `set_state` and `prime_samples` leave it (the start, then
  `prime` on the sources' first draws, twice as `prime_sample_holds` does);
* the kernel's `run_blocks` then computes the blocks the simulator's events compute, each
  on its window of the noise (`NoiseDraws`), and logs the observables at the instants the
  kernel's log would hold.

The runs are independent: a thread pool of `threads` computes them (the compiled code
releases the GIL), and run k's series are the same whatever the batch, its order or the
number of threads. The run monitor's checks of the logged samples (finite, on SO(3),
inside the scenario's bounds: `LoggedChecks`) are made every `CHECK_BLOCKS` blocks, and a
run they stop ends there with the simulator's status, instant and reason
(`BatchRun.stop`). A run whose sample blew up or stopped on a check of the kernel ends
there too (`BatchRun.failed_at`); its reason is the reference system's own error, which a
caller that needs it gets by running it on its own.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.framework import Diagram, InputPortIndex
from pydrake.systems.primitives import Gain, RandomSource, Saturation, VectorLogSink

from cvdrake.random_streams import gaussian_rows, noise_stream, source_seeds
from cvdrake.sampled import last_log_row
from cvdrake.diagrams.fast import BlockKernel
from cvdrake.diagrams.monitor import LoggedChecks, Stop, leaf_systems
from cvdrake.diagrams.timeseries import Series

__all__ = ["KernelBatch", "BatchRun", "BatchPlan", "BatchUnavailable"]

_CHECK_SEED = 20241224  # the seed whose first draws check the sources' seeds
CHECK_BLOCKS = 10  # a run's logged samples are checked after every this many blocks


class BatchUnavailable(ValueError):
    """The diagram holds more than a batch can run (the message says what); each of its
    runs can still be simulated on its own."""


@dataclass
class BatchRun:
    """One run of a batch: its `seed`, the logged `series` (channel -> Series, as
    `Logs.collect` gives them) up to its end, to the sample that `failed` (a blow-up or
    a check of the kernel, at `failed_at` [s]) or a little beyond the first sample the
    run monitor's checks stop (`stop`, the Stop they find: `LoggedChecks`; the simulator's
    run stops with the same status, instant and reason). `clean`: neither, the run is
    the simulator's run as it is."""

    seed: int
    series: dict = field(repr=False)
    failed_at: float | None = None
    stop: Stop | None = None

    @property
    def clean(self) -> bool:
        """Whether the run ended at its duration: no failure and no stop of the monitor."""
        return self.failed_at is None and self.stop is None


@dataclass
class BatchPlan:
    """A scenario's runs of one config as a batch (`Scenario.batched`; they may differ in
    the scenario's `batch_keys`, their start): the `batch`, the scenario's `bounds`, a
    run's start from its config (`start(config)` -> the kernel's state), its metrics
    (`measure(config, series)` -> dict, the scenario's own) and, for a scenario whose runs
    say it, whether its actuators could do what the law asked (`feasibility(series,
    metrics)` -> `cvdrake.diagrams.metrics.Feasibility`, from what `measure` gave)."""

    batch: "KernelBatch"
    bounds: tuple
    start: Callable
    measure: Callable
    feasibility: Callable | None = None


def _parents(diagram, out=None) -> dict:
    """id(system) -> the Diagram it sits in, for every system in `diagram`."""
    out = {} if out is None else out
    for system in diagram.GetSystems():
        out[id(system)] = diagram
        if isinstance(system, Diagram):
            _parents(system, out)
    return out


def _feeding(parents, system, index):
    """(system, output index) of the leaf whose output feeds input `index` of `system`,
    through the exported inputs of the Diagrams around it; None where nothing does."""
    while True:
        parent = parents.get(id(system))
        if parent is None:
            return None
        for (sink, port), (src, out) in parent.connection_map().items():
            if sink is system and int(port) == index:
                if isinstance(src, Diagram):
                    raise BatchUnavailable(f"an input of '{system.get_name()}' comes out of "
                                           f"the diagram '{src.get_name()}'")
                return src, int(out)
        exported = [i for i in range(parent.num_input_ports())
                    if any(s is system and int(p) == index
                           for s, p in parent.GetInputPortLocators(InputPortIndex(i)))]
        if not exported:
            return None
        system, index = parent, exported[0]


def _evaluated(system, value):
    """The output of a one-input system at the input `value`."""
    context = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(context, value)
    return np.array(system.get_output_port(0).Eval(context), dtype=float)


class KernelBatch:
    """Runs of one fast-kernel diagram (module doc). BatchUnavailable where the diagram
    holds another system with dynamics or a log of its own, noise that is not a
    `noise_block` the batch can draw, an input of the kernel from outside it, or a kernel
    that checks its samples in Python (`BlockKernel.batch_refusal`)."""

    def __init__(self, diagram, logs):
        leaves = list(leaf_systems(diagram))
        kernels = [s for s in leaves if isinstance(s, BlockKernel)]
        if len(kernels) != 1:
            raise BatchUnavailable(f"a batch runs one fast kernel, the diagram has "
                                   f"{len(kernels)}")
        kernel = self.kernel = kernels[0]
        refusal = kernel.batch_refusal()
        if refusal:
            raise BatchUnavailable(f"'{kernel.get_name()}': {refusal}")
        self.diagram, self.logs = diagram, logs
        sources = [s for s in leaves if isinstance(s, RandomSource)]
        for s in leaves:
            if s is kernel or isinstance(s, RandomSource):
                continue
            if isinstance(s, VectorLogSink) or s.num_continuous_states() or \
                    s.num_discrete_state_groups() or s.num_abstract_states():
                raise BatchUnavailable(f"'{s.get_name()}' has dynamics or a log of its own")
        parents = _parents(diagram)
        # per kernel input, in its order: (size per block, entries per reference draw,
        # source index, sigma, bound; None for an input the kernel reads as zeros)
        self._inputs = []
        for name, size, step, port in kernel.batch_inputs():
            if port is None:
                self._inputs.append((size, step, None, None, None))
                continue
            if size == step:  # read as it is, not drawn (`BlockKernel`)
                raise BatchUnavailable(f"the kernel's input '{name}' comes from outside it")
            self._inputs.append((size, step, *self._noise_of(parents, kernel,
                                                             port.get_index(), sources)))
        self._sources = len(sources)
        self._check_seeds(sources)
        periods = set()
        self._channels = []
        for name, sink, columns, _ in logs.channels():
            source = getattr(sink, "source", None)
            if source is None or not kernel.logs_into(source[0]):
                raise BatchUnavailable(f"log channel '{name}' is not logged by the kernel")
            periods.add(source[1])
            self._channels.append((name, source[2], list(columns)))
        if len(periods) != 1:
            raise BatchUnavailable("a batch logs every channel at one period")
        self.log_period = periods.pop()
        self._observed = kernel.observables_port.size()

    @staticmethod
    def _noise_of(parents, kernel, index, sources):
        """(index among `sources`, sigma, bound) of the noise block feeding input
        `index` of the kernel."""
        clip = _feeding(parents, kernel, index)
        gain = _feeding(parents, clip[0], 0) if clip is not None else None
        source = _feeding(parents, gain[0], 0) if gain is not None else None
        if not (clip and isinstance(clip[0], Saturation) and gain
                and isinstance(gain[0], Gain) and source
                and isinstance(source[0], RandomSource)):
            raise BatchUnavailable(f"input '{kernel.get_input_port(index).get_name()}' of the "
                                   f"kernel is not fed by a noise block")
        n = kernel.get_input_port(index).size()
        sigma = _evaluated(gain[0], np.ones(n))
        upper, lower = _evaluated(clip[0], np.full(n, np.inf)), \
            _evaluated(clip[0], np.full(n, -np.inf))
        if not np.array_equal(lower, -upper):
            raise BatchUnavailable("a noise block's bounds are not symmetric")
        at = next(k for k, s in enumerate(sources) if s is source[0])
        return at, sigma, upper

    def _check_seeds(self, sources):
        """BatchUnavailable unless `SetRandomContext` seeds the sources the kernel reads
        as `source_seeds` says (nothing else in the diagram draws from the generator
        before them) and each draws a Gaussian row 0 as `gaussian_rows` does."""
        context = self.diagram.CreateDefaultContext()
        self.diagram.SetRandomContext(context, RandomGenerator(_CHECK_SEED))
        seeds = source_seeds(_CHECK_SEED, len(sources))
        for size, _, at, _, _ in self._inputs:
            if at is None:
                continue
            source = sources[at]
            drawn = source.get_output_port(0).Eval(source.GetMyContextFromRoot(context))
            mine = gaussian_rows(seeds[at], size, 1)
            if not np.array_equal(np.asarray(drawn), mine):
                raise BatchUnavailable(f"the noise of '{source.get_name()}' is not a "
                                       f"Gaussian stream the batch reproduces")

    def _noise(self, seed: int, blocks: int):
        """(the inputs' first draws, what priming reads; the rows `run_blocks` reads: row j
        block j's window of each input, `NoiseDraws`) of run `seed` over `blocks` blocks,
        the noise as the sources show it, zeros for an input the kernel does not read."""
        seeds = source_seeds(seed, self._sources)
        first, windows = [], []
        for size, step, at, sigma, bound in self._inputs:
            if at is None:
                first.append(np.zeros(size))
                windows.append(np.zeros((blocks, size)))
                continue
            stream = noise_stream(seeds[at], sigma, bound, blocks + 2)
            first.append(stream[:size])
            windows.append(stream[step:step + blocks * size].reshape(blocks, size))
        return first, np.ascontiguousarray(np.hstack(windows))

    def run_one(self, seed: int, start, duration: float, bounds=()) -> BatchRun:
        """Run `seed` from the kernel state `start` (its `initial_state`) for `duration` s
        (module doc), its logged samples checked as the run monitor checks them, with
        `bounds`, every `CHECK_BLOCKS` blocks: a run they stop ends there (its slot free
        for the next), its series up to the last sample computed."""
        kernel, kernels = self.kernel, self.kernel.kernels
        blocks = int(math.ceil(duration / (kernel.block * kernel.period))) + 1
        first, rows = self._noise(int(seed), blocks)
        s = np.array(start, dtype=float)
        for _ in range(2):  # as `prime_sample_holds` primes the holds
            s = kernels.prime(0.0, s, *first)
        log = np.zeros((self._observed, last_log_row(duration, self.log_period) + 1))
        checks = LoggedChecks([(name, log[entries], columns)
                               for name, entries, columns in self._channels], bounds,
                              period=self.log_period)
        j, count, failed, stop = 0, 0, -1, None
        while j >= 0 and stop is None:
            s, count, failed, j = kernels.run_blocks(s, j, j + CHECK_BLOCKS, float(duration),
                                                     rows, kernel.failed_index,
                                                     self.log_period, log, count)
            stop = checks.look(count)
        failed_at = None
        if failed >= 0:
            failed_at = (failed * kernel.block + kernel.failed_sample(s)) * kernel.period
        # laid out in memory as `Logs.collect` lays them out (a metric's sums then add in
        # the same order)
        times = np.arange(count) * self.log_period
        series = {name: Series(times, np.array(log[entries, :count]).T, columns)
                  for name, entries, columns in self._channels}
        return BatchRun(int(seed), series, failed_at, stop)

    def run(self, seeds, starts, duration: float, *, bounds=(),
            threads: int | None = None, reduce: Callable | None = None) -> list:
        """`run_one` for each seed and start (kernel states: one for all, or one per
        seed), on `threads` threads (default: one per core); the runs in the seeds' order.
        `bounds`: the scenario's, checked on each run's logged samples. `reduce(k, run)`:
        what to keep of run k (e.g. its metrics), taken on its thread as it ends, its logs
        then dropped (a batch of many runs keeps only what it is asked for); the list then
        holds these."""
        seeds = [int(s) for s in seeds]
        size = self.kernel.state_size
        starts = np.asarray(starts, dtype=float)
        starts = np.broadcast_to(starts, (len(seeds), size)) if starts.ndim == 1 else starts
        if starts.shape != (len(seeds), size):
            raise ValueError(f"starts must be one kernel state ({size}) or one per seed "
                             f"({len(seeds)}, {size}), got {starts.shape}")
        threads = threads or os.cpu_count() or 1

        def one(k):
            run = self.run_one(seeds[k], starts[k], duration, bounds)
            return run if reduce is None else reduce(k, run)

        if threads == 1 or len(seeds) == 1:
            return [one(k) for k in range(len(seeds))]
        with ThreadPoolExecutor(threads) as pool:
            return list(pool.map(one, range(len(seeds))))
