"""The fast engine: a vehicle's sampled inner loop as one float-only LeafSystem whose
updates run in numba kernels generated from the scalar-generic systems.

The reference engine's inner loop is a sampled-data system: at every sample t_m (1 kHz)
the IMU hold takes the true state, the reference hold the attitude reference, the command
hold (u_t, tau) the controller's output on the previous samples, and the noise hold its
next sample; between samples the vehicle's continuous core (allocation, motors, input
map, rigid body) integrates with the command held. `SampledInnerLoop` is the same system
with the core integrated by classical Runge-Kutta steps (RK4; one per sample, two with
motor dynamics, more where the body turns by more than 0.05 rad in one), and `BLOCK`
(100) samples computed in one event, the outer loop (100 Hz, fused into the kernel)
updated inside it every ten (a loop whose outer loop's command arrives on the input
computes one outer period, ten samples, per event):

    at t = 0                keep the outer loop's command as sample 0 sees it (after the
                            outer loop's initialisation; an outer loop on the input)
    at t = NB T j + T / 2   for m = NB j ... NB j + NB - 1 (t_m = m T, NB samples):
                              (every tenth m: the outer loop's update from the IPS sample
                              of x(t_m), or the input's command)
                              command_m <- (u_t, law(imu_{m-1} (+) noise_{m-1}, ref_{m-1}))
                              imu_m <- state(x(t_m)), ref_m <- reference(t_m)
                              x(t_{m+1}) <- RK4 over [t_m, t_{m+1}] with command_m held

The outer loop updates 0.1 ms after its IPS sample, so the sample of an outer update takes
the command of the update before and the nine after it the new one; the half-sample offset
puts the block after an input command's update. Drake's random sources draw (an
unrestricted update) before the discrete updates of the same instant, so all samples of
a block take their noise from the block drawn at its start
(`cvdrake.diagrams.sensors.noise_block`, in blocks as long as the kernel's: a seed draws
the same samples in any blocks), sample NB j + k its entry k. The state keeps the
block's start time, x at its NB + 1 sample times, the holds of its NB samples and each
outer update's command and measurement, so every output at a sample time t_m (where Drake
logs, before that instant's updates) is what the reference shows there: the true state
x(t_m), the holds of sample m - 1. The kernel logs its own ports there (`KernelLog`).

Every formula (core dynamics and outputs, allocation, IMU rotation noise, law, attitude
reference, an outer loop's carried reference) comes from the reference systems' symbolic
forms (`cvdrake.compiled.symbolic_form` -> `cvdrake.kernels`); the code here only wires
them in the order the reference diagram's holds sample. Noise comes from the same seeded
`RandomSource`s as in the reference engine, created in the same order.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from cvdrake.compiled import symbolic_form
from cvdrake.controllers.position import COMMAND_SIZE, carried_reference, thrust_alignment
from cvdrake.kernels import glue_sources, kernel_module, warm_up
from cvdrake.references import AttitudeReference, ReferenceSpec
from cvdrake.sampled import REFINE, SOURCES, Layout, last_log_row, samples_in
from cvdrake.sensors import IMU_PERIOD, IPS_PERIOD, RotationNoise
from cvdrake.diagrams.config import first_line
from cvdrake.diagrams.monitor import BlowUp

__all__ = ["SampledInnerLoop", "InnerLoopKernel", "add_fast_inner_loop", "check_log_period",
           "on_engine",
           "export_observables", "fast_symbolic_form", "fine_trace", "kernel_blow_up",
           "kernel_law_stop", "note_line",
           "FINE_STEPS",
           "CompiledDiscreteSystem", "FastOuterLoop", "FastEngineUnavailable", "ENGINES",
           "sample_substeps", "motor_lags", "allocation_function",
           "vehicle_functions", "law_function",
           "fused_outer_functions",
           "BlockKernel", "block_inputs", "KernelLog", "KernelLogSink", "KernelRun", "NoiseDraws",
           "BLOCK", "IPS_SAMPLES", "COMMAND_CONSTANTS"]

ENGINES = ("fast", "reference")
COMMAND_CONSTANTS = {"NCMD": COMMAND_SIZE, "OUTER_POINT": 1 + COMMAND_SIZE + 6}
"""The glue's sizes of an outer loop's command and of the point its update reads
([t, command, position, velocity], then the trajectory and the gains)."""


def kept_layout(updates: int) -> Layout:
    """What a block keeps after its samples: the command held for the next block's first
    sample, the sample that blew up (NB: none), and for each of its `updates` outer-loop
    updates the command after it and the IPS measurement it used."""
    return Layout([("K_CMD", COMMAND_SIZE), ("K_FAILED", 1),
                   ("K_UPDATED", COMMAND_SIZE * updates),
                   ("K_MEASURED", 6 * updates)])


# a noise a block kernel reads: (entries per draw, whether drawn per 1 ms sample (else per
# IPS sample)); a reference source draws every IPS_PERIOD
_NOISES = {"imu": (6, True), "gyro_bias": (3, True), "motor_speeds": (4, True),
           "ips": (9, False)}


def block_inputs(block: int, inputs: dict) -> dict:
    """{port: (size per block, entries per reference draw)} (`BlockKernel`) of a kernel of
    `block` 1 kHz samples per event whose `inputs` ({port: a noise of `_NOISES`, or the
    size of an input read as it is}, in its argument order) are these."""
    out = {}
    for port, what in inputs.items():
        if isinstance(what, int):
            out[port] = (what, what)
            continue
        entries, per_sample = _NOISES[what]
        draws = block if per_sample else block // IPS_SAMPLES
        out[port] = (entries * draws, entries * (IPS_SAMPLES if per_sample else 1))
    return out


def _sample_layout(filter_size: int, law_state_size: int) -> Layout:
    """One sample's holds: the true state, the reference, the command, the IMU noise, the
    gyro bias, the attitude filter's state (`filter_size`: 0 without a filter), the law's
    state after the sample (`law_state_size`: 0 for a law without) and det B of the law
    that made the command (a law that shows it, `CHECK_DET`)."""
    return Layout([("R_IMU", 18), ("R_REF", 15), ("R_CMD", 4), ("R_NOISE", 6),
                   ("R_BIAS", 3), ("R_FILTER", filter_size),
                   ("R_LAW_STATE", law_state_size), ("R_DET", 1)])


_FILTER_GAINS = ("k_P", "k_I", "gyro_sigma", "attitude_sigma", "bias_walk")
_ONCE = 1e12  # s: the period of an event that happens at t = 0 only
BLOCK = 100  # samples per event of an inner loop whose outer loop (if any) runs inside
IPS_SAMPLES = round(IPS_PERIOD / IMU_PERIOD)  # samples per IPS sample: an outer-loop
# update, a reference noise draw
MAX_TURN_PER_STEP = 0.05  # rad: a body faster than this per RK4 step takes more steps
MAX_SUBSTEPS = 256  # RK4 steps per sample at most (12800 rad/s at 1 kHz); beyond them the
# run monitor's check of the attitude stops a run whose rotation the steps lose
# an outer loop's numbers, kernel inputs: gains, the integral's bound, mass, gravity,
# heading, and in path following the speed, height and the path's closed-form numbers
_OUTER_GAINS = ("k_x", "k_v", "k_i", "integral_limit", "k_t", "k_s", "k_z", "m", "g",
                "heading", "speed", "height_z", "path_numbers")


def note_line(err) -> str:
    """An error's first line for a one-line engine note."""
    return first_line(err, 160)


FINE_STEPS = 1000  # RK4 steps over a sample that blew up (`fine_trace`)


def fine_trace(step, t: float, x, span: float, steps: int = FINE_STEPS) -> list:
    """(t, x) pairs [s, state] from (t, x) over `span` s by `step(t, x, h)` -> x(t + h):
    `steps` equal steps, one that comes out non-finite retried at half its length (down to
    span * 1e-12); ends at the last finite state, after 4 `steps` at most. What a
    sample that blew up passed through on its way (`cvdrake.diagrams.monitor.BlowUp`)."""
    x = np.array(x, dtype=float)
    trace = [(float(t), x)]
    end, h, floor = t + span, span / steps, span * 1e-12
    while t < end - floor and len(trace) <= 4 * steps:
        dt = min(h, end - t)
        with np.errstate(over="ignore", invalid="ignore"):  # the overflow it looks for
            y = np.asarray(step(t, x, dt), dtype=float)
        if np.all(np.isfinite(y)):
            t, x = t + dt, y
            trace.append((float(t), x))
        elif h > floor:
            h *= 0.5
        else:
            break
    return trace


def _shown(kernel, state_index, s, slots):
    """show(root_context, t, x) of a kernel's trace: the time and `s` with x in every
    slice of `slots` (where the state's samples sit)."""
    def show(root_context, t_shown, x_shown):
        shown = s.copy()
        for slot in slots:
            shown[slot] = x_shown
        root_context.SetTime(t_shown)
        kernel.GetMyMutableContextFromRoot(root_context).SetDiscreteState(state_index, shown)
    return show


def kernel_blow_up(kernel, state_index, s, slots, samples, step, t, span, whose) -> BlowUp:
    """The BlowUp of a fast kernel (a LeafSystem whose discrete state `state_index` came
    out as `s`) whose state from the last of `samples` ((t, x) pairs, the samples before
    it first) at t over `span` s came out non-finite: the trace is `samples` and that
    stretch re-integrated finely by `step(t, x, h)`; a point is shown as the time and `s`
    with its x in every slice of `slots` (where the state's samples sit). `whose`: "the
    vehicle's", "the car's", for the message."""
    trace = list(samples[:-1]) + fine_trace(step, t, samples[-1][1], span)
    end = t + span
    return BlowUp(f"{whose} state became non-finite at t = {end:.6g} s", time=end,
                  trace=trace, show=_shown(kernel, state_index, s, slots))


def kernel_law_stop(kernel, state_index, s, slots, samples, err) -> BlowUp:
    """A fast kernel's law refused the last of `samples` ((t, x) pairs of its block, in
    order) with the ValueError `err` (its reference's own check): as a BlowUp whose trace
    is those samples, so that the run's bounds read them first, as the reference engine's
    monitor does between its steps (a bound crossed on the way: diverged; else `err`'s
    line, at its instant)."""
    return BlowUp(str(err).splitlines()[0], time=getattr(err, "event_time", samples[-1][0]),
                  trace=samples, show=_shown(kernel, state_index, s, slots))


