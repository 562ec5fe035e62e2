"""The fast engine of a rotor failing in flight (`cvdrake.diagrams.fault_recovery`): the
vehicle, the cascade (fused path-following outer loop, class-C_R inner loop), the
chapter-5 law, the detector and the switch in one float-only LeafSystem whose update runs
numba kernels generated from the reference systems' formulas and the shared sampled
algorithms (`cvdrake.sampled`: the detector's and the switch's steps, the TFL command,
RK4).

The reference loop at every sample t_m = m T (T = 1 ms; the noise sources draw before the
discrete updates of an instant, every system reads the values from before them):

    the inner law   reads the IMU hold (x(t_{m-1}) and the noise of m - 1) and the held
                    attitude reference, and holds the nominal (u_t, tau) to t_{m+1}
    the chapter-5   reads the IMU's angles and rates of the same hold, the IPS (x at the
    law             last multiple of 10 ms before t_m, the noise drawn at the last one up
                    to t_m) and the switch's zeta at t_m, and holds its w
    the switch      takes the detector's report, steps its integrators to t_m
    the detector    compares the model speeds with the speeds measured at t_{m-1}, steps
                    its model on the pwm the vehicle ran on since
    the vehicle     runs on the switch's command from t_m: the nominal one, or after the
                    switch the input map of (zeta1(t_m), w's torques)
    the holds       take their samples of x(t_m) (the IPS every 10 ms), the noise of m
    the outer loop  updates at 10 ms j + 0.1 ms from the IPS sample of 10 ms j.

`SampledFaultRecovery` does the 100 samples of 100 ms (ten outer updates) in one event at
100 ms j + 0.5 ms, integrating the vehicle core by RK4 steps (as `cvdrake.diagrams.fast`,
its noise and logs as there). The state keeps the block's start time, x at its 101 sample
times, the holds after each sample, the outer loop's commands, and the numbers a user
sets (gains, the detector's threshold, persistence and latency, the vehicle's
parameters), so one compiled kernel serves every value of them. A sample where the
chapter-5 law's checks fail, another rotor is reported, or the state leaves the finite
stops the run with the reference's own error at that sample's instant.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from cvdrake.controllers.fault_tolerant import FAILED_ROTOR, check_reported_rotor
from cvdrake.fault_detection import DETECTOR_STATE_SIZE
from cvdrake.kernels import glue_sources, kernel_module, warm_up
from cvdrake.sampled import REFINE, SOURCES, Layout
from cvdrake.sensors import IMU_PERIOD, IPS_PERIOD, MOTOR_SPEED_PERIOD, EulerFromState
from cvdrake.tfl import SINGULAR_RATIO
from cvdrake.diagrams import fast, fast_cv
from cvdrake.diagrams.fast import (
    MAX_SUBSTEPS,
    BlockKernel,
    MAX_TURN_PER_STEP,
    FastEngineUnavailable,
    note_line,
    KernelDiagram,
    fast_symbolic_form,
    fused_outer_functions,
    kernel_blow_up,
    law_function,
    motor_lags,
    observables_at_times,
    vehicle_functions,
)
from cvdrake.diagrams.fast_law import (coordinate_kernel, guard_constants, guard_disagreement,
                                       law_kernel)
from cvdrake.diagrams.monitor import BlowUp

__all__ = ["FaultRecoveryKernel", "SampledFaultRecovery"]

_BLOCK = fast.BLOCK  # samples per event
_NL = 14  # the chapter-5 law's state: (Phi, Omega, chi, chi', zeta1, zeta2)
# RK4 steps per sample, the motors' lags taken exactly (`motor_lags`): the body spinning at
# ~15 rad/s after the switch sets them (a 6 s run within ~1e-7 m of the reference at
# three, 1.4e-8 m at six; through the switch's first 0.5 s 2e-9 at three, 9e-9 at two)
RECOVERY_SUBSTEPS = 3
_SWITCH_STATE = 5  # zeta1, zeta2, their time, mode, switch time
_KEPT = fast.kept_layout(_BLOCK // fast.IPS_SAMPLES)
# the noise inputs in the kernel's argument order
_NOISE_SIZES = fast.block_inputs(_BLOCK, {"noise": "imu", "motor_noise": "motor_speeds",
                                          "ips_noise": "ips"})
_DETECTOR_NUMBERS = ("THRESHOLD_AT", "PERSISTENCE_AT", "LATENCY_AT", "MODEL_STEP_AT",
                     "SPEED_PER_PWM_AT")


# --- kernel glue: numba-compatible, compiled with the generated formulas and the glue of
# `cvdrake.diagrams.fast` (the inner law, the outer loop, the core) and of
# `cvdrake.diagrams.fast_cv` (the chapter-5 law `tfl_law`, its checks `sample_fails`).
# Record: the inner loop's holds (R_IMU 18, R_REF 15, R_CMD 4: the nominal command,
# R_NOISE 6, R_BIAS 3, R_FILTER 0), R_U (4: the command the vehicle runs on to the next
# sample), the chapter-5 law's (R_W, R_CH, R_V, R_LAW, R_DET, R_BF), the IPS hold (R_IPS,
# then R_IPSN its noise), the motor speeds measured (R_SPEEDS), the detector's state
# (R_DETECTOR), the switch's (R_SWITCH), a rotor reported other than FAILED_ROTOR
# (R_WRONG, 0: none). State: [T0, x at T0 + k T (k = 0..NB), NB records, KEPT, P].

def rate(t, x, z, P):
    """The core's rate at x: `z` is the stretch's `core_point` (the held input, the core's
    numbers), whose x each call overwrites and whose time stays the start of the stretch
    being integrated, so the core's switches in time (the rotor failing at P[P_FAILURE])
    are as they are there: a failure at a sample instant acts from that instant on and
    not at the last stage of the step before it (where the reference's error-controlled
    steps resolve it)."""
    z[1:1 + NC] = x
    return core_rhs(z)


def advance_sample(t, x, w, steps, P):
    """x(t + PERIOD) under the core input w held from x(t) by `steps` RK4 steps, split at
    the failure time P[P_FAILURE] where it falls inside the sample."""
    z = core_point(t, x, w, P)
    failure = P[P_FAILURE]
    if t < failure < t + PERIOD:
        span = failure - t
        x = advance(t, x, z, span, steps, P)
        z[0] = failure
        return advance(failure, x, z, PERIOD - span, steps, P)
    return advance(t, x, z, PERIOD, steps, P)


def motor_noise(block, k):
    if HAS_MOTOR_NOISE:
        return block[4 * k:4 * k + 4].copy()
    return np.zeros(4)


def extended_state(t, record, ips_noise, P):
    """What the chapter-5 law reads at t after the sample of `record`: the IMU's angles
    and rates, the IPS's position and velocity plus `ips_noise`, the switch's zeta at t."""
    z = np.empty(NL)
    point = np.empty(19)
    point[0] = t
    point[1:19] = record[R_IMU:R_IMU + 18]
    z[0:3] = imu_euler(point) + record[R_NOISE + 3:R_NOISE + 6]
    z[3:6] = record[R_IMU + 9:R_IMU + 12] + record[R_NOISE:R_NOISE + 3]
    z[6:12] = record[R_IPS:R_IPS + 6] + ips_noise
    z[12:14] = switch_zeta(record[R_SWITCH:R_SWITCH + 5], record[R_CMD], record[R_W], t)
    return z


def recovery_sample(t, x, previous, noise, speed_noise, ips_noise, command, first, P):
    record = np.zeros(RECORD)
    c = controller(t, previous, P)  # the cascade's inner law: the nominal command
    record[R_CMD] = command[0]
    record[R_CMD + 1:R_CMD + 4] = c[0:3]
    w = law_sample(t, extended_state(t, previous, ips_noise, P), previous, record, P)
    switch = previous[R_SWITCH:R_SWITCH + 5]
    rotor = 0.0
    if switch[3] == 0.0:
        rotor = detector_report(previous[R_DETECTOR:R_DETECTOR + ND], t, P[LATENCY_AT])
        if rotor != 0.0 and rotor != FAILED:
            record[R_WRONG] = rotor
    record[R_SWITCH:R_SWITCH + 5] = switch_step(switch, previous[R_CMD], previous[R_W], rotor,
                                                t)
    # the vehicle's outputs before this instant's updates: under the command held since
    # the last sample
    held = core_point(t, x, core_input(t, previous[R_U:R_U + 4], P), P)
    outputs = core_outputs(held)
    record[R_DETECTOR:R_DETECTOR + ND] = detector_step(
        previous[R_DETECTOR:R_DETECTOR + ND], previous[R_SPEEDS:R_SPEEDS + 4],
        outputs[PWM:PWM + 4] * P[SPEED_PER_PWM_AT], t, P[THRESHOLD_AT], P[PERSISTENCE_AT],
        P[MODEL_STEP_AT])
    record[R_U:R_U + 4] = switch_command(record[R_SWITCH:R_SWITCH + 5],
                                         record[R_CMD:R_CMD + 4], w,
                                         P[P_INPUT_MAP:P_INPUT_MAP + 12].reshape(4, 3))
    state = core_state(held)
    record[R_IMU:R_IMU + 18] = state
    record[R_REF:R_REF + 15] = sampled_reference(t, command, P)
    record[R_NOISE:R_NOISE + 6] = noise
    record[R_SPEEDS:R_SPEEDS + 4] = outputs[SPEEDS:SPEEDS + 4] + speed_noise
    if first:
        record[R_IPS:R_IPS + 6] = state[12:18]
        record[R_IPSN:R_IPSN + 6] = ips_noise
    else:
        record[R_IPS:R_IPS + 12] = previous[R_IPS:R_IPS + 12]
    return record, advance_sample(t, x, core_input(t, record[R_U:R_U + 4], P),
                                  rotation_substeps(state[9:12], P), P)


def block_step(j, count, s, block, motor_block, ips_noise):
    out = s.copy()
    P = s[PARAMETERS:]
    out[0] = j * NB * PERIOD
    x = s[1 + NB * NC:1 + (NB + 1) * NC].copy()
    previous = s[RECORDS + (NB - 1) * RECORD:RECORDS + NB * RECORD].copy()
    out[1:1 + NC] = x
    command = s[KEPT + K_CMD:KEPT + K_CMD + NCMD].copy()
    for k in range(count):  # the block's samples up to the run's end
        t = (j * NB + k) * PERIOD
        # every NO samples the outer loop's update from the IPS sample; that sample takes
        # the command held before it
        used = command
        if k % NO == 0:
            command = block_outer_update(t, k // NO, command, out, x, ips_noise, P)
        i = 9 * (k // NO)
        record, x_next = recovery_sample(
            t, x, previous, block_noise(block, k), motor_noise(motor_block, k),
            ips_noise[i:i + 6], used, k % NO == 0, P)
        if record[R_WRONG] != 0.0 or sample_fails(record, x_next, P):
            # keep sample k's record, hold its state and name it
            for rest in range(k, NB):
                out[RECORDS + rest * RECORD:RECORDS + (rest + 1) * RECORD] = record
                out[1 + (rest + 1) * NC:1 + (rest + 2) * NC] = x
            out[KEPT + K_FAILED] = k
            return out
        x = x_next
        out[RECORDS + k * RECORD:RECORDS + (k + 1) * RECORD] = record
        out[1 + (k + 1) * NC:1 + (k + 2) * NC] = x
        previous = record
    out[KEPT + K_CMD:KEPT + K_CMD + NCMD] = command  # still held at the next block's first
    out[KEPT + K_FAILED] = NB
    return out


def prime(t, s, block, motor_block, ips_noise):
    """The holds primed at t with the samples of the current state (the cascade's command
    for the true start state, the chapter-5 law's held output at zero, the detector and
    the switch as `set_state` left them)."""
    out = s.copy()
    P = s[PARAMETERS:]
    x = s[1 + NB * NC:1 + (NB + 1) * NC].copy()
    out[0] = t - NB * PERIOD
    record = s[RECORDS + (NB - 1) * RECORD:RECORDS + NB * RECORD].copy()
    state = core_state(core_point(t, x, np.zeros(NW), P))
    record[R_IMU:R_IMU + 18] = state
    command = prime_outer_loop(t, out, state, ips_noise, P)
    record[R_REF:R_REF + 15] = sampled_reference(t, command, P)
    record[R_NOISE:R_NOISE + 6] = block_noise(block, 0)
    c = controller(t, record, P)
    record[R_CMD] = command[0]
    record[R_CMD + 1:R_CMD + 4] = c[0:3]
    record[R_U:R_U + 4] = record[R_CMD:R_CMD + 4]
    outputs = core_outputs(core_point(t, x, core_input(t, record[R_U:R_U + 4], P), P))
    record[R_SPEEDS:R_SPEEDS + 4] = outputs[SPEEDS:SPEEDS + 4] + motor_noise(motor_block, 0)
    record[R_IPS:R_IPS + 6] = state[12:18]
    record[R_IPSN:R_IPSN + 6] = ips_noise[0:6]
    record[R_BF] = 1.0
    for k in range(NB):
        out[RECORDS + k * RECORD:RECORDS + (k + 1) * RECORD] = record
        out[1 + k * NC:1 + (k + 1) * NC] = x
    return out


def observables_at(t, s):
    m = sample_index(t, s)
    x = s[1 + m * NC:1 + (m + 1) * NC].copy()
    k = RECORDS + hold_index(t, s) * RECORD
    record = s[k:k + RECORD].copy()
    P = s[PARAMETERS:]
    point = core_point(t, x, core_input(t, record[R_U:R_U + 4], P), P)
    outputs = core_outputs(point)
    out = np.empty(NOBSERVED)
    out[0:18] = core_state(point)
    out[18:22] = record[R_U:R_U + 4]
    out[22:26] = outputs[PWM:PWM + 4]
    out[26:30] = outputs[FORCES:FORCES + 4]
    out[30:34] = record[R_SPEEDS:R_SPEEDS + 4]
    out[34:38] = detector_residuals(record[R_DETECTOR:R_DETECTOR + ND],
                                    record[R_SPEEDS:R_SPEEDS + 4])
    out[38] = record[R_SWITCH + 3]
    out[39] = record[R_SWITCH + 4]
    out[40] = record[R_DETECTOR + 10]
    out[41] = record[R_DETECTOR + 11]
    out[42:42 + NL] = extended_state(t, record, record[R_IPSN:R_IPSN + 6], P)
    k = 42 + NL
    out[k:k + TOTAL] = record[R_CH:R_CH + TOTAL]
    out[k + TOTAL:k + TOTAL + M] = record[R_W:R_W + M]
    out[k + TOTAL + M:k + TOTAL + M + 4] = record[R_CMD:R_CMD + 4]
    return out


_GLUE = (rate, advance_sample, motor_noise, extended_state, recovery_sample, block_step, prime,
         observables_at, observables_at_times)
# read now: the kernels run the code imported
_GLUE_SOURCES = (glue_sources((
    fast.core_input, fast.core_point, fast.substep, fast.rotation_substeps,
    fast.measured_imu, fast.posterior, fast.estimate_read, fast.law_input, fast.law_point,
    fast.law_at, fast.controller, fast.sampled_reference, fast.block_noise, fast.outer_point,
    fast.outer_command, fast.block_outer_update, fast.prime_outer_loop, fast.sample_index,
    fast.hold_index,
    fast_cv.tfl_law, fast_cv.law_sample, fast_cv.sample_fails)) + glue_sources(_GLUE)
    + tuple(SOURCES[n] for n in ("rk4", "rk4_lagged", "advance", "detector_step",
                                 "detector_report", "detector_residuals", "switch_zeta",
                                 "switch_step", "switch_command")))


class FaultRecoveryKernel(BlockKernel):
    """The loop of `cvdrake.diagrams.fault_recovery` on the fast engine (module doc);
    float-only (analysis uses the reference systems it is made from).

    Arguments: `vehicle`, the quadrotor's `VehicleDiagram` with the rotor that fails (its
    core, allocation and sensors' models are used; the block itself is not added);
    `inner`, the cascade's class-C_R law; `outer`, its path-following outer loop (100 Hz);
    `law`, the chapter-5 `TFLController` (1 kHz, offset 0); `detector`, a
    `RotorFailureDetector` (1 kHz); `input_map` (4, 3), the switch's; `noise`: which of
    the inputs ``noise`` (60: ten samples of IMU rate (3) and angle (3) noise),
    ``ips_noise`` (9) and ``motor_noise`` (40: ten samples of 4) to declare (a set).

    Output port ``observables``, laid out as `layout`: ``state`` (18), ``thrust_torque``
    (4, the command the vehicle runs on), ``pwm``, ``rotor_forces``, ``motor_speeds``
    (measured), ``residuals`` (4 each), ``mode``, ``switched_at``, ``declared_at``,
    ``residual_peak`` (1 each), ``extended`` (14), ``transformed`` (the law's chains),
    ``input`` (its w), ``nominal`` (4, the cascade's command).
    """

    def __init__(self, vehicle, inner, outer, law, detector, input_map, *,
                 noise=frozenset()):
        LeafSystem.__init__(self)
        if vehicle.motors is None or vehicle.motors.failed_rotor != FAILED_ROTOR:
            raise ValueError(f"FaultRecoveryKernel: the vehicle must have rotor motors and "
                             f"rotor {FAILED_ROTOR} failing")
        if vehicle.noise.has_gyro_bias:
            raise FastEngineUnavailable("the fast engine's recovery loop reads the IMU "
                                        "without a gyro bias")
        for name, system in (("chapter-5 law", law), ("detector", detector)):
            period = law.period if system is law else system.period
            if period is None or not np.isclose(period, IMU_PERIOD, rtol=1e-12, atol=0.0):
                raise FastEngineUnavailable(f"the fast engine runs the {name} at the IMU's "
                                            f"instants (every {IMU_PERIOD * 1e3:g} ms)")
        if not np.isclose(MOTOR_SPEED_PERIOD, IMU_PERIOD, rtol=1e-12, atol=0.0):
            raise FastEngineUnavailable("the fast engine samples the motor speeds with the IMU")
        if law.guard is not None and getattr(law.guard, "bounds", None) is None:
            raise FastEngineUnavailable("the chapter-5 law's guard has no bounds the kernel "
                                        "can check")
        self.vehicle, self.inner, self.outer, self.law, self.detector = (
            vehicle, inner, outer, law, detector)
        self.period, self.block = IMU_PERIOD, _BLOCK
        core, functions, allocation_numbers = vehicle_functions(vehicle)
        out_names = list(core.outputs)
        at = np.cumsum([0] + [len(core.outputs[n]) for n in out_names])
        where = dict(zip(out_names, at[:-1]))
        nc, nw = len(core.state), len(core.inputs)
        self._nc = nc
        inner_form, entry, shown, _ = law_function(inner)
        if shown or inner.STATE_SIZE:
            raise FastEngineUnavailable("the fast engine's recovery loop runs a class-C_R "
                                        "inner law without state")
        functions.append(entry)
        outer_functions, outer_offset, outer_parameters, _ = fused_outer_functions(
            outer, None, IPS_PERIOD, self.period)
        functions += outer_functions
        from pydrake.symbolic import MakeVectorVariable, Variable

        from cvdrake.controllers.position import COMMAND_SIZE, carried_reference
        t, cmd = Variable("t"), MakeVectorVariable(COMMAND_SIZE, "command")
        functions.append(("carried", carried_reference(cmd, t), [t, *cmd]))
        euler = fast_symbolic_form("IMU's angles", EulerFromState())
        functions.append(("imu_euler", euler.outputs["euler"], euler.variables))
        tfl = law.tfl
        coordinates = coordinate_kernel(tfl)
        functions += list(coordinates.functions)
        law_functions, law_glue, law_constants, law_imports = law_kernel(law)
        functions += law_functions
        m, total = law_constants["M"], law_constants["TOTAL"]
        input_map = np.asarray(input_map, float)
        if len(tfl.form.x) != _NL or input_map.shape != (4, m) or m != 3:
            raise ValueError("FaultRecoveryKernel: the chapter-5 law takes the extended state "
                             "(14) and has 3 inputs, the input map is (4, 3)")
        self._sample = Layout([
            ("R_IMU", 18), ("R_REF", 15), ("R_CMD", 4), ("R_NOISE", 6), ("R_BIAS", 3),
            ("R_FILTER", 0), ("R_U", 4), ("R_W", m), ("R_CH", total), ("R_V", m),
            ("R_LAW", _NL), ("R_DET", 1), ("R_BF", 1), ("R_ZETA", m), ("R_IPS", 6),
            ("R_IPSN", 6),
            ("R_SPEEDS", 4), ("R_DETECTOR", DETECTOR_STATE_SIZE),
            ("R_SWITCH", _SWITCH_STATE), ("R_WRONG", 1)])
        record = self._sample.size()
        # the numbers a user sets, data of the kernel: the inner law's, the outer loop's,
        # the core's, the chapter-5 law's gains and model, its singularity bound, the
        # detector's, the failure time (the core's too, where its steps split), the
        # allocation's, the RK4 steps per sample, the switch's input map (4, 3), the path
        # coordinates' data
        self._parameters = Layout([
            ("P_INNER", len(inner_form.parameter_values)),
            ("P_OUTER", len(outer_parameters)), ("P_CORE", len(core.parameter_values)),
            ("P_COMMAND", law_constants["NCOMMAND"]), ("P_LAW", len(tfl.parameter_values)),
            ("P_SINGULAR", 1),
            *((name, 1) for name in _DETECTOR_NUMBERS), ("P_FAILURE", 1),
            ("P_ALLOC", len(allocation_numbers)), ("P_SUBSTEPS", 1), ("P_LAG_TAU", 1),
            ("P_INPUT_MAP", 12),
            ("P_PATH", len(coordinates.data))])
        lags, lag_at, lag_tau = motor_lags(vehicle)
        self.substeps = RECOVERY_SUBSTEPS if lags else 1
        self.parameters = np.concatenate([
            inner_form.parameter_values, outer_parameters, core.parameter_values,
            law.command_numbers, tfl.parameter_values,
            [SINGULAR_RATIO * tfl.det_scale],
            [detector.threshold, detector.persistence, detector.latency, detector.model_step,
             detector.params.motor_speed_per_pwm], [vehicle.motors.failure_time],
            allocation_numbers, [self.substeps], [lag_tau], input_map.ravel(),
            coordinates.data])
        p = self._parameters.offsets()
        self._records = 1 + (_BLOCK + 1) * nc
        self._kept = self._records + _BLOCK * record
        self._parameters_at = self._kept + _KEPT.size()
        self._size = self._parameters_at + self._parameters.size()
        total_observed = 42 + _NL + total + m + 4
        self.layout = [("state", 18), ("thrust_torque", 4), ("pwm", 4), ("rotor_forces", 4),
                       ("motor_speeds", 4), ("residuals", 4), ("mode", 1),
                       ("switched_at", 1), ("declared_at", 1), ("residual_peak", 1),
                       ("extended", _NL), ("transformed", total), ("input", m),
                       ("nominal", 4)]
        constants = {
            "NC": nc, "NW": nw, "NB": _BLOCK, "NO": fast.IPS_SAMPLES,
            "NU": _BLOCK // fast.IPS_SAMPLES, "PERIOD": self.period, "NL": _NL,
            "RECORD": record, "RECORDS": self._records, "KEPT": self._kept,
            "PARAMETERS": self._parameters_at, "NOBSERVED": total_observed,
            **self._sample.offsets(), **_KEPT.offsets(),
            # the inner loop's glue (`cvdrake.diagrams.fast`): raw IMU, a fused outer loop
            "NP_LAW": len(inner_form.parameter_values), "NP_OUTER": len(outer_parameters),
            "NP_CORE": len(core.parameter_values), "CORE_AT": p["P_CORE"],
            "NP_TRAJ": 0, "TRAJ_AT": p["P_CORE"], "NP_REF": 0, "REF_AT": p["P_CORE"],
            "NT": 0, "ESTIMATOR": 0, "NF": 0, "NLS": 0, "R_LAW_STATE": 0, "NP_FILTER": 0,
            "FILTER_AT": p["P_COMMAND"],
            "HAS_OUTER_LOOP": True, "OUTER_OFFSET": outer_offset, **fast.COMMAND_CONSTANTS,
            "HAS_NOISE": "noise" in noise, "HAS_MOTOR_NOISE": "motor_noise" in noise,
            "ALLOCATION_OUTSIDE_CORE": bool(vehicle.model.allocation_outside_core),
            "NP_ALLOC": len(allocation_numbers), "ALLOC_AT": p["P_ALLOC"],
            "SUBSTEPS_AT": p["P_SUBSTEPS"], "MAX_TURN": MAX_TURN_PER_STEP,
            "NLAG": lags, "LAG_AT": lag_at, "LAG_TAU_AT": p["P_LAG_TAU"],
            "MAX_SUBSTEPS": MAX_SUBSTEPS, "REFINE": REFINE,
            # the chapter-5 law's (`cvdrake.diagrams.fast_cv`) and the detector's
            "NZ": len(tfl.coordinates), "NPL": len(tfl.parameter_values),
            "NPATH": len(coordinates.data), "P_PATH": p["P_PATH"],
            **{name: p[name] for name in ("P_COMMAND", "P_LAW", "P_SINGULAR", "P_FAILURE",
                                          *_DETECTOR_NUMBERS)},
            **guard_constants(law), **law_constants, **coordinates.constants,
            "ND": DETECTOR_STATE_SIZE,
            "FAILED": float(FAILED_ROTOR), "P_INPUT_MAP": p["P_INPUT_MAP"],
            "PWM": int(where["pwm"]), "FORCES": int(where["rotor_forces"]),
            "SPEEDS": int(where["motor_speeds"])}
        constants.update(fast.row_cuts(_NOISE_SIZES))
        default = np.zeros(self._size)
        default[self._parameters_at:] = self.parameters
        from numba.core.errors import NumbaError  # numba is loaded with the first kernel

        try:
            self.kernels = kernel_module("fault_recovery", functions,
                                         law_glue + coordinates.glue + _GLUE_SOURCES +
                                         fast.batch_glue(_NOISE_SIZES), constants, law_imports)
            warm_up(self.kernels, self._warm_up_calls(default, _NOISE_SIZES))
        except (OSError, RuntimeError, ValueError, NumbaError) as err:
            raise FastEngineUnavailable(f"no kernel for the fast engine ({note_line(err)})"
                                        ) from None
        self._declare_block_kernel("fast recovery loop", default, _NOISE_SIZES, noise,
                                   total_observed)
        self.failed_index = self._kept + _KEPT.offset("K_FAILED")

    def _check(self, j, before, s):
        failed = self.failed_sample(s)
        if failed < _BLOCK:
            self._raise_at(s, j, failed)

    def _record(self, s, k):
        size = self._sample.size()
        return s[self._records + k * size:self._records + (k + 1) * size]

    def _raise_at(self, s, j, k):
        """The reference's error at sample k of block j, which the kernel stopped: another
        rotor reported, the chapter-5 law's own checks, or the state not finite."""
        t = (j * _BLOCK + k) * self.period
        self._log_until(t, s)  # the block's samples up to this one are the reference's
        record = self._record(s, k)
        try:
            check_reported_rotor(float(record[self._sample["R_WRONG"]][0]), t)
        except ValueError as err:
            err.event_time = t  # the reference's switch fails at its own sample
            raise
        fast_cv.check_law_sample(self.law, record, self._sample.offsets(), t)
        at = 1 + (k + 1) * self._nc
        if not np.all(np.isfinite(s[at:at + self._nc])):
            raise self._blow_up(s, j, k)
        raise guard_disagreement(t, "the chapter-5 law's")

    def _blow_up(self, s, j, k) -> BlowUp:
        """Sample k of block j came out non-finite (`kernel_blow_up`)."""
        nc = self._nc
        slots = [slice(1 + m * nc, 1 + (m + 1) * nc) for m in range(_BLOCK + 1)]
        samples = [((j * _BLOCK + m) * self.period, s[slots[m]].copy()) for m in range(k + 1)]
        t = samples[-1][0]
        P = s[self._parameters_at:].copy()
        z = self.kernels.core_point(t, samples[-1][1], self.kernels.core_input(
            t, self._record(s, k)[self._sample["R_U"]].copy(), P), P)  # held (`rate`)
        return kernel_blow_up(self, self._state_index, s, slots, samples,
                              lambda t, x, h: self.kernels.rk4(t, x, z, h, P), t, self.period,
                              "the vehicle's")

    def set_state(self, root_context, x0):
        """Start the rigid body at `x0` (18), the motors at hover, the detector and the
        switch at their initial states; `prime_samples` then fills the holds."""
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(
            self._state_index, self.initial_state(x0))

    def initial_state(self, x0):
        """The kernel's state as `set_state` sets it."""
        s = np.zeros(self._size)
        nc = self._nc
        s[1 + _BLOCK * nc:1 + (_BLOCK + 1) * nc] = self.vehicle.core_state(x0)
        last = self._record(s, _BLOCK - 1)  # a view
        last[self._sample["R_DETECTOR"]] = self.detector.CreateDefaultContext() \
            .get_discrete_state(0).CopyToVector()
        last[self._sample["R_SWITCH"]] = [0.0, 0.0, 0.0, 0.0, -1.0]
        s[self._parameters_at:] = self.parameters
        return s


class SampledFaultRecovery(KernelDiagram):
    """The fast engine's recovery loop (module doc): a `FaultRecoveryKernel` (same
    arguments) and the split of its observables into output ports named as its layout.
    Inputs as the kernel's. Exact at the sample times, to the accuracy of its RK4
    steps."""

    def __init__(self, *args, **kwargs):
        KernelDiagram.__init__(self, FaultRecoveryKernel(*args, **kwargs),
                               "fast recovery loop")
        self.vehicle, self.substeps = self.kernel.vehicle, self.kernel.substeps

    def set_state(self, root_context, x0):
        """As `FaultRecoveryKernel.set_state`."""
        self.kernel.set_state(root_context, x0)
