"""The fast engine of the car's path-following loop (`cvdrake.diagrams.car`): IPS sample,
EKF, path-following law and the car between samples in one float-only LeafSystem whose
update runs numba kernels generated from the reference systems' formulas.

The reference loop, at t_k = k T (T = 10 ms):

    t_k            the IPS hold samples the marker's pose of the true state x(t_k), plus the
                   noise drawn at t_k: y_k
    t_k + 0.1 ms   the EKF updates with y_k and the command w_{k-1} held over the period
    t_k + 0.2 ms   the law computes w_k from the estimate (without an estimator: from the
                   true state x(t_k + 0.2 ms)) and holds it to t_{k+1} + 0.2 ms
    between        the extended car (6 states) integrates under the held command.

`SampledCarLoop` does the ten samples of 100 ms in one event (at 100 ms j + 5 ms; the noise
drawn in blocks of 100 ms, the reference's samples: `cvdrake.diagrams.fast.NoiseDraws`),
each sample as the reference at its law's instant t_k + 0.2 ms, and carries the car from
t_k to t_{k+1} by classical RK4 steps (one over the 0.2 ms before the new command,
`substeps` after it). The steering stop of the reference plant (`limit_steering`: x4
stays at +-max_steering_deg while the steering rate pushes outwards) is resolved exactly:
the steering rate is the held input w2, so x4 moves linearly and a step splits where it
reaches the stop. The state keeps the block's start time, the sample in progress (x at
the next sample time, the command, the EKF's estimate, y_k, what the checks read) and the
observables after each of the block's samples, so every output at a sample time t_k
(where Drake logs, before that instant's updates) is the reference's there; the kernel
logs its own ports there (`cvdrake.diagrams.fast.KernelLog`).

Formulas: the car (extended, without the stop) and the marker from their symbolic forms;
the EKF's model f with df/dx and its measurement h with dh/dx by Drake's symbolic
differentiation; the law's chains, b and D (`TransverseFeedbackLinearization.formulas`) and
its references; the path coordinates (closest point, arc length) by the path's kernel form
(`Path.tangential_output`). The kernel stops a block at the first sample whose checks
fail; the guards that raise are the reference systems' own (`ExtendedKalmanFilter.check`,
the law's guard, `TransverseFeedbackLinearization.check_decoupling`,
`cvdrake.plants.car.check_steering`), so a run stops with the same message at the same
instant.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Jacobian, MakeVectorVariable
from pydrake.systems.framework import LeafSystem

from cvdrake.kernels import glue_sources, kernel_module, warm_up
from cvdrake.plants.car import STEERING_COS_LIMIT, check_steering
from cvdrake.sampled import EKF_VERDICTS, REFINE, SOURCES, Layout
from cvdrake.sensors import IMU_PERIOD, IPS_PERIOD
from cvdrake.tfl import SINGULAR_RATIO
from cvdrake.diagrams.fast import (
    BlockKernel,
    FastEngineUnavailable,
    batch_glue,
    row_cuts,
    note_line,
    KernelDiagram,
    fast_symbolic_form,
    kernel_blow_up,
    hold_index,  # kernel glue shared with the other block kernels: the record a time reads,
    observables_at_times,  # log rows
    BLOCK,
)
from cvdrake.diagrams.fast_law import (coordinate_kernel, guard_constants, guard_disagreement,
                                       kernel_guard, law_kernel)
from cvdrake.diagrams.monitor import BlowUp

__all__ = ["CarLoopKernel", "SampledCarLoop"]

_STEERING_STATE, _STEERING_INPUT = 3, 1  # x4 and its rate w2 in the extended car
_BLOCK = max(1, round(BLOCK * IMU_PERIOD / IPS_PERIOD))  # samples per event: as long as the
# other kernels' blocks


# --- kernel glue: numba-compatible, compiled together with the generated formulas ---------
# Generated: truth_rhs([t, x (NX), w (M), its numeric parameters (NPT)]) -> NX; marker([t,
# x (NX), its offset (NPM)]) -> NP; ekf_rate([t, x (NE), u (M), the model's numeric
# parameters (NPE)]) -> [f (NE), df/dx (NE * NE)]; ekf_h([x (NE)]) -> [h (NP), dh/dx (NP *
# NE)]; the law's `tfl_command` with `matmul`, `lu_solve` (`fast_law`) and its
# `tfl_coordinates`. The algorithms are `cvdrake.sampled`'s (`advance`, `stopped_step`,
# `ekf_step`), the reference's own; the slots they read are bound here. State (offsets
# T0, X, W, ... below): the block's start time, then the sample in progress: x at the next
# sample time, the held command w, the transformed coordinates, v, the EKF's estimate,
# covariance (row-major), innovation, NIS, the measurement y (the observables, OBSERVED
# entries from OBS), the law's input, then (not shown) the NIS count, the EKF guard's
# verdict and its index (`ekf_verdict`, worded by `ExtendedKalmanFilter.raise_verdict`),
# whether none of the sample's checks fails, which half failed (1: the EKF's, 2: the
# law's), whether the EKF's first update (a correction only) is made, the state at the
# law's instant, the state and command at the sample's start, the EKF's solve and the
# law's det D as the guards read them, whether b is finite, the first sample of the block
# whose checks fail (NB: none), NB records (REC: the observables and the law's input after
# each sample), and the parameters: the law's gains, periods and references' numbers
# (NCOMMAND), the law's formulas' parameters (NPL: the model's, the path's), the EKF's Q
# (NE * NE) and R (NP * NP), its stops (NES rows), its RK4 steps per period, its guard's
# state ranges (NER rows: state, lo, hi) and bounds (covariance, NIS, NIS window), the car's
# stops (NTS rows) (rows: state, input, lo, hi), the path coordinates' data (NPATH), the
# truth's, the EKF model's and the marker's numeric parameters.

def rate(t, x, w, P):
    z = np.empty(1 + NX + M + NPT)
    z[0] = t
    z[1:1 + NX] = x
    z[1 + NX:1 + NX + M] = w
    z[1 + NX + M:] = P[P_TRUTH:P_TRUTH + NPT]
    return truth_rhs(z)


def truth_stops(P):
    return P[TRUTH_STOPS:TRUTH_STOPS + 4 * NTS].copy().reshape((NTS, 4))


def substep(t, x, w, h, P):
    return stopped_step(t, x, w, h, P, truth_stops(P))


def model_rate(x, u):
    # u: the held command (M), then the EKF model's numbers (NPE), held with it
    z = np.empty(1 + NE + M + NPE)
    z[0] = 0.0
    z[1:1 + NE] = x
    z[1 + NE:] = u
    r = ekf_rate(z)
    return r[:NE].copy(), r[NE:].copy().reshape((NE, NE))


def measurement_jacobian(x):
    hz = ekf_h(x)
    return hz[:NP].copy(), hz[NP:].copy().reshape((NP, NE))


def estimate(t, s, noise):
    """The sample's first half, in `s`: the car to the law's instant t, the IPS sample and
    the EKF update (the guards then read their results from `s`)."""
    tk = t - OFFSET
    x = s[X:X + NX].copy()
    w = s[W:W + M].copy()
    P = s[PARAMETERS:]
    s[BEFORE:BEFORE + NX] = x
    s[HELD:HELD + M] = w
    s[XC:XC + NX] = advance(tk, x, w, OFFSET, 1, P)
    s[CLEAR] = 1.0
    s[FAILED] = 0.0
    if HAS_EKF:
        y = marker(marker_point(tk, x, P)) + noise
        cov = s[COV:COV + NE * NE].copy().reshape((NE, NE))
        Q = P[EKF_Q:EKF_Q + NE * NE].copy().reshape((NE, NE))
        R = P[EKF_R:EKF_R + NP * NP].copy().reshape((NP, NP))
        stops = P[EKF_STOPS:EKF_STOPS + 4 * NES].copy().reshape((NES, 4))
        u = np.empty(M + NPE)  # the command with the model's numbers (`model_rate`)
        u[:M] = w
        u[M:] = P[P_EKF_MODEL:P_EKF_MODEL + NPE]
        xn, Pn, nu, nis, det = ekf_step(s[EST:EST + NE].copy(), cov, u, y, s[STARTED] > 0.0,
                                        Q, R, stops, P[EKF_SUBSTEPS])
        s[STARTED] = 1.0
        s[EST:EST + NE] = xn
        s[COV:COV + NE * NE] = Pn.reshape(NE * NE)
        s[INN:INN + NP] = nu
        s[NIS] = nis
        s[MEAS:MEAS + NP] = y
        s[SOLVE] = det
        s[VERDICT] = EKF_OK
        s[CLEAR] = 0.0
        if det != 0.0 and np.all(np.isfinite(xn)) and np.all(np.isfinite(Pn)):
            ranges = P[EKF_RANGES:EKF_RANGES + 3 * NER].copy().reshape((NER, 3))
            verdict, index, beyond = ekf_verdict(
                xn, Pn, nis, s[BEYOND], ranges, P[EKF_GUARD], P[EKF_GUARD + 1],
                P[EKF_GUARD + 2])
            s[VERDICT] = verdict
            s[VERDICT_INDEX] = index
            s[BEYOND] = beyond
            s[CLEAR] = 1.0 if verdict == EKF_OK else 0.0
        if s[CLEAR] == 0.0:
            s[FAILED] = 1.0


def control(t, s):
    """The sample's second half, in `s`: the law's command at t from the estimate (or the
    state at the law's instant), then the car to the next sample time under it."""
    P = s[PARAMETERS:]
    z = np.empty(NX + NZ + NPL)
    z[NX + NZ:] = P[P_LAW:P_LAW + NPL]
    if HAS_EKF:
        z[:NX] = matmul(ESTIMATE_TO_LAW, s[EST:EST + NE].copy().reshape((NE, 1)))[:, 0]
    else:
        z[:NX] = s[XC:XC + NX]
    s[LAW_INPUT:LAW_INPUT + NX] = z[:NX]
    s[FAILED] = 2.0
    s[CLEAR] = 0.0
    for i in range(NG):  # the guard's bounds (`guard_constants`), checked first
        if not (GUARD_LO[i] <= z[int(GUARD_INDEX[i])] <= GUARD_HI[i]):
            return
    z[NX:NX + NZ] = tfl_coordinates(z[:NX], P[P_PATH:P_PATH + NPATH])
    w, chains, v, det, b_finite, _ = tfl_command(  # the car's law: no integral terms
        t, z, P[P_COMMAND:P_COMMAND + NCOMMAND].copy(), np.zeros(M))
    s[DET] = det
    s[B_FINITE] = 1.0 if b_finite else 0.0
    s[W:W + M] = w
    s[TR:TR + TOTAL] = chains
    s[AUX:AUX + M] = v
    s[X:X + NX] = advance(t, s[XC:XC + NX].copy(), w, PERIOD - OFFSET, SUBSTEPS, P)
    # whether none of the reference's checks of this half would fail: both states finite,
    # D regular (`check_decoupling`), the steering off 90 deg (`check_steering`) in both
    if (np.all(np.isfinite(s[XC:XC + NX])) and np.all(np.isfinite(s[X:X + NX])) and
            abs(det) > P[P_SINGULAR] and b_finite and
            abs(math.cos(s[XC + STEERING])) >= STEERING_COS_LIMIT and
            abs(math.cos(s[X + STEERING])) >= STEERING_COS_LIMIT):
        s[CLEAR] = 1.0
        s[FAILED] = 0.0


def block_step(j, count, s, noise):
    """Block j's first `count` samples, each at its law's instant; stops at the first
    whose checks fail (FIRST), the state then that sample's as its checks left it."""
    out = s.copy()
    out[T0] = j * NB * PERIOD
    out[FIRST] = NB
    for k in range(count):
        t = (j * NB + k) * PERIOD + OFFSET
        estimate(t, out, noise[NP * k:NP * k + NP])
        if out[CLEAR] > 0.0:
            control(t, out)
        if out[CLEAR] == 0.0:
            out[FIRST] = k
            return out
        out[RECS + k * REC:RECS + (k + 1) * REC] = out[OBS:OBS + REC]
    return out


def prime(t, s, noise):
    """The records a log at t = 0 sees: the state as set, the IPS hold primed with the
    pose of x(0)."""
    out = s.copy()
    if HAS_EKF:
        out[MEAS:MEAS + NP] = marker(marker_point(t, s[X:X + NX].copy(), s[PARAMETERS:])) + \
            noise[0:NP]
    out[T0] = t - NB * PERIOD
    for k in range(NB):
        out[RECS + k * REC:RECS + (k + 1) * REC] = out[OBS:OBS + REC]
    return out


def observables_at(t, s):
    k = RECS + hold_index(t, s) * REC
    return s[k:k + OBSERVED].copy()


def marker_point(t, x, P):
    z = np.empty(1 + NX + NPM)
    z[0] = t
    z[1:1 + NX] = x
    z[1 + NX:] = P[P_MARKER:P_MARKER + NPM]
    return z


_GLUE = (rate, truth_stops, substep, model_rate, measurement_jacobian, estimate, control,
         block_step, prime, observables_at, marker_point, hold_index, observables_at_times)
# read now: the kernels run the code imported
_GLUE_SOURCES = glue_sources(_GLUE) + tuple(SOURCES[n] for n in (
    "rk4", "advance", "next_stop", "stopped_step", "variational_rk4", "ekf_advance",
    "ekf_predict", "ekf_step", "positive_definite", "ekf_verdict"))


class CarLoopKernel(BlockKernel):
    """The car's sampled loop (module doc); float-only (analysis uses the reference systems
    it is made from).

    Arguments: `truth` (the extended car without the steering stop: one input w (M), NX
    continuous states, an output ``state``), `controller` (a sampled `TFLController` on the
    estimate or the true state), `ekf` (an `ExtendedKalmanFilter` at the law's period,
    updating before it, or None), `marker` (what the IPS sees of the state, e.g.
    `PlanarMarker`; with `ekf`), `estimate_to_law` (NX x NE: the law's state from the EKF's
    estimate; None: the same state), `steering_limit` [rad] (the stop, or None), `noise`
    (whether the input ``ips_noise`` (NB x NP: the block's samples) is added to the IPS
    samples), `substeps` (RK4 steps after the new command).

    Input port ``ips_noise`` with `noise`. Output port ``observables``: `layout` ((name,
    size) pairs: state, input, transformed, auxiliary, estimate, covariance, innovation,
    nis, measurement).
    """

    def __init__(self, truth, controller, *, ekf=None, marker=None, estimate_to_law=None,
                 steering_limit=None, noise=False, substeps=10):
        LeafSystem.__init__(self)
        if controller.period is None:
            raise FastEngineUnavailable("the fast engine runs a sampled law (controller."
                                        "period > 0), not continuous feedback")
        events = controller.GetUniquePeriodicDiscreteUpdateAttribute()
        period, offset = events.period_sec(), events.offset_sec()
        if not 0.0 < offset < period:
            raise FastEngineUnavailable("the fast engine runs the car's law after its sample "
                                        "instant, within its period")
        self.controller, self.tfl, self.ekf = controller, controller.tfl, ekf
        self.period, self.law_offset, self.block = float(period), float(offset), _BLOCK
        if ekf is not None:
            ekf_events = ekf.GetUniquePeriodicDiscreteUpdateAttribute()
            if not (np.isclose(ekf_events.period_sec(), period, rtol=1e-12)
                    and ekf_events.offset_sec() < offset):
                raise FastEngineUnavailable("the fast engine runs the EKF at the law's period, "
                                            "before the law")
            self._ekf_offset = ekf_events.offset_sec()
        car = fast_symbolic_form("car", truth, parameters=True)
        nx, m = len(car.state), len(car.inputs)
        if m != len(self.tfl.relative_degree) or nx != len(self.tfl.form.x):
            raise ValueError("CarLoopKernel: the car and the law differ in their sizes")
        at_values = dict(zip(car.parameters, car.parameter_values))  # the stop's rate as built
        if steering_limit is not None and not car.derivatives[_STEERING_STATE].Substitute(
                at_values).EqualTo(Expression(car.inputs[_STEERING_INPUT])):
            raise FastEngineUnavailable("the fast engine's steering stop needs x4' = w2")
        if np.any(controller.integral_gains):
            raise FastEngineUnavailable("the fast engine's car loop runs the law without "
                                        "integral action")
        functions = [("truth_rhs", car.derivatives, car.variables)]
        law_functions, law_glue, law_constants, law_imports = law_kernel(controller)
        total = law_constants["TOTAL"]
        functions += law_functions
        nz = len(self.tfl.coordinates)
        coordinates = coordinate_kernel(self.tfl)
        functions += list(coordinates.functions)
        ne, p = (ekf.n, ekf.p) if ekf is not None else (nx, 3)
        model_numbers = marker_numbers = np.zeros(0)
        if ekf is not None:
            to_law = np.eye(nx) if estimate_to_law is None else np.asarray(estimate_to_law,
                                                                            float)
            if ekf.m != m or to_law.shape != (nx, ekf.n):
                raise ValueError("CarLoopKernel: the EKF's input must be the law's command and "
                                 f"estimate_to_law must map its state to the law's ({nx} x "
                                 f"{ekf.n})")
            self._to_law = to_law
            if marker is None:
                raise ValueError("CarLoopKernel: an EKF needs the `marker` the IPS sees")
            model = fast_symbolic_form("EKF's model", ekf.model, parameters=True)
            f = model.derivatives
            functions.append(("ekf_rate", np.concatenate([f, Jacobian(f, model.state).ravel()]),
                              model.variables))
            model_numbers = model.parameter_values
            xs = MakeVectorVariable(ne, "xhat")
            try:
                h = np.array([Expression(e) if not isinstance(e, Expression) else e
                              for e in np.atleast_1d(ekf.measurement(xs))])
            except (TypeError, ValueError, RuntimeError) as err:
                raise FastEngineUnavailable(f"the EKF's measurement has no symbolic form "
                                            f"({note_line(err)})") from None
            functions.append(("ekf_h", np.concatenate([h, Jacobian(h, xs).ravel()]), list(xs)))
            pose = fast_symbolic_form("IPS marker", marker, parameters=True)
            functions.append(("marker", pose.outputs["pose"],
                              [pose.time, *pose.inputs, *pose.parameters]))
            marker_numbers = pose.parameter_values
        layout = [("state", nx), ("input", m), ("transformed", total), ("auxiliary", m),
                  ("estimate", ne), ("covariance", ne * ne), ("innovation", p), ("nis", 1),
                  ("measurement", p)]
        ekf_stops = np.array([[i, j, lo, hi] for i, (j, lo, hi) in
                              sorted(ekf.stops.items())], float).reshape(-1, 4) \
            if ekf is not None else np.zeros((0, 4))
        car_stops = np.array([[_STEERING_STATE, _STEERING_INPUT, -steering_limit,
                               steering_limit]], float) if steering_limit is not None \
            else np.zeros((0, 4))
        # the numbers a user sets, data of the kernel rather than compiled in
        with_ekf = ekf is not None
        ekf_ranges = ekf.range_rows if with_ekf else np.zeros((0, 3))
        self._parameters = Layout([("command", law_constants["NCOMMAND"]),
                                   ("law", len(self.tfl.parameter_values)),
                                   ("ekf_q", ne * ne if with_ekf else 0),
                                   ("ekf_r", p * p if with_ekf else 0),
                                   ("ekf_stops", ekf_stops.size),
                                   ("ekf_substeps", 1),
                                   ("ekf_ranges", ekf_ranges.size),
                                   ("ekf_guard", 3 if with_ekf else 0),
                                   ("truth_stops", car_stops.size),
                                   ("path", len(coordinates.data)),
                                   ("truth", len(car.parameter_values)),
                                   ("ekf_model", len(model_numbers)),
                                   ("marker", len(marker_numbers)), ("singular", 1)])
        self._parameter_values = np.concatenate([
            controller.command_numbers, self.tfl.parameter_values,
            *((ekf.Q.ravel(), ekf.R.ravel()) if ekf is not None else ()),
            ekf_stops.ravel(), [ekf.substeps if ekf is not None else 0], ekf_ranges.ravel(),
            [ekf.covariance_bound, ekf.nis_bound, ekf.nis_window] if with_ekf else [],
            car_stops.ravel(), coordinates.data, car.parameter_values,
            model_numbers, marker_numbers, [SINGULAR_RATIO * self.tfl.det_scale]])
        observed = sum(size for _, size in layout)
        rec = observed + nx
        record = Layout([("t0", 1)] + layout + [
            ("law_input", nx), ("beyond", 1), ("verdict", 1), ("verdict_index", 1),
            ("clear", 1), ("failed", 1), ("started", 1), ("at_law", nx), ("before", nx),
            ("held", m), ("solve", 1), ("det", 1), ("b_finite", 1), ("first", 1),
            ("records", _BLOCK * rec), ("parameters", self._parameters.size())])
        offsets = record.offsets()
        self.layout, self._offsets, self._size, self._rec = layout, offsets, record.size(), rec
        self._inputs_size = m
        # a guard with bounds is checked in the kernel, any other one (or one set later)
        # sample by sample here
        self._kernel_guard = kernel_guard(controller)
        # without an EKF its numbers are never read (the glue is shared with the loops that
        # have one, so they are there)
        ekf_constants = {"EKF_PERIOD": 1.0, "ESTIMATE_TO_LAW": np.zeros((1, 1)),
                         "EKF_ANGLES": np.zeros(1), "EKF_STATE_PERIODS": np.zeros(1)}
        if ekf is not None:
            ekf_constants = {
                "EKF_PERIOD": ekf.period,
                "ESTIMATE_TO_LAW": self._to_law,
                "EKF_ANGLES": np.isin(np.arange(p), ekf.angles).astype(float),
                "EKF_STATE_PERIODS": np.array([ekf.state_periods.get(i, 0.0)
                                               for i in range(ne)])}
        constants = {
            "NX": nx, "M": m, "NE": ne, "NP": p, "NZ": nz, "TOTAL": total, "NB": _BLOCK,
            "REC": rec, "OBSERVED": observed, **coordinates.constants,
            "PERIOD": self.period, "OFFSET": self.law_offset, "SUBSTEPS": int(substeps),
            "REFINE": REFINE, "HAS_EKF": ekf is not None, **law_constants,
            **guard_constants(controller),
            "NES": len(ekf_stops), "NTS": len(car_stops), "NER": len(ekf_ranges),
            **EKF_VERDICTS,
            "NPL": len(self.tfl.parameter_values),
            **self._parameters.constants({"command": "P_COMMAND", "law": "P_LAW", "ekf_q": "EKF_Q",
                                          "ekf_r": "EKF_R", "ekf_stops": "EKF_STOPS",
                                          "ekf_substeps": "EKF_SUBSTEPS",
                                          "ekf_ranges": "EKF_RANGES", "ekf_guard": "EKF_GUARD",
                                          "truth_stops": "TRUTH_STOPS", "path": "P_PATH",
                                          "truth": "P_TRUTH", "ekf_model": "P_EKF_MODEL",
                                          "marker": "P_MARKER", "singular": "P_SINGULAR"}),
            "STEERING": _STEERING_STATE, "STEERING_COS_LIMIT": STEERING_COS_LIMIT,
            "NPATH": len(coordinates.data), "NPT": len(car.parameter_values),
            "NPE": len(model_numbers), "NPM": len(marker_numbers),
            **record.constants({
                "t0": "T0", "state": "X", "input": "W", "transformed": "TR",
                "auxiliary": "AUX", "estimate": "EST", "covariance": "COV",
                "innovation": "INN", "nis": "NIS", "measurement": "MEAS",
                "law_input": "LAW_INPUT", "at_law": "XC", "before": "BEFORE", "held": "HELD",
                "solve": "SOLVE", "det": "DET", "b_finite": "B_FINITE", "first": "FIRST",
                "records": "RECS", "parameters": "PARAMETERS", "started": "STARTED",
                "beyond": "BEYOND", "verdict": "VERDICT", "verdict_index": "VERDICT_INDEX",
                "clear": "CLEAR", "failed": "FAILED"}),
            "OBS": offsets["state"], **ekf_constants}
        default = np.zeros(self._size)
        default[offsets["parameters"]:] = self._parameter_values
        noise_sizes = {"ips_noise": (_BLOCK * p, p)}  # (entries per block, per draw)
        constants.update(row_cuts(noise_sizes))
        from numba.core.errors import NumbaError  # numba is loaded with the first kernel

        try:
            self.kernels = kernel_module(
                "car_loop", functions,
                law_glue + coordinates.glue + _GLUE_SOURCES + batch_glue(noise_sizes),
                constants, law_imports, specialise=False, structure=("HAS_EKF",))
            warm_up(self.kernels, self._warm_up_calls(default, noise_sizes))
        except (OSError, RuntimeError, ValueError, NumbaError) as err:
            raise FastEngineUnavailable(f"no kernel for the fast engine ({note_line(err)})"
                                        ) from None
        self._declare_block_kernel("fast car loop", default, noise_sizes,
                                   {"ips_noise"} if noise else set(), observed)
        self.failed_index = offsets["first"]

    def batch_refusal(self) -> str | None:
        if self.controller.guard is not self._kernel_guard:
            return "the law's guard is checked in Python at every sample"
        return None

    def _law_time(self, j, k) -> float:
        """The law's instant [s] of sample k of block j."""
        return (j * _BLOCK + k) * self.period + self.law_offset

    def _check(self, j, before, s):
        """The reference's checks, in its order, at the first sample the kernel flagged (the
        EKF's, then the law's guard, the decoupling matrix, the steering); a guard other
        than the one whose bounds the kernel holds (set after the build) at every sample
        before it. A failure names its sample's instant."""
        o = self._offsets
        first = int(s[o["first"]])
        guard = self.controller.guard
        passed = first if first < _BLOCK else self._samples_in(j)
        if guard is not self._kernel_guard:
            for k in range(passed):
                at = o["records"] + k * self._rec + self._rec - len(self.tfl.form.x)
                t = self._law_time(j, k)
                self._raise_at(t, s, guard, s[at:o["records"] + (k + 1) * self._rec], t)
        if first == _BLOCK:
            return
        t = self._law_time(j, first)
        if s[o["failed"]] == 1.0:
            t_ekf = t - self.law_offset + self._ekf_offset
            self._raise_at(t_ekf, s, self._ekf_failure, s, t_ekf)
        else:
            law_input = s[o["law_input"]:o["law_input"] + len(self.tfl.form.x)].copy()
            if guard is not None:
                self._raise_at(t, s, guard, law_input, t)
            self._raise_at(t, s, self._control_failure, s, t)
        self._log_until(t, s)
        raise guard_disagreement(t)

    def _raise_at(self, t, s, check, *args):
        """`check(*args)`; a failure is the reference's at its instant t [s], the log kept
        up to it (the block's samples before it are the reference's)."""
        try:
            check(*args)
        except (ValueError, RuntimeError) as err:
            err.event_time = t
            self._log_until(t, s)
            raise

    def _ekf_failure(self, s, t_ekf):
        """The EKF's check that failed after its update at `t_ekf` [s] (singular innovation
        covariance, a non-finite estimate, the guard), raised as the reference raises it."""
        o, ne = self._offsets, self.ekf.n
        x = s[o["estimate"]:o["estimate"] + ne]
        P = s[o["covariance"]:o["covariance"] + ne * ne].reshape(ne, ne)
        if s[o["solve"]] == 0.0:
            raise self.ekf.diverged(t_ekf, "the innovation covariance is singular")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise self.ekf.diverged(t_ekf, "the estimate became non-finite")
        self.ekf.raise_verdict(int(s[o["verdict"]]), int(s[o["verdict_index"]]), x, P,
                               float(s[o["nis"]]), int(s[o["beyond"]]), t_ekf)

    def _control_failure(self, s, t):
        """The check of the sample's second half at the law's instant t [s] that the kernel
        flagged, raised as the reference raises it: a blow-up before or after the law's
        instant, a singular D, the steering at 90 deg."""
        o = self._offsets
        nx = len(self.tfl.form.x)
        t_k = t - self.law_offset
        if not np.all(np.isfinite(s[o["at_law"]:o["at_law"] + nx])):
            raise self._blow_up(s, t_k, self.law_offset, s[o["before"]:][:nx],
                                s[o["held"]:][:self._inputs_size])
        if not np.all(np.isfinite(s[o["state"]:o["state"] + nx])):
            raise self._blow_up(s, t, self.period - self.law_offset, s[o["at_law"]:][:nx],
                                s[o["input"]:][:self._inputs_size])
        self.tfl.check_decoupling(float(s[o["det"]]), bool(s[o["b_finite"]]), t=t)
        check_steering(float(s[o["at_law"] + _STEERING_STATE]), t)
        t_next = t_k + self.period
        try:
            check_steering(float(s[o["state"] + _STEERING_STATE]), t_next)
        except ValueError as err:
            err.event_time = t_next
            raise

    def _blow_up(self, s, t, span, x, w) -> BlowUp:
        """The car from `x` at t [s] over `span` s under the held `w` came out non-finite
        (`kernel_blow_up`: that stretch re-integrated finely)."""
        o, nx = self._offsets, len(x)
        w, P = np.array(w), s[o["parameters"]:].copy()
        slots = [slice(o["state"], o["state"] + nx)] + [
            slice(o["records"] + k * self._rec, o["records"] + k * self._rec + nx)
            for k in range(_BLOCK)]  # the state shown, at any time of the block
        return kernel_blow_up(self, self._state_index, s, slots, [(t, np.array(x))],
                              lambda t, x, h: self.kernels.substep(t, x, w, h, P), t, span,
                              "the car's")

    def set_state(self, root_context, x0, estimate0=None):
        """Start the car at the extended state `x0`, the EKF (if any) at `estimate0` with
        its P0, the command at zero (as the reference law's held state); `prime_samples`
        then fills the records."""
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(
            self._state_index, self.initial_state(x0, estimate0))

    def initial_state(self, x0, estimate0=None):
        """The kernel's state as `set_state` sets it."""
        o = self._offsets
        s = np.zeros(self._size)
        s[o["state"]:o["state"] + len(x0)] = x0
        if self.ekf is not None:
            ne = self.ekf.n
            s[o["estimate"]:o["estimate"] + ne] = estimate0
            s[o["covariance"]:o["covariance"] + ne * ne] = self.ekf.P0.reshape(-1)
        s[o["parameters"]:] = self._parameter_values
        return s


class SampledCarLoop(KernelDiagram):
    """The fast engine's car loop (module doc): a `CarLoopKernel` (same arguments) and the
    split of its observables into output ports ``state`` (NX), ``input`` (w, M),
    ``transformed``, ``auxiliary`` (the law's held outputs), ``estimate``, ``covariance``,
    ``innovation``, ``nis`` (the EKF's; zeros without an EKF) and ``measurement`` (the IPS
    sample; zeros without an EKF). At the sample times it shows what the reference does, to
    the accuracy of its RK4 steps."""

    def __init__(self, truth, controller, **kwargs):
        KernelDiagram.__init__(self, CarLoopKernel(truth, controller, **kwargs),
                               "fast car loop")
        self._stands_for = dict(truth=truth, controller=controller, ekf=kwargs.get("ekf"),
                                marker=kwargs.get("marker"), noise=kwargs.get("noise"))

    def logical_parts(self):
        """What the loop stands for in a logical diagram
        (`cvdrake.diagrams.picture.logical_graph`), named and wired as the reference engine
        builds it: the extended car, the path-following law and, with the EKF, the IPS
        marker, its noise and the filter."""
        from cvdrake.diagrams.picture import LogicalParts, system_label

        parts = self._stands_for
        nodes = {"car": system_label("car", parts["truth"]),
                 "path_following": system_label("path_following", parts["controller"])}
        edges = [("path_following", "car", "input")]
        inputs, outputs = {}, {"input": "path_following", "transformed": "path_following",
                               "auxiliary": "path_following"}
        if parts["ekf"] is None:
            edges.append(("car", "path_following", "state"))
        else:
            nodes["ips_marker"] = system_label("ips_marker", parts["marker"])
            nodes["ekf"] = system_label("ekf", parts["ekf"])
            measured = "ips_marker"
            if parts["noise"]:
                nodes["ips_noisy"] = "ips noisy\nAdder"
                edges += [("ips_marker", "ips_noisy", "pose")]
                inputs["ips_noise"], measured = "ips_noisy", "ips_noisy"
            edges += [("car", "ips_marker", "state"),
                      (measured, "ekf", "sum" if parts["noise"] else "pose"),
                      ("ekf", "path_following", "estimate"), ("path_following", "ekf", "input")]
            outputs.update(estimate="ekf", covariance="ekf", innovation="ekf", nis="ekf",
                           measurement=measured)
        return LogicalParts(nodes, edges, "car", inputs, outputs)

    def set_state(self, root_context, x0, estimate0=None):
        """As `CarLoopKernel.set_state`."""
        self.kernel.set_state(root_context, x0, estimate0)