class KernelLog:
    """A fast kernel's log of its observables: rows at the multiples of each period a
    channel asks for (`channel`), computed by `rows_at(times, s)` ((k, n): one column per
    time) from the kernel state `s` that holds those instants, as the kernel moves on
    (`until`). The instants and values of a Drake LogVectorOutput of the same port at the
    same period, without a Drake event of its own; `cvdrake.diagrams.timeseries.Logs`
    logs a kernel's ports with it. One simulation at a time: `reset` at its start."""

    def __init__(self, rows_at):
        self._rows_at = rows_at
        self._logs = {}  # period -> [count, times (capacity), rows (k, capacity)]
        self._done = -math.inf  # the time up to which every period is logged

    def channel(self, start: int, size: int, period: float, state_of) -> "KernelLogSink":
        """A sink of entries start ... start + size - 1 every `period` s; `state_of(root
        context)` -> (time, the kernel's state) for a look at the log mid-run."""
        self._logs.setdefault(float(period), [0, np.zeros(0), None])
        return KernelLogSink(self, float(period), slice(start, start + size), state_of)

    def reset(self):
        """Forget every logged sample (a new simulation from the start)."""
        for entry in self._logs.values():
            entry[0] = 0
        self._done = -math.inf

    @property
    def logged_until(self) -> float:
        """The time [s] up to which every instant is logged."""
        return self._done

    def until(self, t: float, s):
        """Log every instant up to `t` (included) from `s`, the state that holds the
        instants since the last call."""
        if t <= self._done:
            return
        self._done = t
        for period, entry in self._logs.items():
            count = entry[0]
            last = last_log_row(t, period)
            if last < count:
                continue
            times = np.arange(count, last + 1) * period
            rows = self._rows_at(times, s)
            if entry[2] is None or entry[1].size < last + 1:
                capacity = max(2 * entry[1].size, last + 1, 64)
                grown_t, grown = np.zeros(capacity), np.zeros((rows.shape[0], capacity))
                grown_t[:count] = entry[1][:count]
                if entry[2] is not None:
                    grown[:, :count] = entry[2][:, :count]
                entry[1], entry[2] = grown_t, grown
            entry[1][count:last + 1] = times
            entry[2][:, count:last + 1] = rows
            entry[0] = last + 1

    def rows(self, period: float):
        """(times (n,), rows (k, n)) logged every `period` s so far (views)."""
        count, times, rows = self._logs[period]
        if rows is None:
            return times[:0], np.zeros((0, 0))
        return times[:count], rows[:, :count]


class KernelLogSink:
    """One channel of a `KernelLog`, with the part of a Drake LogVectorOutput's interface
    a run reads: `FindLog(root_context)` -> the log up to the context's time, with
    `num_samples()`, `sample_times()` (n,) and `data()` (size, n). `samples_only`: the
    kernel's outputs are exact at the sample times only (the run monitor looks at the
    logged samples, not between them)."""

    samples_only = True

    def __init__(self, log: KernelLog, period: float, entries: slice, state_of):
        self._log, self._period, self._entries, self._state_of = log, period, entries, state_of

    @property
    def source(self) -> tuple:
        """(the KernelLog, its period [s], the entries of the observables it logs)."""
        return self._log, self._period, self._entries

    def FindLog(self, root_context):
        """This sink, its samples brought up to the context's time (the VectorLogSink way)."""
        if root_context.get_time() > self._log.logged_until:
            self._log.until(*self._state_of(root_context))
        return self

    def num_samples(self) -> int:
        """The number of logged samples."""
        return self._log.rows(self._period)[0].size

    def sample_times(self):
        """The sample times [s] (N,)."""
        return self._log.rows(self._period)[0]

    def data(self):
        """The logged values, one column per sample (size, N)."""
        rows = self._log.rows(self._period)[1]
        return rows[self._entries] if rows.size else np.zeros((self._entries.stop
                                                               - self._entries.start, 0))


class KernelRun:
    """What a fast kernel (a LeafSystem with `_state_index`, its observables on the output
    `observables_port`, `block` samples of `period` s per event) keeps of the run it is
    in: the log of its own ports (`KernelLog`; it calls `_declare_kernel_log(rows_at)`
    once built, `_log_until(t, s)` at each update before it moves its state on (with the
    state it leaves), and `_log_reset()` where a run starts) and the run's end
    (`set_run_end`, from `cvdrake.diagrams.simulation.simulate`): a block computes the
    samples before it only (`_samples_in`), so nothing after the end (a blow-up the
    reference never reaches) is computed or reported."""

    _run_end = math.inf

    def _declare_kernel_log(self, rows_at):
        self._kernel_log = KernelLog(rows_at)

    def set_run_end(self, t_end: float):
        """The run ends at `t_end` [s] (inf: no end set)."""
        self._run_end = float(t_end)

    def _samples_in(self, j: int) -> int:
        """How many samples of block j start before the run's end."""
        return samples_in(self._run_end, j, self.block, self.period)

    def log_channel(self, port_index: int, start: int, size: int, period: float):
        """A `KernelLogSink` of entries start ... start + size - 1 of the output
        `port_index` every `period` s, or None for a port that is not the observables."""
        if port_index != self.observables_port.get_index():
            return None

        def state_of(root_context):
            ctx = self.GetMyContextFromRoot(root_context)
            return ctx.get_time(), ctx.get_discrete_state(self._state_index).get_value()
        return self._kernel_log.channel(start, size, period, state_of)

    def logs_into(self, log: KernelLog) -> bool:
        """Whether `log` is the kernel's own log."""
        return log is self._kernel_log

    def _log_until(self, t: float, s):
        self._kernel_log.until(t, s)

    def _log_reset(self):
        self._kernel_log.reset()


class NoiseDraws:
    """What a fast kernel needs whose noise inputs come in blocks longer than the
    reference's draws (one per 10 ms): the reference's sample m reads the draw its source
    made at the start of its own 10 ms, the entries one draw on from those of a source that
    draws a kernel's block at a time. So a block reads the draws the inputs showed at the
    last block from one reference draw on, then the first reference draw of the current
    ones (`_shifted`); the same seed gives the reference's samples. The last draws are a
    discrete state of their own, declared by `_declare_noise_draws`."""

    def _declare_noise_draws(self, steps):
        """`steps`: (entries per block, entries per reference draw) of each noise input, in
        the kernel's order (0 entries: not read)."""
        self._draw_slices, at = [], 0
        for size, step in steps:
            self._draw_slices.append((slice(at, at + size), step))
            at += size
        self._draws_index = self.DeclareDiscreteState(BasicVector(np.zeros(at))) \
            if at else None

    def _shifted(self, context, draws) -> list:
        """The samples of the block from the `draws` the inputs show now."""
        if self._draws_index is None:
            return list(draws)
        last = context.get_discrete_state(self._draws_index).get_value()
        return [now if kept.stop == kept.start or now.size == step
                else np.concatenate((last[kept][step:], now[:step]))
                for (kept, step), now in zip(self._draw_slices, draws)]

    def _draws_vector(self, draws):
        out = np.empty(self._draw_slices[-1][0].stop)
        for (kept, _), now in zip(self._draw_slices, draws):
            if kept.stop > kept.start:
                out[kept] = now
        return out

    def _keep_draws(self, discrete_state, draws):
        """Keep the `draws` the inputs show for the next block."""
        if self._draws_index is not None:
            discrete_state.get_mutable_vector(self._draws_index).set_value(
                self._draws_vector(draws))

    def _prime_draws(self, context, draws):
        """Keep the sources' first `draws` (what the holds are primed with)."""
        if self._draws_index is not None:
            context.SetDiscreteState(self._draws_index, self._draws_vector(draws))


class FastEngineUnavailable(ValueError):
    """The fast engine cannot run this configuration (the message says why); the
    reference engine can."""


def fast_symbolic_form(part, system, **kwargs):
    """`symbolic_form(system, **kwargs)`, or FastEngineUnavailable naming the `part` of
    the loop that has none."""
    try:
        return symbolic_form(system, **kwargs)
    except (TypeError, ValueError, RuntimeError) as err:
        raise FastEngineUnavailable(f"the {part} has no symbolic form for the fast engine "
                                    f"({note_line(err)})") from None


# --- kernel glue: numba-compatible; the inner loop compiles it once for every structure
# (`cvdrake.kernels.SharedGlue`: the generated formulas and the constants below are its
# data, but for `_STRUCTURE`), the chapter-4 and chapter-5 kernels into their own ---------
# Generated: core_rhs(z), core_state(z), core_outputs(z) with z = [t, x (NC), w (NW)];
# allocate([t, u_rb (4), its numbers (NP_ALLOC, at ALLOC_AT)]) -> w;
# measure([t, R (9), n (3)]) -> R_measured (9);
# law([t, its state (NLS), R (9), Omega (3), reference (15), gains]) -> [tau (3), V] and,
# for a law with state, law_update(same point) -> its state after the sample;
# reference([t, its numbers]) -> 15 (own reference) or carried([t, command (NCMD)]) -> 15
# (outer loop).
# State: [T0, x at T0 + k T (k = 0..NB, NC each), NB records (RECORD each, the
#         layout `_sample_layout`),
#         command kept for the first sample of the next block (NCMD), the sample whose
#         state came out non-finite (NB: none; the samples after it hold its state),
#         the command after this block's outer update and the IPS measurement it used
#         (NCMD + 6, with a fused outer loop),
#         the parameters P: the gains (NP_LAW of the law, NP_OUTER of a fused outer
#         loop), the trajectory's numbers (NP_TRAJ, at TRAJ_AT), the own attitude
#         reference's (NP_REF, at REF_AT), the core's numeric
#         parameters (NP_CORE, at CORE_AT), the attitude
#         filter's (NP_FILTER, at FILTER_AT), the allocation's (NP_ALLOC, at ALLOC_AT),
#         the law's least |det B| (MIN_DET_AT), the gyro bias's walk per sample (walk
#         sqrt(T), at BIAS_STEP_AT), the held thrust of a loop without an outer loop (1,
#         at THRUST_AT), the thrust projection's switch (1, at PROJECTION_AT), the RK4
#         steps per sample (at SUBSTEPS_AT) and the motors' time
#         constant (at LAG_TAU_AT: their NLAG speeds, from LAG_AT on in x, are first-order
#         lags `rk4_lagged` takes exactly)].
# law(...) -> [tau (3), V, the law's SHOWN_OUTPUTS (NSHOWN), det B at DET_AT among them
# where it shows it (CHECK_DET: a sample whose |det B| falls below P[MIN_DET_AT] stops)].
# With an attitude filter (ESTIMATOR 2), filter_posterior([t, its state (NF), the
# measured rates (3), the measured attitude (9), its gains]) -> its state after the
# sample.
# The generated core functions take [t, x (NC), w (NW), the core's parameters].
# A fused outer loop adds outer_update([t, command (NCMD), position, velocity (6),
# trajectory (NT = 15, tracking; 0, path following), gains]) -> command (NCMD),
# trajectory([t, its numbers]) -> 15 (tracking) and path_errors(same point) -> 3 (path
# following).

def core_input(t, command, P):
    if ALLOCATION_OUTSIDE_CORE:
        a = np.empty(5 + NP_ALLOC)
        a[0] = t
        a[1:5] = command
        a[5:] = P[ALLOC_AT:ALLOC_AT + NP_ALLOC]
        return allocate(a)
    return command.copy()


