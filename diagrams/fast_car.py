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

`SampledCarLoop` does all of it in one event at the law's instant t_k + 0.2 ms and carries
the car from t_k to t_{k+1} by classical RK4 steps (one over the 0.2 ms before the new
command, `substeps` after it). The steering stop of the reference plant (`limit_steering`:
x4 stays at +-max_steering_deg while the steering rate pushes outwards) is resolved
exactly: the steering rate is the held input w2, so x4 moves linearly and a step splits
where it reaches the stop. The state keeps x(t_{k+1}), the command, the EKF's estimate and
y_k, so every output at a sample time t_k (where Drake logs, before that instant's updates)
is the reference's there.

Formulas: the car (extended, without the stop) and the marker from their symbolic forms;
the EKF's model f with df/dx and its measurement h with dh/dx by Drake's symbolic
differentiation; the law's chains, b and D (`TransverseFeedbackLinearization.formulas`) and
its references; the path coordinates (closest point, arc length) by the path's kernel form
(`Path.tangential_output`), or, for a path without one, by the path itself between the two
kernel calls of an event. The guards are the
reference systems' own (`ExtendedKalmanFilter.check`, `TransverseFeedbackLinearization.
check_decoupling`, `cvdrake.plants.car.check_steering`), so a run stops with the same
message at the same instant.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Jacobian, MakeVectorVariable
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem

from cvdrake.kernels import glue_sources, kernel_module, warm_up
from cvdrake.plants.car import STEERING_COS_LIMIT, check_steering
from cvdrake.sampled import EKF_VERDICTS, REFINE, SOURCES, Layout
from cvdrake.tfl import NO_COORDINATES, SINGULAR_RATIO
from cvdrake.diagrams.fast import (
    FastEngineUnavailable,
    KernelRun,
    _first_line,
    export_observables,
    fast_symbolic_form,
    kernel_blow_up,
)
from cvdrake.diagrams.fast_law import law_kernel
from cvdrake.diagrams.monitor import BlowUp

__all__ = ["CarLoopKernel", "SampledCarLoop"]

_STEERING_STATE, _STEERING_INPUT = 3, 1  # x4 and its rate w2 in the extended car


# --- kernel glue: numba-compatible, compiled together with the generated formulas ---------
# Generated: truth_rhs([t, x (NX), w (M), its numeric parameters (NPT)]) -> NX; marker([t,
# x (NX), its offset (NPM)]) -> NP; ekf_rate([t, x (NE), u (M), the model's numeric
# parameters (NPE)]) -> [f (NE), df/dx (NE * NE)]; ekf_h([x (NE)]) -> [h (NP), dh/dx (NP *
# NE)]; the law's `tfl_command` with `matmul`, `lu_solve` (`fast_law`). The algorithms are
# `cvdrake.sampled`'s (`advance`, `stopped_step`, `ekf_step`), the reference's own; the
# slots they read are bound here. State (offsets X, W, ... below): x at the next sample
# time, the held command w, the transformed coordinates, v, the EKF's estimate,
# covariance (row-major), innovation, NIS, the measurement y, then (not shown) the NIS
# count, the EKF guard's verdict and its index (`ekf_verdict`, worded by
# `ExtendedKalmanFilter.raise_verdict`), whether none of the event's checks fails, whether
# the EKF's first update (a correction only) is made, the state at the law's instant, the
# EKF's solve and the law's det D as the guards read them, whether b is finite, and the
# parameters: the law's gains, periods and references' numbers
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
    """The event's first half: the car to the law's instant, the IPS sample and the EKF
    update (the guards then read their results from the returned state)."""
    out = s.copy()
    tk = t - OFFSET
    x = s[X:X + NX].copy()
    w = s[W:W + M].copy()
    P = s[PARAMETERS:]
    out[XC:XC + NX] = advance(tk, x, w, OFFSET, 1, P)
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
        out[STARTED] = 1.0
        out[EST:EST + NE] = xn
        out[COV:COV + NE * NE] = Pn.reshape(NE * NE)
        out[INN:INN + NP] = nu
        out[NIS] = nis
        out[MEAS:MEAS + NP] = y
        out[SOLVE] = det
        out[VERDICT] = EKF_OK
        out[CLEAR] = 0.0  # nothing for the guards to say (set below, and by `control`)
        if det != 0.0 and np.all(np.isfinite(xn)) and np.all(np.isfinite(Pn)):
            ranges = P[EKF_RANGES:EKF_RANGES + 3 * NER].copy().reshape((NER, 3))
            verdict, index, beyond = ekf_verdict(
                xn, Pn, nis, s[BEYOND], ranges, P[EKF_GUARD], P[EKF_GUARD + 1],
                P[EKF_GUARD + 2])
            out[VERDICT] = verdict
            out[VERDICT_INDEX] = index
            out[BEYOND] = beyond
            out[CLEAR] = 1.0 if verdict == EKF_OK else 0.0
    return out


def control(t, s, coordinates):
    """The event's second half: the law's command at t from the estimate (or the state at
    the law's instant), then the car to the next sample time under it."""
    out = s.copy()
    P = s[PARAMETERS:]
    z = np.empty(NX + NZ + NPL)
    z[NX + NZ:] = P[P_LAW:P_LAW + NPL]
    if HAS_EKF:
        z[:NX] = matmul(ESTIMATE_TO_LAW, s[EST:EST + NE].copy().reshape((NE, 1)))[:, 0]
    else:
        z[:NX] = s[XC:XC + NX]
    z[NX:NX + NZ] = tfl_coordinates(z[:NX], P[P_PATH:P_PATH + NPATH]) \
        if KERNEL_COORDINATES else coordinates
    w, chains, v, det, b_finite = tfl_command(t, z, P[P_COMMAND:P_COMMAND + NCOMMAND].copy())
    out[DET] = det
    out[B_FINITE] = 1.0 if b_finite else 0.0
    out[W:W + M] = w
    out[TR:TR + TOTAL] = chains
    out[AUX:AUX + M] = v
    out[X:X + NX] = advance(t, s[XC:XC + NX].copy(), w, PERIOD - OFFSET, SUBSTEPS, P)
    # whether none of the reference's checks of this half would fail: both states finite,
    # D regular (`check_decoupling`), the steering off 90 deg (`check_steering`) in both
    out[CLEAR] = 1.0 if (np.all(np.isfinite(out[XC:XC + NX])) and
                         np.all(np.isfinite(out[X:X + NX])) and
                         abs(det) > P[P_SINGULAR] and b_finite and
                         abs(math.cos(out[XC + STEERING])) >= STEERING_COS_LIMIT and
                         abs(math.cos(out[X + STEERING])) >= STEERING_COS_LIMIT) else 0.0
    return out


def prime(t, s, noise):
    """The measurement a log at t = 0 sees: the IPS hold primed with the pose of x(0)."""
    out = s.copy()
    if HAS_EKF:
        out[MEAS:MEAS + NP] = marker(marker_point(t, s[X:X + NX].copy(), s[PARAMETERS:])) + \
            noise
    return out


def marker_point(t, x, P):
    z = np.empty(1 + NX + NPM)
    z[0] = t
    z[1:1 + NX] = x
    z[1 + NX:] = P[P_MARKER:P_MARKER + NPM]
    return z


_GLUE = (rate, truth_stops, substep, model_rate, measurement_jacobian, estimate, control,
         prime, marker_point)
# read now: the kernels run the code imported
_GLUE_SOURCES = glue_sources(_GLUE) + tuple(SOURCES[n] for n in (
    "rk4", "advance", "next_stop", "stopped_step", "variational_rk4", "ekf_advance",
    "ekf_predict", "ekf_step", "positive_definite", "ekf_verdict"))



class CarLoopKernel(KernelRun, LeafSystem):
    """The car's sampled loop (module doc); float-only (analysis uses the reference systems
    it is made from).

    Arguments: `truth` (the extended car without the steering stop: one input w (M), NX
    continuous states, an output ``state``), `controller` (a sampled `TFLController` on the
    estimate or the true state), `ekf` (an `ExtendedKalmanFilter` at the law's period,
    updating before it, or None), `marker` (what the IPS sees of the state, e.g.
    `PlanarMarker`; with `ekf`), `estimate_to_law` (NX x NE: the law's state from the EKF's
    estimate; None: the same state), `steering_limit` [rad] (the stop, or None), `noise`
    (whether the input ``ips_noise`` (NP) is added to the IPS sample), `substeps` (RK4 steps
    after the new command).

    Input port ``ips_noise`` (NP) with `noise`. Output port ``observables``: `layout`
    ((name, size) pairs: state, input, transformed, auxiliary, estimate, covariance,
    innovation, nis, measurement).
    """

    def __init__(self, truth, controller, *, ekf=None, marker=None, estimate_to_law=None,
                 steering_limit=None, noise=False, substeps=10):
        LeafSystem.__init__(self)
        if controller.period is None:
            raise FastEngineUnavailable("the fast engine runs a sampled law (controller."
                                        "period > 0), not continuous feedback")
        events = controller.GetUniquePeriodicDiscreteUpdateAttribute()
        period, offset = events.period_sec(), events.offset_sec()
        self.controller, self.tfl, self.ekf = controller, controller.tfl, ekf
        self.period, self.offset = float(period), float(offset)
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
        functions = [("truth_rhs", car.derivatives, car.variables)]
        law_functions, law_glue, law_constants, law_imports = law_kernel(controller)
        total = law_constants["TOTAL"]
        functions += law_functions
        nz = len(self.tfl.coordinates)
        coordinates = self.tfl.coordinate_kernel()
        self._kernel_coordinates = coordinates is not None
        if coordinates is None:  # computed in Python and handed to the kernel
            coordinates = NO_COORDINATES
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
                                            f"({_first_line(err)})") from None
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
        record = Layout(layout + [("beyond", 1), ("verdict", 1), ("verdict_index", 1),
                                  ("clear", 1),
                                  ("started", 1), ("at_law", nx),
                                  ("solve", 1), ("det", 1), ("b_finite", 1),
                                  ("parameters", self._parameters.size())])
        offsets = record.offsets()
        self.layout, self._offsets, self._size = layout, offsets, record.size()
        self._inputs_size = m
        self._observed = offsets["beyond"]
        ekf_constants = {}
        if ekf is not None:
            ekf_constants = {
                "EKF_PERIOD": ekf.period,
                "ESTIMATE_TO_LAW": self._to_law,
                "EKF_ANGLES": np.isin(np.arange(p), ekf.angles).astype(float),
                "EKF_STATE_PERIODS": np.array([ekf.state_periods.get(i, 0.0)
                                               for i in range(ne)])}
        constants = {
            "NX": nx, "M": m, "NE": ne, "NP": p, "NZ": nz, "TOTAL": total,
            "KERNEL_COORDINATES": self._kernel_coordinates, **coordinates.constants,
            "PERIOD": self.period, "OFFSET": self.offset, "SUBSTEPS": int(substeps),
            "REFINE": REFINE, "HAS_EKF": ekf is not None, **law_constants,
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
                "state": "X", "input": "W", "transformed": "TR", "auxiliary": "AUX",
                "estimate": "EST", "covariance": "COV", "innovation": "INN", "nis": "NIS",
                "measurement": "MEAS", "at_law": "XC", "solve": "SOLVE", "det": "DET",
                "b_finite": "B_FINITE", "parameters": "PARAMETERS", "started": "STARTED",
                "beyond": "BEYOND", "verdict": "VERDICT", "verdict_index": "VERDICT_INDEX",
                "clear": "CLEAR"}),
            **ekf_constants}
        self._nz = nz
        self._no_noise = np.zeros(p)
        default = np.zeros(self._size)
        default[offsets["parameters"]:] = self._parameter_values
        from numba.core.errors import NumbaError  # numba is loaded with the first kernel

        try:
            self.kernels = kernel_module(
                "car_loop", functions, law_glue + coordinates.glue + _GLUE_SOURCES, constants,
                law_imports)
            self._warm_up(default)
        except (OSError, RuntimeError, ValueError, NumbaError) as err:
            raise FastEngineUnavailable(f"no kernel for the fast engine ({_first_line(err)})"
                                        ) from None
        self._state_index = self.DeclareDiscreteState(BasicVector(default))
        self.noise_port = self.DeclareVectorInputPort("ips_noise", p) if noise else None
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
        self.observables_port = self.DeclareVectorOutputPort(
            "observables", self._observed, self._calc_observables,
            prerequisites_of_calc={self.all_state_ticket()})
        self._declare_kernel_log(self._log_rows)
        self.set_name("fast car loop")

    def _warm_up(self, default):
        """Compile (or load) every kernel entry point now, with the simulation's argument
        types (the state arrives read-only)."""
        state = default.copy()
        state.setflags(write=False)

        # as prime_samples; then as an update (control takes estimate's writable result)
        warm_up(self.kernels, [("prime", (0.0, state, self._no_noise)),
                               ("estimate", (self.offset, state, self._no_noise)),
                               ("control", (self.offset, default.copy(), np.zeros(self._nz)))])

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _noise(self, context):
        return self.noise_port.Eval(context) if self.noise_port is not None \
            else self._no_noise

    def _log_rows(self, times, s):
        """The log's rows at `times` (`KernelLog`): the observables, which the state holds
        from one update to the next."""
        return np.repeat(s[:self._observed, None], times.size, axis=1)

    def _update(self, context, discrete_state):
        t = context.get_time()
        o = self._offsets
        self._log_until(t, self._state(context))
        s = self.kernels.estimate(t, self._state(context), self._noise(context))
        if self.ekf is not None:
            t_ekf = t - self.offset + self._ekf_offset
            ne = self.ekf.n
            x = s[o["estimate"]:o["estimate"] + ne]
            if not s[o["clear"]]:  # a guard fails: the reference's words for it
                self._ekf_failure(s, x, t_ekf)
            law_input = self._to_law @ x
        else:
            law_input = s[o["at_law"]:o["at_law"] + len(self.tfl.form.x)]
        if self.controller.guard is not None:
            self.controller.guard(law_input, t)
        coordinates = self._no_coordinates if self._kernel_coordinates else \
            self.tfl.with_coordinates(law_input)[len(law_input):]
        held = s[o["input"]:o["input"] + self._inputs_size].copy()
        s = self.kernels.control(t, s, coordinates)
        if not s[o["clear"]]:  # a check fails: the reference's, in its order
            self._control_failure(context, s, t, held)
        discrete_state.get_mutable_vector(self._state_index).set_value(s)

    def _ekf_failure(self, s, x, t_ekf):
        """The EKF's check that failed after its update at `t_ekf`, raised as the reference
        raises it (singular innovation covariance, a non-finite estimate, the guard)."""
        o, ne = self._offsets, self.ekf.n
        P = s[o["covariance"]:o["covariance"] + ne * ne].reshape(ne, ne)
        try:
            if s[o["solve"]] == 0.0:
                raise self.ekf.diverged(t_ekf, "the innovation covariance is singular")
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
                raise self.ekf.diverged(t_ekf, "the estimate became non-finite")
            self.ekf.raise_verdict(int(s[o["verdict"]]), int(s[o["verdict_index"]]), x, P,
                                   float(s[o["nis"]]), int(s[o["beyond"]]), t_ekf)
        except ValueError as err:
            err.event_time = t_ekf  # the reference's EKF fails at its own instant
            raise

    def _control_failure(self, context, s, t, held):
        """The check of the event's second half that the kernel flagged, raised as the
        reference raises it: a blow-up before or after the law's instant, a singular D,
        the steering at 90 deg."""
        o = self._offsets
        nx = len(self.tfl.form.x)
        t_k = t - self.offset
        if not np.all(np.isfinite(s[o["at_law"]:o["at_law"] + nx])):
            raise self._blow_up(s, t_k, self.offset, self._state(context)[o["state"]:][:nx],
                                held)
        if not np.all(np.isfinite(s[o["state"]:o["state"] + nx])):
            raise self._blow_up(s, t, self.period - self.offset, s[o["at_law"]:][:nx],
                                s[o["input"]:o["input"] + self._inputs_size])
        self.tfl.check_decoupling(float(s[o["det"]]), bool(s[o["b_finite"]]), t=t)
        check_steering(float(s[o["at_law"] + _STEERING_STATE]), t)
        t_next = t - self.offset + self.period
        try:
            check_steering(float(s[o["state"] + _STEERING_STATE]), t_next)
        except ValueError as err:
            err.event_time = t_next
            raise

    _no_coordinates = np.zeros(0)

    def _blow_up(self, s, t, span, x, w) -> BlowUp:
        """The car from `x` at t [s] over `span` s under the held `w` came out non-finite
        (`kernel_blow_up`: that stretch re-integrated finely)."""
        w = np.array(w)
        P = s[self._offsets["parameters"]:].copy()
        return kernel_blow_up(self, self._state_index, s,
                              [slice(self._offsets["state"], self._offsets["state"] + len(x))],
                              [(t, np.array(x))],
                              lambda t, x, h: self.kernels.substep(t, x, w, h, P), t, span,
                              "the car's")

    def set_state(self, root_context, x0, estimate0=None):
        """Start the car at the extended state `x0`, the EKF (if any) at `estimate0` with
        its P0, the command at zero (as the reference law's held state)."""
        o = self._offsets
        s = np.zeros(self._size)
        s[o["state"]:o["state"] + len(x0)] = x0
        if self.ekf is not None:
            ne = self.ekf.n
            s[o["estimate"]:o["estimate"] + ne] = estimate0
            s[o["covariance"]:o["covariance"] + ne * ne] = self.ekf.P0.reshape(-1)
        s[o["parameters"]:] = self._parameter_values
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(self._state_index, s)

    def prime_samples(self, root_context):
        """Hold the IPS sample of the current state, like
        `cvdrake.diagrams.simulation.prime_sample_holds` does for ZeroOrderHolds."""
        ctx = self.GetMyMutableContextFromRoot(root_context)
        self._log_reset()
        ctx.SetDiscreteState(self._state_index, self.kernels.prime(
            ctx.get_time(), self._state(ctx), self._noise(ctx)))

    def _calc_observables(self, context, output):
        output.SetFromVector(self._state(context)[:self._observed])


class SampledCarLoop(Diagram):
    """The fast engine's car loop (module doc): a `CarLoopKernel` (same arguments) and the
    split of its observables into output ports ``state`` (NX), ``input`` (w, M),
    ``transformed``, ``auxiliary`` (the law's held outputs), ``estimate``, ``covariance``,
    ``innovation``, ``nis`` (the EKF's; zeros without an EKF) and ``measurement`` (the IPS
    sample; zeros without an EKF). At the sample times it shows what the reference does, to
    the accuracy of its RK4 steps."""

    def __init__(self, truth, controller, **kwargs):
        Diagram.__init__(self)
        builder = DiagramBuilder()
        self.kernel = builder.AddNamedSystem("kernel", CarLoopKernel(truth, controller,
                                                                     **kwargs))
        export_observables(builder, self.kernel)
        builder.BuildInto(self)
        self.set_name("fast car loop")

    def set_state(self, root_context, x0, estimate0=None):
        """As `CarLoopKernel.set_state`."""
        self.kernel.set_state(root_context, x0, estimate0)