def core_point(t, x, w, P):
    z = np.empty(1 + NC + NW + NP_CORE)
    z[0] = t
    z[1:1 + NC] = x
    z[1 + NC:1 + NC + NW] = w
    z[1 + NC + NW:] = P[CORE_AT:CORE_AT + NP_CORE]
    return z


def rate(t, x, z, P):
    """x' at (t, x) under the held input: `z` is the sample's `core_point`, whose t and x
    each call overwrites (its held input and the core's numbers stay)."""
    z[0] = t
    z[1:1 + NC] = x
    return core_rhs(z)


def substep(t, x, w, h, P):
    if NLAG:  # the motors' lags exactly (their targets are held over a sample)
        return rk4_lagged(t, x, w, h, P)
    return rk4(t, x, w, h, P)


def measured_imu(t, record, P):
    """What the IMU reads at the sample of `record`: R_m (9) rotated by the angle noise,
    the rates (3) plus their noise and the gyro bias."""
    m = np.empty(13)
    m[0] = t
    m[1:10] = record[R_IMU:R_IMU + 9]
    m[10:13] = record[R_NOISE + 3:R_NOISE + 6]
    out = np.empty(12)
    out[0:9] = measure(m)
    out[9:12] = (record[R_IMU + 9:R_IMU + 12] + record[R_NOISE:R_NOISE + 3]
                 + record[R_BIAS:R_BIAS + 3])
    return out


def posterior(t, record, imu, P):
    """The attitude filter's state after the sample of `record`, read by the IMU as `imu`
    (`measured_imu`), from the state it had before (stored in the record)."""
    z = np.empty(1 + NF + 12 + NP_FILTER)
    z[0] = t
    z[1:1 + NF] = record[R_FILTER:R_FILTER + NF]
    z[1 + NF:4 + NF] = imu[9:12]
    z[4 + NF:13 + NF] = imu[0:9]
    z[13 + NF:] = P[FILTER_AT:FILTER_AT + NP_FILTER]
    return filter_posterior(z)


def estimate_read(post):
    """(R (9), Omega (3)) a law reads off a filter's state: R_hat and the rates less the
    estimated bias."""
    out = np.empty(12)
    out[0:9] = post[0:9]
    out[9:12] = post[12:15] - post[9:12]
    return out


def law_input(t, record, P):
    """(R (9), Omega (3)) the law reads at the sample of `record`: the IMU's reading, the
    true state (ESTIMATOR 1) or the filter's estimate (ESTIMATOR 2, `estimate_read`)."""
    if ESTIMATOR == 1:
        return record[R_IMU:R_IMU + 12].copy()
    imu = measured_imu(t, record, P)
    if ESTIMATOR == 2:
        return estimate_read(posterior(t, record, imu, P))
    return imu


def law_point(t, read, record, P):
    """The law's point at the sample of `record`: its state there, (R, Omega) = `read`,
    the reference, the gains."""
    z = np.empty(28 + NLS + NP_LAW)
    z[0] = t
    z[1:1 + NLS] = record[R_LAW_STATE:R_LAW_STATE + NLS]
    z[1 + NLS:13 + NLS] = read
    z[13 + NLS:28 + NLS] = record[R_REF:R_REF + 15]
    z[28 + NLS:] = P[0:NP_LAW]
    return z


def law_at(t, read, record, P):
    """The law's outputs at the sample of `record`, reading (R, Omega) = `read`."""
    return law(law_point(t, read, record, P))


def controller(t, record, P):
    return law_at(t, law_input(t, record, P), record, P)


def held_thrust(command, read, record, P):
    """The thrust of a sample: the loop's own (P[THRUST_AT]) without an outer loop, else the
    outer loop's u_t, where P[PROJECTION_AT] is 1 projected on the body's thrust axis
    (`ThrustProjection`: R_d e3 . R e3, R the attitude the law reads in `read`, R_d the
    reference in `record`)."""
    if not HAS_OUTER_LOOP:
        return P[THRUST_AT]
    if P[PROJECTION_AT] == 0.0:
        return command[0]
    return command[0] * thrust_alignment(read, record[R_REF:R_REF + 15])


def sampled_reference(t, command, P):
    if HAS_OUTER_LOOP:
        z = np.empty(1 + NCMD)
        z[0] = t
        z[1:] = command
        return carried(z)
    z = np.empty(1 + NP_REF)
    z[0] = t
    z[1:] = P[REF_AT:REF_AT + NP_REF]
    return reference(z)


def block_noise(block, k):
    if HAS_NOISE:
        return block[6 * k:6 * k + 6].copy()
    return np.zeros(6)


def bias_white(block, k):
    return block[3 * k:3 * k + 3].copy()


def sample_update(t, x, previous, noise, white, command, P):
    record = np.empty(RECORD)
    # the gyro bias walks at every sample after t = 0; the filter stores its estimate
    # then (at t = 0 its input already shows sample 0, which the next sample reads)
    later = t > 0.5 * PERIOD
    record[R_BIAS:R_BIAS + 3] = previous[R_BIAS:R_BIAS + 3]
    if later:
        record[R_BIAS:R_BIAS + 3] += P[BIAS_STEP_AT] * white
    if ESTIMATOR == 2:  # the estimate the law reads is the state the filter stores
        post = posterior(t, previous, measured_imu(t, previous, P), P)
        record[R_FILTER:R_FILTER + NF] = post if later else previous[R_FILTER:R_FILTER + NF]
        read = estimate_read(post)
    else:
        read = law_input(t, previous, P)
    point = law_point(t, read, previous, P)
    c = law(point)
    if NLS:  # the law's state after this sample, from the same point as its torque
        record[R_LAW_STATE:R_LAW_STATE + NLS] = law_update(point)
    record[R_CMD] = held_thrust(command, read, previous, P)
    record[R_CMD + 1:R_CMD + 4] = c[0:3]
    record[R_DET] = c[DET_AT] if CHECK_DET else 1.0
    z = core_point(t, x, core_input(t, record[R_CMD:R_CMD + 4], P), P)
    record[R_IMU:R_IMU + 18] = core_state(z)
    record[R_REF:R_REF + 15] = sampled_reference(t, command, P)
    record[R_NOISE:R_NOISE + 6] = noise
    # the RK4 steps' held input is the sample's core point (`rate`)
    return record, advance(t, x, z, PERIOD, rotation_substeps(record[R_IMU + 9:R_IMU + 12], P),
                           P)


def rotation_substeps(omega, P):
    """RK4 steps over one sample: P[SUBSTEPS_AT], more where the body would turn by more
    than MAX_TURN rad in one of them (RK4's error on a rotation grows with the fifth power
    of the turn per step), at most MAX_SUBSTEPS."""
    rate = math.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2])
    if not rate * PERIOD < MAX_TURN * MAX_SUBSTEPS:
        return MAX_SUBSTEPS
    return max(int(P[SUBSTEPS_AT]), int(math.ceil(rate * PERIOD / MAX_TURN)))


def keep(s, command):
    out = s.copy()
    out[KEPT + K_CMD:KEPT + K_CMD + NCMD] = command
    return out


def outer_point(t, command, measured, P):
    z = np.empty(OUTER_POINT + NT + NP_OUTER)
    z[0] = t
    z[1:1 + NCMD] = command
    z[1 + NCMD:OUTER_POINT] = measured
    if NT:
        tz = np.empty(1 + NP_TRAJ)
        tz[0] = t
        tz[1:] = P[TRAJ_AT:TRAJ_AT + NP_TRAJ]
        z[OUTER_POINT:OUTER_POINT + NT] = trajectory(tz)
    z[OUTER_POINT + NT:] = P[NP_LAW:NP_LAW + NP_OUTER]
    return z


def outer_command(t, previous, measured, P):
    return outer_update(outer_point(t, previous, measured, P))


def block_outer_update(t, i, previous, out, x, ips_noise, P):
    """The fused outer loop's update i of a block, between the samples at t and t + T,
    from the IPS sample at t (x then, plus the noise drawn then: entries 9 i ... 9 i + 5 of
    `ips_noise`) and the `previous` command: the new command (kept in `out` with the
    measurement it used)."""
    measured = core_state(core_point(t, x, np.zeros(NW), P))[12:18] \
        + ips_noise[9 * i:9 * i + 6]
    command = outer_command(t + OUTER_OFFSET, previous, measured, P)
    out[KEPT + K_UPDATED + NCMD * i:KEPT + K_UPDATED + NCMD * (i + 1)] = command
    out[KEPT + K_MEASURED + 6 * i:KEPT + K_MEASURED + 6 * i + 6] = measured
    return command


def block_step(j, count, s, block, bias_block, command, ips_noise):
    out = s.copy()
    P = s[PARAMETERS:]
    out[0] = j * NB * PERIOD
    xs, records, kept = 1, RECORDS, KEPT
    x = s[xs + NB * NC:xs + (NB + 1) * NC].copy()
    previous = s[records + (NB - 1) * RECORD:records + NB * RECORD].copy()
    out[xs:xs + NC] = x
    current = s[kept + K_CMD:kept + K_CMD + NCMD].copy()
    for k in range(count):  # the block's samples up to the run's end
        t = (j * NB + k) * PERIOD
        # the sample of an outer update (every NO samples) takes the command held before
        # it; the samples after it the new one (the input's, without a fused outer loop)
        used = current
        if k % NO == 0:
            current = block_outer_update(t, k // NO, current, out, x, ips_noise, P) \
                if FUSED_OUTER_LOOP else command
        noise = block_noise(block, k)
        record, x_next = sample_update(t, x, previous, noise, bias_white(bias_block, k),
                                       used, P)
        if not (np.all(np.isfinite(x_next)) and abs(record[R_DET]) >= P[MIN_DET_AT]):
            # the loop blew up, or its law met a state where it is singular: keep sample
            # k's record, hold its state and name it
            for rest in range(k, NB):
                out[records + rest * RECORD:records + (rest + 1) * RECORD] = record
                out[xs + (rest + 1) * NC:xs + (rest + 2) * NC] = x
            out[kept + K_FAILED] = k
            return out
        x = x_next
        out[records + k * RECORD:records + (k + 1) * RECORD] = record
        out[xs + (k + 1) * NC:xs + (k + 2) * NC] = x
        previous = record
    out[kept + K_CMD:kept + K_CMD + NCMD] = current  # still held at the next block's first sample
    out[kept + K_FAILED] = NB
    return out


def prime_outer_loop(t, out, state, ips_noise, P):
    """The fused outer loop primed at t on the true `state` (18): the holds start from the
    command for it (`set_initial_command`), which this returns; the loop's initialisation
    update then takes the first IPS measurement (kept in `out`, with its command, as the
    last update of the block before t)."""
    command = outer_command(t, np.zeros(NCMD), state[12:18].copy(), P)
    measured = state[12:18] + ips_noise[0:6]
    first = outer_command(t, command, measured, P)
    out[KEPT + K_CMD:KEPT + K_CMD + NCMD] = first
    last = NU - 1
    out[KEPT + K_UPDATED + NCMD * last:KEPT + K_UPDATED + NCMD * (last + 1)] = first
    out[KEPT + K_MEASURED + 6 * last:KEPT + K_MEASURED + 6 * last + 6] = measured
    return command


def prime(t, s, block, bias_block, command, ips_noise):
    """The holds primed at t with the samples of the current state (the inputs as
    `block_step` takes them; the gyro bias's walk starts with the first sample)."""
    out = s.copy()
    P = s[PARAMETERS:]
    xs, records = 1, RECORDS
    x = s[xs + NB * NC:xs + (NB + 1) * NC].copy()
    out[0] = t - NB * PERIOD
    record = s[records + (NB - 1) * RECORD:records + NB * RECORD].copy()  # bias, filter
    record[R_IMU:R_IMU + 18] = core_state(core_point(t, x, np.zeros(NW), P))
    if FUSED_OUTER_LOOP:
        command = prime_outer_loop(t, out, record[R_IMU:R_IMU + 18], ips_noise, P)
    record[R_REF:R_REF + 15] = sampled_reference(t, command, P)
    record[R_NOISE:R_NOISE + 6] = block_noise(block, 0)
    read = law_input(t, record, P)
    c = law_at(t, read, record, P)
    record[R_CMD] = held_thrust(command, read, record, P)
    record[R_CMD + 1:R_CMD + 4] = c[0:3]
    record[R_DET] = c[DET_AT] if CHECK_DET else 1.0
    for k in range(NB):
        out[records + k * RECORD:records + (k + 1) * RECORD] = record
        out[xs + k * NC:xs + (k + 1) * NC] = x
    return out


def sample_index(t, s):
    return min(NB, max(0, int(round((t - s[0]) / PERIOD))))


def hold_index(t, s):
    return min(NB - 1, max(0, int(math.ceil((t - s[0]) / PERIOD - 1e-6)) - 1))


def state_at(t, s):
    m = sample_index(t, s)
    return core_state(core_point(t, s[1 + m * NC:1 + (m + 1) * NC].copy(), np.zeros(NW),
                                 s[PARAMETERS:]))


def record_at(t, s):
    k = RECORDS + hold_index(t, s) * RECORD
    return s[k:k + RECORD].copy()


def outer_index(t, s):
    """The block's last outer update at or before t (-1: none yet)."""
    return min(NU - 1, int(math.floor((t - s[0] - OUTER_OFFSET) / (NO * PERIOD))))


def command_at(t, s):
    i = outer_index(t, s)
    if i >= 0:
        return s[KEPT + K_UPDATED + NCMD * i:KEPT + K_UPDATED + NCMD * (i + 1)].copy()
    return s[KEPT + K_CMD:KEPT + K_CMD + NCMD].copy()


def outer_outputs_at(t, s):
    out = np.empty(NOUTER)
    c = command_at(t, s)
    out[0:NCMD] = c
    out[NCMD] = c[0]
    z = np.empty(1 + NCMD)
    z[0] = t
    z[1:] = c
    out[NCMD + 1:NCMD + 16] = carried(z)
    i = max(0, outer_index(t, s))
    point = outer_point(t, c, s[KEPT + K_MEASURED + 6 * i:KEPT + K_MEASURED + 6 * i + 6].copy(),
                        s[PARAMETERS:])
    if NT:
        out[NCMD + 16:NCMD + 16 + NT] = point[OUTER_POINT:OUTER_POINT + NT]
    if PATH_ERRORS:
        out[NCMD + 16 + NT:NCMD + 19 + NT] = path_errors(point)
    return out


def observables_at(t, s):
    record = record_at(t, s)
    core = outputs_at(t, s)
    out = np.empty(NOBSERVED)
    out[0:18] = state_at(t, s)
    out[18:22] = record[R_CMD:R_CMD + 4]
    out[22:25] = record[R_CMD + 1:R_CMD + 4]
    P = s[PARAMETERS:]
    if ESTIMATOR == 2:  # the estimate, the reading it came from and the law's output on it
        imu = measured_imu(t, record, P)
        post = posterior(t, record, imu, P)
        c = law_at(t, estimate_read(post), record, P)
    else:
        c = controller(t, record, P)
    out[25] = c[3]
    k = 26
    if not HAS_OUTER_LOOP:
        out[k:k + 15] = reference_at(t, s[PARAMETERS:])
        k += 15
    out[k:k + core.size] = core
    k += core.size
    if FUSED_OUTER_LOOP:
        out[k:k + NOUTER] = outer_outputs_at(t, s)
        k += NOUTER
    if ESTIMATOR == 2:
        out[k:k + 12] = post[0:12]
        out[k + 12:k + 21] = imu[0:9]
        out[k + 21:k + 30] = record[R_IMU:R_IMU + 9]
        k += 30
    out[k:k + NSHOWN] = c[4:4 + NSHOWN]
    return out


def reference_at(t, P):
    return sampled_reference(t, np.zeros(NCMD), P)


def observables_at_times(times, s):
    """`observables_at` at each of `times` (n >= 1), as the columns of one array: a
    kernel's log rows (`KernelLog`)."""
    first = observables_at(times[0], s)
    out = np.empty((first.size, times.size))
    out[:, 0] = first
    for i in range(1, times.size):
        out[:, i] = observables_at(times[i], s)
    return out


def log_rows(t, s, period, log, count):
    """`KernelLog.until` into the columns of `log`: the rows every `period` s from row
    `count` up to t, from the state `s` that holds them; returns the rows logged."""
    last = min(last_log_row(t, period), log.shape[1] - 1)
    if last >= count:
        log[:, count:last + 1] = observables_at_times(np.arange(count, last + 1) * period, s)
        return last + 1
    return count


def run_blocks(s, j, last, end, rows, failed_index, period, log, count):
    """Blocks j ... last - 1 of a run to `end` s without a simulator (`cvdrake.diagrams.
    batch`), from the state `s` its events leave before block j (at j = 0: as primed):
    the blocks its events would compute (block j at t = (NB j + 1/2) T, its samples
    before the end), block j reading row j of `rows` (its inputs' windows, in the kernel's
    argument order: `block_row`), logging the observables every `period` s into the
    columns of `log` from column `count` on, as the simulator's run does (`KernelLog`).
    Entry `failed_index` of the state is the sample of the block that failed (NB: none).
    Returns (the state after the last block computed, the columns logged, the block a
    sample failed in or -1, the next block or -1 where the run ended)."""
    while j < last:
        if not (j * NB + 0.5) * PERIOD < end:
            break
        count = log_rows((j * NB + 0.5) * PERIOD, s, period, log, count)
        s = block_row(j, samples_in(end, j, NB, PERIOD), s, rows[j])
        failed = int(s[failed_index])
        if failed < NB:
            return s, log_rows((j * NB + failed) * PERIOD, s, period, log, count), j, -1
        j += 1
    if not (j * NB + 0.5) * PERIOD < end:
        return s, log_rows(end, s, period, log, count), -1, -1
    return s, count, -1, j


def block_row_source(inputs: int) -> str:
    """The glue `block_row(j, count, s, row)` of a block kernel with `inputs` inputs:
    `block_step` on the windows of `row` the constants ROW_1 ... ROW_{inputs-1} cut
    (`row_cuts`), in the kernel's argument order."""
    cuts = ["0", *(f"ROW_{i}" for i in range(1, inputs)), "row.size"]
    windows = ", ".join(f"row[{a}:{b}]" for a, b in zip(cuts[:-1], cuts[1:]))
    return f"def block_row(j, count, s, row):\n    return block_step(j, count, s, {windows})\n"


def row_cuts(inputs: dict) -> dict:
    """The constants of `block_row_source` for a kernel's `inputs` (`BlockKernel`: name ->
    (size per block, entries per draw), in its argument order)."""
    cuts = np.cumsum([size for size, _ in inputs.values()])[:-1]
    return {f"ROW_{i + 1}": int(c) for i, c in enumerate(cuts)}


def outputs_at(t, s):
    m = sample_index(t, s)
    w = core_input(t, record_at(t, s)[R_CMD:R_CMD + 4], s[PARAMETERS:])
    return core_outputs(core_point(t, s[1 + m * NC:1 + (m + 1) * NC].copy(), w,
                                   s[PARAMETERS:]))


_GLUE = (core_input, core_point, rate, substep, rotation_substeps, measured_imu, posterior,
         estimate_read, law_input, law_point, law_at, controller, thrust_alignment, held_thrust,
         sampled_reference, block_noise,
         bias_white, sample_update, keep, outer_point, outer_command, block_outer_update,
         block_step, prime_outer_loop, prime, outer_index,
         command_at, outer_outputs_at, sample_index, hold_index, state_at, record_at,
         observables_at, reference_at, outputs_at, observables_at_times)
# the constants that select the glue's larger branches, compiled in (`kernel_module`'s
# `structure`): the estimator's and the fused outer loop's
_STRUCTURE = ("ESTIMATOR", "FUSED_OUTER_LOOP")
# read now: the kernels run the code imported
_GLUE_SOURCES = glue_sources(_GLUE) + tuple(SOURCES[n] for n in ("rk4", "rk4_lagged",
                                                                   "advance"))


def batch_glue(inputs: dict) -> tuple:
    """The glue a block kernel with `inputs` (`BlockKernel`) adds for batched runs
    (`run_blocks`, its `block_row`, `log_rows`), its constants with `row_cuts`."""
    return glue_sources((log_rows, run_blocks)) + (
        block_row_source(len(inputs)), SOURCES["samples_in"], SOURCES["last_log_row"])


def _first_outputs(form, names):
    return np.concatenate([form.outputs[n] for n in names])


MOTOR_STEP_RATIO = 1 / 30  # an RK4 step of a motor's dynamics: this many time constants


def sample_substeps(vehicle, period: float) -> int:
    """RK4 steps per sample of `period` s where the motors' targets move within a sample
    (chapter 4's loop, its thrust following zeta1): one for the rigid body; with motor
    dynamics steps of `MOTOR_STEP_RATIO` time constants at most, two at least (5 ms motors
    take six). Loops that hold the motors' targets take the lags exactly (`motor_lags`)."""
    motors = vehicle.motors if vehicle is not None else None
    if motors is None or not motors.dynamic:
        return 1
    tau = motors.params.motor_time_constant
    return max(2, int(math.ceil(period / (MOTOR_STEP_RATIO * tau) - 1e-9)))


# RK4 steps per sample where the motors' lags are taken exactly (`motor_lags`): the body
# alone sets them (the 15 s demo within 3e-10 m of the reference at two, 9e-9 m at one)
LAGGED_SUBSTEPS = 2


def motor_lags(vehicle) -> tuple:
    """(the kernel constants NLAG and LAG_AT, the time constant [s]) of a vehicle's motor
    lags for `rk4_lagged` (`cvdrake.sampled`): their count and place in the core's state;
    (0, 0, 0.0) without motor dynamics."""
    at = vehicle.motor_state_offset() if vehicle is not None else None
    if at is None:
        return 0, 0, 0.0
    return 4, at, float(vehicle.motors.params.motor_time_constant)


def allocation_function(vehicle):
    """(``allocate``, the kernel function of a vehicle's allocation outside its core, its
    numbers (the model's, a numeric parameter)); (None, no numbers) where the allocation
    is inside the core. FastEngineUnavailable where it reads the state."""
    if not vehicle.model.allocation_outside_core:
        return None, np.zeros(0)
    alloc = fast_symbolic_form("allocation", vehicle._allocator(), parameters=True)
    if len(alloc.inputs) != 4:
        raise FastEngineUnavailable("the fast engine's allocation reads the command only, "
                                    "not the state")
    return (("allocate", alloc.outputs["vehicle_input"], alloc.variables),
            np.asarray(alloc.parameter_values, dtype=float))


def vehicle_functions(vehicle):
    """(the core's symbolic form, the kernel functions of a vehicle block, the
    allocation's numbers): ``core_rhs``, ``core_state``, ``core_outputs`` of the core (its
    numbers a numeric parameter), ``allocate`` where the allocation is outside the core
    (`allocation_function`), ``measure`` (the IMU's rotation noise)."""
    core = symbolic_form(vehicle._core, parameters=True)
    functions = [("core_rhs", core.derivatives, core.variables),
                 ("core_state", core.outputs["state"], core.variables),
                 ("core_outputs", _first_outputs(core, list(core.outputs)), core.variables)]
    allocate, allocation_numbers = allocation_function(vehicle)
    if allocate is not None:
        functions.append(allocate)
    rot = symbolic_form(RotationNoise())
    functions.append(("measure", rot.outputs["R_measured"], rot.variables))
    return core, functions, allocation_numbers


def law_function(controller):
    """(the law's symbolic form, its kernel function ``law`` (torque, lyapunov, then its
    `SHOWN_OUTPUTS`), those names, their sizes) for an `AttitudeController`
    (`cvdrake.controllers.laws`), its `NUMBERS` lifted to parameters (kernel inputs, never
    compiled in). FastEngineUnavailable where it has no form."""
    try:
        law = symbolic_form(controller, lift=tuple(getattr(controller, "NUMBERS", ("J",))))
    except (TypeError, ValueError, RuntimeError) as err:
        raise FastEngineUnavailable(
            f"the law {type(controller).__name__.split('_')[0]} has no symbolic form "
            f"for the fast engine ({note_line(err)})") from None
    shown = tuple(getattr(controller, "SHOWN_OUTPUTS", ()))
    entry = ("law", _first_outputs(law, ["torque", "lyapunov", *shown]), law.variables)
    return law, entry, shown, [len(law.outputs[n]) for n in shown]


def fused_outer_functions(outer, trajectory, outer_period, period):
    """(kernel functions, update offset [s], outer-loop numbers, trajectory numbers) of an
    outer loop fused into a kernel: ``outer_update`` (gains `_OUTER_GAINS` lifted),
    ``trajectory`` (tracking: `trajectory` a PositionTrajectory, its numbers a parameter),
    ``path_errors`` (path following). FastEngineUnavailable unless it updates every
    `outer_period` s within half an inner `period` after the IPS sample."""
    events = outer.GetUniquePeriodicDiscreteUpdateAttribute()
    offset = events.offset_sec()
    if not (np.isclose(events.period_sec(), outer_period, rtol=1e-12)
            and 0 < offset < 0.5 * period):
        raise FastEngineUnavailable(
            f"the fast engine fuses an outer loop updating at {1 / outer_period:g} Hz, "
            f"between 0 and {0.5 * period * 1e3:g} ms after the IPS sample")
    parts = [("outer loop", outer, tuple(n for n in _OUTER_GAINS if hasattr(outer, n)))]
    if trajectory is not None:
        parts.append(("trajectory", trajectory, ()))
    forms = {}
    for part, system, lift in parts:
        try:  # the trajectory's numbers are its numeric parameter
            forms[part] = symbolic_form(system, lift=lift, parameters=part == "trajectory")
        except (TypeError, ValueError, RuntimeError) as err:
            raise FastEngineUnavailable(
                f"the {part} {type(system).__name__.split('_')[0]} has no symbolic "
                f"form for the fast engine ({note_line(err)})") from None
    update = forms["outer loop"]
    functions = [("outer_update", update.derivatives, update.variables)]
    trajectory_parameters = np.zeros(0)
    if trajectory is not None:
        traj = forms["trajectory"]
        functions.append(("trajectory", traj.outputs["trajectory"], traj.variables))
        trajectory_parameters = traj.parameter_values
    if "path_errors" in update.outputs:
        functions.append(("path_errors", update.outputs["path_errors"], update.variables))
    return functions, float(offset), update.parameter_values, trajectory_parameters


class BlockKernel(KernelRun, NoiseDraws, LeafSystem):
    """What the kernels that run one block of samples per event share (`InnerLoopKernel`,
    `CVLoopKernel`, `FaultRecoveryKernel`, `CarLoopKernel`): the kernel's float state,
    inputs by name (noise, declared where a source draws it, zeros otherwise; or a command
    read as it is), an update every `block` samples of `period` s half a sample after the
    block's start that runs the kernel's `block_step(j, count, s, *inputs)` and hands the
    state before and after it to the subclass's `_check(j, before, s)` (which raises where
    a sample failed), `prime_samples` by the kernel's `prime(t, s, *inputs)`, and one
    output port ``observables`` from its `observables_at(t, s)`. A subclass sets
    `kernels` (with `batch_glue`), `period` and `block`, then calls
    `_declare_block_kernel`, and sets `failed_index` (the state's entry that holds the
    sample of a block that failed); its `initial_state(...)` is the state its
    `set_state(context, ...)` sets, a batched run's start (`cvdrake.diagrams.batch`). A plain
    (float-only) LeafSystem: its kernels are compiled for floats; analysis, AutoDiffXd and
    symbolic forms use the reference systems a kernel is made from."""

    def _declare_block_kernel(self, name, default, inputs: dict, used, observed: int):
        """Declare the state (`default`), the inputs of `inputs` (name -> (size per block,
        entries per reference draw, `NoiseDraws`; the same two: an input read as it is),
        in the kernel's argument order) that are in `used`, the update and the output
        (`observed` entries); `name` the system's."""
        unknown = set(used) - set(inputs)
        if unknown:
            raise ValueError(f"{type(self).__name__}: no input {sorted(unknown)}")
        self._state_index = self.DeclareDiscreteState(BasicVector(default))
        self._declare_noise_draws([(size if n in used and size != step else 0, step)
                                   for n, (size, step) in inputs.items()])
        sizes = {n: size for n, (size, _) in inputs.items()}
        self._zeros = {n: np.zeros(size) for n, size in sizes.items()}
        self._ports = {n: self.DeclareVectorInputPort(n, size)
                       for n, size in sizes.items() if n in used}
        self._offset = 0.5 * self.period
        self.DeclarePeriodicDiscreteUpdateEvent(self.block * self.period, self._offset,
                                                self._update)
        self.observables_port = self.DeclareVectorOutputPort(
            "observables", observed, self._calc_observables,
            prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()})
        self._declare_kernel_log(self.kernels.observables_at_times)
        self._input_sizes = inputs
        self.state_size = default.size
        self.set_name(name)

    def batch_inputs(self) -> list:
        """(name, size per block, entries per reference draw, the input port or None where
        the kernel reads zeros) of each input, in the kernel's argument order: what a batch
        of runs (`cvdrake.diagrams.batch`) feeds `run_blocks`."""
        return [(name, size, step, self._ports.get(name))
                for name, (size, step) in self._input_sizes.items()]

    def failed_sample(self, s) -> int:
        """The sample of the block whose state is `s` that failed (`block`: none): its
        entry `failed_index`, which a subclass sets."""
        return int(s[self.failed_index])

    def batch_refusal(self) -> str | None:
        """Why a batch cannot run this kernel's runs (a check made in Python at every
        sample), or None."""
        return None

    @staticmethod
    def _warm_up_calls(default, inputs: dict) -> list:
        """The kernel's first calls (`cvdrake.kernels.warm_up`) with the simulation's
        argument types: the state read-only, as a Context hands it; zero inputs."""
        state = default.copy()
        state.setflags(write=False)
        zeros = tuple(np.zeros(size) for size, _ in inputs.values())
        return [("prime", (0.0, state, *zeros)),
                ("block_step", (0, 0, state, *zeros)),
                ("observables_at", (0.0, state)),
                ("observables_at_times", (np.zeros(1), state))]

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _input(self, context, name):
        port = self._ports.get(name)
        return port.Eval(context) if port is not None else self._zeros[name]

    def _inputs(self, context):
        return tuple(self._input(context, name) for name in self._zeros)

    def _update(self, context, discrete_state):
        j = int(round((context.get_time() - self._offset) / (self.block * self.period)))
        before = self._state(context)
        self._log_until(context.get_time(), before)
        draws = self._inputs(context)
        s = self.kernels.block_step(j, self._samples_in(j), before,
                                    *self._shifted(context, draws))
        self._check(j, before, s)
        self._keep_draws(discrete_state, draws)
        discrete_state.get_mutable_vector(self._state_index).set_value(s)

    def prime_samples(self, root_context):
        """Load the holds with their samples of the current state, like
        `cvdrake.diagrams.simulation.prime_sample_holds` does for ZeroOrderHolds."""
        ctx = self.GetMyMutableContextFromRoot(root_context)
        self._log_reset()
        draws = self._inputs(ctx)
        ctx.SetDiscreteState(self._state_index, self.kernels.prime(
            ctx.get_time(), self._state(ctx), *draws))
        self._prime_draws(ctx, draws)

    def _calc_observables(self, context, output):
        output.SetFromVector(self.kernels.observables_at(context.get_time(),
                                                         self._state(context)))


class InnerLoopKernel(BlockKernel):
    """A vehicle block with its class-C_R inner loop at `period` s (module doc); float-only:
    its kernels are compiled for floats, analysis uses the reference systems it is made
    from. `vehicle`: a `cvdrake.diagrams.vehicles.VehicleDiagram` (its core, allocation
    and body are used; the block itself is not added); `controller`: a law system of
    `cvdrake.controllers` (ports R, Omega, reference); `reference`: a ReferenceSpec (own
    attitude reference, with `thrust` [N]) or None: an outer loop's held command arrives
    on the input ``command``, or, with `outer` (an outer loop of
    `cvdrake.controllers.position`, 100 Hz) and for tracking `trajectory` (its
    PositionTrajectory), the outer loop runs inside too (fused), reading the IPS sample
    (the state plus the input
    ``ips_noise`` (9), with `ips_noise`, default: when the IMU has noise);
    `noise_samples`: samples per noise block (None: no noise). `estimator`: what the law
    reads instead of the IMU, an attitude filter of `cvdrake.attitude_filters` (at the
    IMU's rate) or "truth" (the true R, Omega at the IMU's instants). `gyro_bias`:
    (initial [rad/s] (3), walk [rad/s/sqrt(s)]) of a gyro bias (`GyroBias`), or None.
    `thrust_projection`: with an outer loop, its u_t projected on the body's thrust axis
    as the law reads it (`cvdrake.controllers.position.ThrustProjection`; a kernel input,
    so either value runs the same compiled kernel).

    Input ports: ``noise`` (6 n: n samples of IMU rate noise [rad/s] (3) and angle noise
    [rad] (3)) with noise; ``command`` (COMMAND_SIZE) or ``ips_noise`` (9) as above;
    ``gyro_bias_noise`` (3 n unit Gaussian samples of the bias's walk) with a bias.
    Output port ``observables``: everything it shows, laid out as `layout` ((name, size)
    pairs; see `SampledInnerLoop`).
    """

    def __init__(self, vehicle, controller, *, reference: ReferenceSpec | None = None,
                 thrust: float = 0.0, noise_samples: int | None = None,
                 period: float = IMU_PERIOD, block: int = BLOCK, outer=None, trajectory=None,
                 ips_noise: bool | None = None, estimator=None, gyro_bias=None,
                 thrust_projection: bool = False):
        LeafSystem.__init__(self)
        ips_noise = noise_samples is not None if ips_noise is None else bool(ips_noise)
        if not np.isclose(period, IMU_PERIOD, rtol=0, atol=1e-12):
            raise FastEngineUnavailable(
                f"the fast engine runs the inner loop at the IMU rate ({1 / IMU_PERIOD:g} Hz), "
                f"not at {1 / period:g} Hz")
        if noise_samples is not None and noise_samples != block:
            raise FastEngineUnavailable(f"noise blocks of {noise_samples} samples do not "
                                        f"match the fast engine's {block}")
        self.vehicle = vehicle
        self.body = vehicle.body
        self.controller = controller
        self.period = float(period)
        self.block = int(block)
        # a block holds whole outer-loop periods, one only where the outer loop's command
        # arrives on the input
        if self.block % IPS_SAMPLES or (reference is None and outer is None
                                        and self.block != IPS_SAMPLES):
            raise ValueError(f"InnerLoopKernel: a block of {self.block} samples does not hold "
                             f"whole outer-loop periods of {IPS_SAMPLES}")
        updates = self.block // IPS_SAMPLES
        kept_fields = kept_layout(updates)
        self._kept_fields = kept_fields
        core, functions, allocation_numbers = vehicle_functions(vehicle)
        self._out_names = list(core.outputs)
        self._out_sizes = [len(core.outputs[n]) for n in self._out_names]
        nc, nw = len(core.state), len(core.inputs)
        self._nc = nc
        law, law_entry, shown, shown_sizes = law_function(controller)
        functions.append(law_entry)
        check_det = "det_B" in shown
        det_at = 4 + sum(shown_sizes[:shown.index("det_B")]) if check_det else 0
        kind, filter_form, initial_filter = 0, None, np.zeros(0)
        if isinstance(estimator, str):
            if estimator != "truth":
                raise ValueError(f"estimator must be an attitude filter or 'truth', got "
                                 f"{estimator!r}")
            kind = 1
        elif estimator is not None:
            if not np.isclose(estimator.period, self.period, rtol=1e-12, atol=0):
                raise FastEngineUnavailable(f"the fast engine runs the attitude filter at "
                                            f"the IMU rate, not every {estimator.period:g} s")
            filter_form = fast_symbolic_form(
                "attitude filter", estimator,
                lift=tuple(n for n in _FILTER_GAINS if hasattr(estimator, n)))
            functions.append(("filter_posterior", filter_form.outputs["posterior"],
                              filter_form.variables))
            initial_filter = estimator.CreateDefaultContext().get_discrete_state(0) \
                .CopyToVector()
            kind = 2
        self.estimator = estimator
        self._initial_filter = initial_filter
        bias0, walk = (np.zeros(3), 0.0) if gyro_bias is None else gyro_bias
        self._bias0 = np.array(bias0, dtype=float)
        law_state = np.zeros(0)
        if controller.STATE_SIZE:
            if not np.isclose(controller.period, self.period, rtol=1e-12, atol=0):
                raise FastEngineUnavailable(
                    f"the fast engine runs a law with state at the IMU rate, not every "
                    f"{controller.period:g} s")
            functions.append(("law_update", law.derivatives, law.variables))
            law_state = np.asarray(controller.initial_state(), dtype=float)
        self._initial_law_state = law_state
        self._sample = _sample_layout(initial_filter.size, law_state.size)
        has_outer = reference is None
        fused = outer is not None
        outer_offset = 0.0
        outer_parameters = trajectory_parameters = reference_parameters = np.zeros(0)
        if fused:
            outer_functions, outer_offset, outer_parameters, trajectory_parameters = \
                fused_outer_functions(outer, trajectory, IPS_PERIOD, self.period)
            functions += outer_functions
        if has_outer:
            from pydrake.symbolic import MakeVectorVariable, Variable

            t, cmd = Variable("t"), MakeVectorVariable(COMMAND_SIZE, "command")
            functions.append(("carried", carried_reference(cmd, t), [t, *cmd]))
        else:  # its numbers are its numeric parameter
            ref = symbolic_form(AttitudeReference(reference), parameters=True)
            functions.append(("reference", ref.outputs["reference"], ref.variables))
            reference_parameters = ref.parameter_values
        lags, lag_at, lag_tau = motor_lags(vehicle)
        self.substeps = LAGGED_SUBSTEPS if lags else 1
        trajectory_size = 15 if trajectory is not None else 0
        path_errors = fused and any(name == "path_errors" for name, *_ in functions)
        outer_size = (COMMAND_SIZE + 16 + trajectory_size + (3 if path_errors else 0)) \
            if fused else 0
        estimate_size = 30 if kind == 2 else 0
        observed = 26 + (0 if has_outer else 15) + sum(self._out_sizes) + outer_size \
            + estimate_size + sum(shown_sizes)
        # the gains are numbers the kernel reads from its state: one compiled kernel serves
        # every value of them
        filter_parameters = filter_form.parameter_values if filter_form is not None \
            else np.zeros(0)
        groups = [("LAW", law.parameter_values), ("OUTER", outer_parameters),
                  ("TRAJ", trajectory_parameters), ("REF", reference_parameters),
                  ("CORE", core.parameter_values), ("FILTER", filter_parameters),
                  ("ALLOC", allocation_numbers),
                  ("MIN_DET", [float(getattr(controller, "min_det", 0.0))]),
                  ("BIAS_STEP", [float(walk) * math.sqrt(self.period)]),
                  ("THRUST", [float(thrust)]),
                  ("PROJECTION", [1.0 if thrust_projection else 0.0]),
                  ("SUBSTEPS", [self.substeps]),
                  ("LAG_TAU", [lag_tau])]
        parameters = Layout([(name, len(values)) for name, values in groups])
        self.parameters = np.concatenate([np.asarray(values, float) for _, values in groups])
        record = self._sample.size()
        records = 1 + (self.block + 1) * nc  # the layout of the state (glue comment above)
        kept = records + self.block * record
        self._records, self._kept = records, kept
        self.failed_index = kept + kept_fields.offset("K_FAILED")
        self._parameters_at = kept + kept_fields.size()
        self._min_det_index = parameters.offset("MIN_DET")
        constants = {"NC": nc, "NW": nw, "NB": self.block, "PERIOD": self.period,
                     "NOBSERVED": observed, "RECORD": record, "RECORDS": records,
                     **self._sample.offsets(), **kept_fields.offsets(),
                     "NO": IPS_SAMPLES, "NU": updates,
                     "KEPT": kept, "PARAMETERS": self._parameters_at,
                     # each group of P at <NAME>_AT (the law's and the outer loop's the
                     # glue reads from their sizes), its size NP_<NAME> where it varies
                     **{f"{name}_AT": at for name, at in parameters.offsets().items()
                        if name not in ("LAW", "OUTER")},
                     **{f"NP_{name}": parameters.size(name) for name, _ in groups[:7]},
                     "ESTIMATOR": kind, "NF": initial_filter.size,
                     "NLS": self._initial_law_state.size,
                     "CHECK_DET": check_det, "DET_AT": det_at,
                     "NSHOWN": sum(shown_sizes),
                     "NT": trajectory_size, "PATH_ERRORS": path_errors, "NOUTER": outer_size,
                     **COMMAND_CONSTANTS,
                     "MAX_TURN": MAX_TURN_PER_STEP,
                     "MAX_SUBSTEPS": MAX_SUBSTEPS, "REFINE": REFINE,
                     "NLAG": lags, "LAG_AT": lag_at,
                     "HAS_OUTER_LOOP": has_outer,
                     "FUSED_OUTER_LOOP": fused, "OUTER_OFFSET": float(outer_offset),
                     "HAS_NOISE": noise_samples is not None,
                     "ALLOCATION_OUTSIDE_CORE": bool(vehicle.model.allocation_outside_core),
                     **row_cuts(self._inputs_of())}
        try:
            self.kernels = kernel_module("inner_loop", functions,
                                         _GLUE_SOURCES + batch_glue(self._inputs_of()),
                                         constants, specialise=False, structure=_STRUCTURE)
        except (OSError, RuntimeError, ValueError) as err:
            raise FastEngineUnavailable(f"no kernel for the fast engine ({note_line(err)})"
                                        ) from None
        self.fused = fused
        self._size = self._parameters_at + len(self.parameters)
        default = np.zeros(self._size)
        default[self._parameters_at:] = self.parameters
        from numba.core.errors import NumbaError  # numba is loaded with the first kernel

        try:
            self._warm_up(default)
        except NumbaError as err:
            raise FastEngineUnavailable(f"a kernel of the fast engine does not compile "
                                        f"({note_line(err)})") from None
        # everything it shows, in one port (one callback per instant; the Diagram around it
        # splits it into the named ports)
        self.layout = [("state", 18), ("thrust_torque", 4), ("torque", 3), ("lyapunov", 1)]
        if not has_outer:
            self.layout.append(("reference", 15))
        self.layout += [(name if name != "state" else "core_state", size)
                        for name, size in zip(self._out_names, self._out_sizes)]
        if fused:
            self.layout += [("command", COMMAND_SIZE), ("thrust", 1),
                            ("attitude_reference", 15)]
            if trajectory_size:
                self.layout.append(("trajectory", trajectory_size))
            if path_errors:
                self.layout.append(("path_errors", 3))
        if kind == 2:
            self.layout += [("estimate", 12), ("imu_attitude", 9), ("imu_truth", 9)]
        self.layout += list(zip(shown, shown_sizes))
        self._check_det = check_det
        self._declare_block_kernel("fast inner loop", default, self._inputs_of(), {
            name for name, used in (("noise", noise_samples is not None),
                                    ("gyro_bias_noise", gyro_bias is not None),
                                    ("command", has_outer and not fused),
                                    ("ips_noise", fused and ips_noise)) if used},
            sum(size for _, size in self.layout))
        if not fused:
            # what sample 0 sees (after the outer loop's initialisation); each block keeps
            # it for the next one
            self.DeclarePeriodicDiscreteUpdateEvent(_ONCE, 0.0, self._keep)

    def _inputs_of(self) -> dict:
        """The kernel's inputs in its argument order (`BlockKernel`): IMU noise, the gyro
        bias's walk, the outer loop's held command (read as it is), IPS noise."""
        return block_inputs(self.block, {"noise": "imu", "gyro_bias_noise": "gyro_bias",
                                         "command": COMMAND_SIZE, "ips_noise": "ips"})

    def _warm_up(self, default):
        """Compile (or load from the cache) every kernel entry point now, with the argument
        types of the simulation (the state arrives read-only), so a run's simulation time
        holds no compilation."""
        state = default.copy()
        state.setflags(write=False)
        warm_up(self.kernels, self._warm_up_calls(default, self._inputs_of()) + [
            ("keep", (state, np.zeros(COMMAND_SIZE)))])

    def _keep(self, context, discrete_state):
        self._log_until(context.get_time(), self._state(context))
        discrete_state.get_mutable_vector(self._state_index).set_value(
            self.kernels.keep(self._state(context), self._input(context, "command")))

    def _check(self, j, before, s):
        """Where a sample of block j stopped (`K_FAILED`): the law's own error at its det B
        (`_check_law`), else the blow-up, the block's samples before it logged."""
        failed = self.failed_sample(s)
        if failed < self.block:
            # the block's samples before the one that failed are the reference's
            self._log_until((j * self.block + failed) * self.period, s)
            self._check_law(before, s, j, failed)
            raise self._blow_up(s, j, failed)

    def _record(self, s, k):
        size = self._sample.size()
        return s[self._records + k * size:self._records + (k + 1) * size]

    def _check_law(self, before, s, j, k):
        """Where sample k of block j stopped on the law's det B (`CHECK_DET`), the law's
        own ValueError at that sample (its one line, at its instant), from the inputs it
        read there (the record before: the previous block's last for k = 0)."""
        if not self._check_det:
            return
        min_det = s[self._parameters_at + self._min_det_index]
        if abs(self._record(s, k)[self._sample["R_DET"]][0]) >= min_det:
            return
        t = (j * self.block + k) * self.period
        previous = (self._record(before, self.block - 1) if k == 0
                    else self._record(s, k - 1)).copy()
        read = self.kernels.law_input(t, previous, s[self._parameters_at:].copy())
        ref = previous[self._sample["R_REF"]]
        try:
            self.controller.law(read[0:9].reshape(3, 3), read[9:12], ref[0:9].reshape(3, 3),
                                ref[9:12], ref[12:15])
        except ValueError as err:
            err.event_time = t  # the reference's law fails at its own sample
            slots, samples = self._samples(s, j, k)
            raise kernel_law_stop(self, self._state_index, s, slots, samples, err) from None
        raise RuntimeError(f"the fast engine stopped the sample at t = {t:.6g} s on det B, "
                           "which the law's own check passes")

    def _samples(self, s, j, k):
        """(slots, samples): where the state's samples sit in `s`, and the (t, x) of block
        j's samples 0..k."""
        nc, nb = self._nc, self.block
        slots = [slice(1 + m * nc, 1 + (m + 1) * nc) for m in range(nb + 1)]
        return slots, [((j * nb + m) * self.period, s[slots[m]].copy()) for m in range(k + 1)]

    def _blow_up(self, s, j, k) -> BlowUp:
        """Sample k of block j came out non-finite (`kernel_blow_up`: the block's samples
        up to k, then sample k re-integrated finely under its held command)."""
        slots, samples = self._samples(s, j, k)
        record = self._record(s, k)
        t = samples[-1][0]
        P = s[self._parameters_at:].copy()
        w = self.kernels.core_input(t, record[self._sample["R_CMD"]].copy(), P)
        z = self.kernels.core_point(t, samples[-1][1], w, P)  # held by the steps (`rate`)
        return kernel_blow_up(self, self._state_index, s, slots, samples,
                              lambda t, x, h: self.kernels.rk4(t, x, z, h, P), t, self.period,
                              "the vehicle's")

    def set_state(self, root_context, x0):
        """Start the rigid body at `x0` (18) with the motors (if any) at hover, as
        `VehicleDiagram.set_state` does; `prime_samples` then fills the holds."""
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(
            self._state_index, self.initial_state(x0))

    def initial_state(self, x0):
        """The kernel's state (`set_state`) with the rigid body at `x0` (18)."""
        s = np.zeros(self._size)
        nc, nb = self._nc, self.block
        s[1 + nb * nc:1 + (nb + 1) * nc] = self.vehicle.core_state(x0)
        # the sample before the first holds the initial gyro bias and filter state
        last = s[self._records + (nb - 1) * self._sample.size():]  # a view
        last[self._sample["R_BIAS"]] = self._bias0
        last[self._sample["R_FILTER"]] = self._initial_filter
        last[self._sample["R_LAW_STATE"]] = self._initial_law_state
        s[self._parameters_at:] = self.parameters
        return s


def export_observables(builder, kernel, hidden=()):
    """Split a fast kernel's one ``observables`` port (laid out as `kernel.layout`: (name,
    size) pairs) into output ports of `builder`'s Diagram named after its entries (those in
    `hidden` left out), and export every input port of the kernel under its own name."""
    split = builder.AddNamedSystem("observables", Demultiplexer(
        [size for _, size in kernel.layout]))
    builder.Connect(kernel.observables_port, split.get_input_port(0))
    for i, (name, _) in enumerate(kernel.layout):
        if name not in hidden:
            builder.ExportOutput(split.get_output_port(i), name)
    for i in range(kernel.num_input_ports()):
        port = kernel.get_input_port(i)
        builder.ExportInput(port, port.get_name())


class KernelDiagram(Diagram):
    """A fast kernel as a Diagram: the `kernel` (a system, added as "kernel"), its
    observables split into output ports by name (`export_observables`, those in `hidden`
    left out), its input ports exported as they are; the Diagram named `name`."""

    def __init__(self, kernel, name: str, hidden=()):
        Diagram.__init__(self)
        builder = DiagramBuilder()
        self.kernel = builder.AddNamedSystem("kernel", kernel)
        export_observables(builder, self.kernel, hidden)
        builder.BuildInto(self)
        self.set_name(name)


class SampledInnerLoop(KernelDiagram):
    """The fast engine's inner loop (module doc): an `InnerLoopKernel` (same arguments) and
    the split of its observables into named output ports: ``state`` (18),
    ``thrust_torque`` (4) the held command, ``torque`` (3), ``lyapunov`` (1) (the law's V
    on the held samples), ``reference`` (15, own reference only), the core's outputs
    ``thrust_torque_achieved`` (4), ``vehicle_input`` (n) and with rotor motors ``pwm``,
    ``rotor_forces``, ``motor_speeds`` (4 each), and with a fused outer loop ``command``
    (COMMAND_SIZE), ``thrust`` (1), ``attitude_reference`` (15) and ``trajectory`` (15,
    tracking) or
    ``path_errors`` (3, path following). Inputs as the kernel's. Exact at the sample
    times."""

    def __init__(self, vehicle, controller, **kwargs):
        KernelDiagram.__init__(self, InnerLoopKernel(vehicle, controller, **kwargs),
                               "fast inner loop", hidden=("core_state",))
        self.vehicle, self.body, self.kernels = vehicle, vehicle.body, self.kernel.kernels
        self.fused, self.substeps = self.kernel.fused, self.kernel.substeps
        self._stands_for = dict(controller=controller, **{
            k: kwargs.get(k) for k in ("reference", "outer", "trajectory", "estimator")})

    def logical_parts(self):
        """What the loop stands for in a logical diagram
        (`cvdrake.diagrams.picture.logical_graph`): the vehicle block's parts
        (`VehicleDiagram.logical_parts`) and, named as the reference engine names them, the
        attitude law, its attitude reference or the fused outer loop (and its trajectory),
        and the attitude filter, wired as the reference engine wires them."""
        from cvdrake.diagrams.picture import LogicalParts, system_label

        parts = self.vehicle.logical_parts()
        nodes, edges = dict(parts.nodes), list(parts.edges)
        first = parts.input_node("thrust_torque")
        law = self._stands_for["controller"]
        nodes["attitude_controller"] = system_label("attitude_controller", law)
        edges.append(("attitude_controller", first, "torque"))
        estimator, reads = self._stands_for["estimator"], "imu"
        if estimator is not None and not isinstance(estimator, str):
            nodes["attitude_filter"] = system_label("attitude_filter", estimator)
            edges += [("imu", "attitude_filter", "imu_rates, imu_attitude")]
            reads = "attitude_filter"
        edges.append((reads, "attitude_controller", "attitude, rates" if reads != "imu"
                      else "imu_attitude, imu_rates"))
        outer, trajectory = self._stands_for["outer"], self._stands_for["trajectory"]
        inputs = {"noise": "imu", "gyro_bias_noise": "imu", "ips_noise": "ips",
                  "command": "attitude_controller"}
        outputs = dict(parts.outputs, torque="attitude_controller",
                       thrust_torque="attitude_controller", lyapunov="attitude_controller",
                       estimate=reads)
        if outer is not None:
            name = "position_controller" if trajectory is not None else "path_controller"
            nodes[name] = system_label(name, outer)
            edges += [(name, "attitude_controller", "attitude_reference"),
                      (name, first, "thrust"), ("ips", name, "ips_position, ips_velocity")]
            outputs.update(command=name, thrust=name, attitude_reference=name,
                           path_errors=name)
            if trajectory is not None:
                nodes["trajectory"] = system_label("trajectory", trajectory)
                edges.append(("trajectory", name, "trajectory"))
                outputs["trajectory"] = "trajectory"
        elif self._stands_for["reference"] is not None:  # with its constant thrust
            nodes["reference"] = "reference\nAttitudeReference"
            nodes["thrust"] = "thrust\nConstantSignal"
            edges += [("reference", "attitude_controller", "reference"), ("thrust", first, "y")]
            outputs["reference"] = "reference"
        return LogicalParts(nodes, edges, parts.default, inputs, outputs, parts.groups)

    def actuator_limits(self):
        """The vehicle's actuator limits (`VehicleDiagram.actuator_limits`), on this
        system's ports of the same names."""
        return self.vehicle.actuator_limits()

    def set_state(self, root_context, x0):
        """Start the rigid body at `x0` (18), motors (if any) at hover."""
        self.kernel.set_state(root_context, x0)


def add_fast_inner_loop(builder, vehicle, controller, profile, *, reference=None,
                        thrust=0.0, command=None, outer=None, trajectory=None,
                        period=IMU_PERIOD, estimator=None, thrust_projection=False):
    """Add a `SampledInnerLoop` for `vehicle` (a VehicleDiagram, which itself is not
    added) with the IMU's noise sources, the IPS noise or sensors its outer loop reads and
    the gyro bias's walk, in the reference engine's order; returns (loop, IPS sensor ports
    by name: only with an outer loop on the input ``command``). `reference` (a
    ReferenceSpec) and `thrust` [N]; or `command`, the output port of an outer loop's held
    command; or `outer` (and its `trajectory` when tracking), an outer loop fused into the
    kernel. `estimator`: an attitude filter or "truth"; `thrust_projection`: the outer
    loop's thrust projected on the body's thrust axis (`InnerLoopKernel`).
    FastEngineUnavailable (before anything is added to `builder`) where the fast engine
    cannot run it."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import RandomSource

    from cvdrake.diagrams.sensors import (
        add_imu_noise_blocks,
        add_ips_noise,
        add_ips_sensors,
        gyro_bias_noise,
    )

    noisy = profile.noise("imu_rates") is not None
    # BLOCK samples per event, one outer-loop period where the outer loop's command
    # arrives on the input (the outer loop reads the state between the blocks)
    block = IPS_SAMPLES if command is not None else BLOCK
    loop = SampledInnerLoop(vehicle, controller, reference=reference, thrust=thrust,
                            noise_samples=block if noisy else None, block=block,
                            period=period, outer=outer, trajectory=trajectory,
                            ips_noise=profile.noise("ips_position") is not None,
                            estimator=estimator, thrust_projection=thrust_projection,
                            gyro_bias=(profile.gyro_bias, profile.gyro_bias_walk)
                            if profile.has_gyro_bias else None)
    # the IMU's sources draw their seeds first, as in the vehicle block, then the IPS's
    noise_port, _ = add_imu_noise_blocks(builder, profile, block * IMU_PERIOD)
    builder.AddNamedSystem("inner_loop", loop)
    if noise_port is not None:
        builder.Connect(noise_port, loop.GetInputPort("noise"))
    ips = {}
    if outer is not None:
        ips_noise = add_ips_noise(builder, profile, block * IMU_PERIOD)
        if ips_noise is not None:
            builder.Connect(ips_noise, loop.GetInputPort("ips_noise"))
    elif command is not None:
        builder.Connect(command, loop.GetInputPort("command"))
        ips = add_ips_sensors(builder, loop.GetOutputPort("state"), profile)
    if profile.has_gyro_bias:
        # the sources of the vehicle block's sensors that the loop does not read draw their
        # seeds here in the vehicle block's order (drawing once), so the bias's draws match
        unread = []
        if outer is None and command is None and profile.noise("ips_position") is not None:
            unread.append("ips_random")
        if vehicle.motors is not None and profile.noise("motor_speeds") is not None:
            unread.append("motor_speeds_random")
        for name in unread:
            builder.AddNamedSystem(name, RandomSource(RandomDistribution.kGaussian, 1, _ONCE))
        white, _ = gyro_bias_noise(builder, block * IMU_PERIOD)
        builder.Connect(white, loop.GetInputPort("gyro_bias_noise"))
    return loop, ips


def on_engine(engine: str, fast, reference):
    """(what was built, the engine that runs, why not the one asked for or None): `fast()`
    where `engine` is "fast", and where it raises FastEngineUnavailable `reference()` with
    the one-line note "<why>; running the reference engine"; `reference()` where `engine`
    is "reference". The one place an engine is chosen and a fallback noted."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "fast":
        try:
            return fast(), "fast", None
        except FastEngineUnavailable as err:
            return reference(), "reference", f"{err}; running the reference engine"
    return reference(), "reference", None


def check_log_period(log_period: float):
    """FastEngineUnavailable unless `log_period` is a whole number of inner samples: the
    fast engine's outputs are the reference's at the sample times only."""
    ratio = log_period / IMU_PERIOD
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise FastEngineUnavailable(f"the fast engine logs at multiples of "
                                    f"{IMU_PERIOD * 1e3:g} ms, not every {log_period:g} s")


class CompiledDiscreteSystem(LeafSystem):
    """The float-only twin (compiled for floats; the original serves analysis) of a
    scalar-generic LeafSystem with one discrete state group
    updated by a unique periodic event (and, with `initialization_update`, the same update
    at initialisation): the same input ports, state, events and vector output ports, each
    evaluated by a numba kernel generated from the system's symbolic form.

    `sources`: input port name -> a system without inputs or state (a trajectory) whose
    output the twin computes itself at the current time instead of reading the port; it
    is also an output port of the twin, named after the input."""

    def __init__(self, system, *, sources=None, initialization_update=False, name=None):
        LeafSystem.__init__(self)
        sources = dict(sources or {})
        form = symbolic_form(system)
        events = system.GetUniquePeriodicDiscreteUpdateAttribute()
        if events is None:
            raise FastEngineUnavailable(f"{system.get_name()!r} has no unique periodic "
                                        f"discrete update")
        self.period, self.offset = events.period_sec(), events.offset_sec()
        ports = [system.get_input_port(i) for i in range(system.num_input_ports())]
        unknown = set(sources) - {p.get_name() for p in ports}
        if unknown:
            raise ValueError(f"CompiledDiscreteSystem: no input port {sorted(unknown)}")
        functions = [("update", form.derivatives, form.variables)]
        self._outputs = []  # (name, size, kernel or None for the state itself, reads inputs)
        input_ids = {v.get_id() for v in form.inputs}
        state = list(form.state)
        for j in range(system.num_output_ports()):
            port = system.get_output_port(j)
            exprs = form.outputs[port.get_name()]
            if len(exprs) == len(state) and all(
                    isinstance(e, Expression) and e.EqualTo(Expression(v))
                    for e, v in zip(exprs, state)):
                self._outputs.append((port.get_name(), port.size(), None, False))
                continue
            reads = any(v.get_id() in input_ids for e in exprs if isinstance(e, Expression)
                        for v in e.GetVariables())
            functions.append((f"output_{j}", exprs, form.variables))
            self._outputs.append((port.get_name(), port.size(), f"output_{j}", reads))
        self._sources = {}
        for k, (port_name, source) in enumerate(sources.items()):
            src = symbolic_form(source)
            functions.append((f"source_{k}", src.outputs[source.get_output_port(0).get_name()],
                              src.variables))
            self._sources[port_name] = f"source_{k}"
        label = name or system.get_name() or type(system).__name__.split("_")[0]
        self.kernels = kernel_module(f"discrete_{type(system).__name__.split('_')[0]}",
                                     functions)
        self._inputs = []  # (port or source kernel name, size) in the original order
        for port in ports:
            if port.get_name() in self._sources:
                self._inputs.append((self._sources[port.get_name()], port.size()))
            else:
                self._inputs.append((self.DeclareVectorInputPort(port.get_name(),
                                                                 port.size()), port.size()))
        x0 = system.CreateDefaultContext().get_discrete_state(0).get_value().copy()
        self._state_index = self.DeclareDiscreteState(BasicVector(x0))
        if initialization_update:
            self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
        self._names = [p.get_name() for p in ports]
        self._no_inputs = np.zeros(sum(p.size() for p in ports))
        for port_name, size, kernel, reads in self._outputs:
            if kernel is None:  # the state itself: no callback at all
                self.DeclareStateOutputPort(port_name, self._state_index)
                continue
            deps = {self.all_state_ticket(), self.time_ticket()}
            if reads:
                deps.add(self.all_input_ports_ticket())
            self.DeclareVectorOutputPort(port_name, size, self._calc(kernel, reads), deps)
        for port_name, kernel in self._sources.items():
            self.DeclareVectorOutputPort(port_name, dict(
                (p.get_name(), p.size()) for p in ports)[port_name], self._calc_source(kernel),
                {self.time_ticket()})
        self.set_name(label)

    def _point(self, context, reads=True, **given):
        t = context.get_time()
        parts = [[t], self._state(context)]
        if not reads:
            parts.append(self._no_inputs)
            return np.concatenate(parts)
        for (source, size), port in zip(self._inputs, self._names):
            if port in given:
                parts.append(np.asarray(given[port], float))
            elif isinstance(source, str):
                parts.append(getattr(self.kernels, source)(np.array([t])))
            else:
                parts.append(source.Eval(context))
        return np.concatenate(parts)

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _checked_update(self, context, **given):
        x = self.kernels.update(self._point(context, **given))
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{self.get_name()}: its update came out non-finite at t = "
                             f"{context.get_time():.6g} s")
        return x

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state_index).set_value(
            self._checked_update(context))

    def set_state_from_inputs(self, context, **inputs):
        """Set the state to the update's value at the current time with the given input
        values (port name -> vector; the others read as usual)."""
        context.SetDiscreteState(self._state_index, self._checked_update(context, **inputs))

    def _calc(self, kernel, reads):
        function = getattr(self.kernels, kernel)

        def calc(context, output):
            output.SetFromVector(function(self._point(context, reads)))
        return calc

    def _calc_source(self, kernel):
        def calc(context, output):
            output.SetFromVector(getattr(self.kernels, kernel)(np.array([context.get_time()])))
        return calc


class FastOuterLoop(CompiledDiscreteSystem):
    """A `cvdrake.controllers.position` outer loop compiled (`CompiledDiscreteSystem`), its
    trajectory (a `PositionTrajectory`, or None for path following) computed inside and
    offered on the output ``trajectory``. Same ports and `set_initial_command` as the
    outer loop; `body` its body."""

    def __init__(self, outer, trajectory=None):
        try:
            CompiledDiscreteSystem.__init__(
                self, outer, sources={"trajectory": trajectory} if trajectory is not None
                else None, initialization_update=True, name=outer.get_name())
        except (TypeError, ValueError, RuntimeError, OSError) as err:
            if isinstance(err, FastEngineUnavailable):
                raise
            raise FastEngineUnavailable(
                f"the outer loop {type(outer).__name__.split('_')[0]} has no symbolic form "
                f"for the fast engine ({note_line(err)})") from None
        self.body = outer.body
        if not (np.isclose(self.period, 10 * IMU_PERIOD, rtol=1e-12)
                and 0 < self.offset < 0.5 * IMU_PERIOD):
            raise FastEngineUnavailable(
                f"the fast engine reads an outer loop updating every {10 * IMU_PERIOD:g} s "
                f"within {0.5 * IMU_PERIOD * 1e3:g} ms of the IPS sample")

    def set_initial_command(self, context, position, velocity):
        """As the outer loop's: the held command for the measurement (`position` [m],
        `velocity` [m/s]) at the context's time."""
        self.set_state_from_inputs(context, position=position, velocity=velocity)
