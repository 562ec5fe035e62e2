"""The fast engine of chapter 4's loop (`cvdrake.diagrams.cv`): the path-following law
(4.23), the thrust integrators, the truth and its sensors in one float-only LeafSystem
whose update runs numba kernels generated from the reference systems' formulas.

The reference loop at every law sample t_m = m T (T = 1 ms; Drake's random sources draw
before the discrete updates of an instant, the holds update together):

    the law       reads the holds as they were before t_m: the IMU's angles and rates of
                  x(t_{m-1}) plus the noise sample of m - 1 (its primed sample at m = 0),
                  the IPS's position and velocity of x at the last multiple of 10 ms before
                  t_m plus the IPS noise drawn at the last multiple up to t_m, and zeta: the
                  integrators' (zeta1, zeta2)(t_m), or the thrust sensor's hold (thrust of
                  the measured motor speeds of m - 1) and the backward difference of its
                  two samples before (zero until it has two); or, measured by state, the
                  Euler chart of x(t_m); it holds w_m = (u_d, tau) to t_{m+1}
    the holds     take their samples of x(t_m) (the IPS every 10 ms), the noise of m
    between       the truth (vehicle core or rigid body) and the integrators zeta1'' = u_d
                  integrate with u_t = zeta1 and tau held.

`SampledCVLoop` does the 100 samples of 100 ms (ten IPS samples) in one event at
100 ms j + 0.5 ms (the noise drawn in blocks of 100 ms, the reference's samples:
`cvdrake.diagrams.fast.NoiseDraws`) and integrates by classical RK4 steps (`substeps` per
sample). The state keeps the block's start time, the truth and zeta at its 101 sample
times and the holds after each sample's update, so every output at a sample time (where
Drake logs, before that instant's updates) is the reference's there; the kernel logs its
own ports there (`cvdrake.diagrams.fast.KernelLog`). The kernel checks every sample
against the law's guard (its `bounds`), det D and a finite state; at a sample that
fails, the reference's own functions (the controller's `guard`, `check_decoupling`)
raise, so a run stops with the same message at the same instant.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem

from cvdrake.kernels import glue_sources, kernel_module, warm_up
from cvdrake.plants import EulerStateFromRigidBody
from cvdrake.sensors import IMU_PERIOD, EulerFromState, ThrustFromMotorSpeeds
from cvdrake.sampled import REFINE, SOURCES, Layout
from cvdrake.tfl import SINGULAR_RATIO
from cvdrake.diagrams.fast import (
    BlockKernel,
    FastEngineUnavailable,
    batch_glue,
    block_inputs,
    row_cuts,
    allocation_function,
    note_line,
    KernelDiagram,
    fast_symbolic_form,
    kernel_blow_up,
    kernel_law_stop,
    sample_substeps,
    core_input,  # kernel glue shared with the inner loop's: the allocation, the same block
    hold_index,  # layout of times
    observables_at_times,  # log rows
    sample_index,
    BLOCK,
    IPS_SAMPLES,
)
from cvdrake.diagrams.fast_law import (coordinate_kernel, guard_constants, guard_disagreement,
                                       kernel_guard, law_kernel)
from cvdrake.diagrams.monitor import BlowUp

__all__ = ["CVLoopKernel", "SampledCVLoop", "check_law_sample"]

_BLOCK = BLOCK  # samples per event
_NL = 14  # the law's state: (Phi, Omega, chi, chi', zeta1, zeta2)


# --- kernel glue: numba-compatible, compiled together with the generated formulas ---------
# Generated: core_rhs / core_state / core_outputs([t, x (NC), u (NW), the core's numeric
# parameters (NPC)]); allocate([t, u_rb (4), its numbers (NP_ALLOC)]) -> NW (an
# allocation outside the core); chart([t, state (18)]) -> 12 (Euler chart);
# imu_euler([t, state (18)]) -> 3; thrust_of_speeds([t, speeds (4), the pwm map's numbers
# (NP_THRUST)]) -> 1; the law's
# tfl_command and tfl_coordinates (`cvdrake.diagrams.fast_law`, `TFL.coordinate_kernel`).
# x = (core state (NC), zeta1, zeta2). State: [T0, x at T0 + k T (k = 0..NB, NX each), NB
# records (REC each: the holds after sample k's update), the first sample whose checks
# fail (NB: none), the parameters P (the law's gains, periods and references' numbers
# (NCOMMAND) at P_COMMAND, its formulas' parameters (NPL: the model's, the path's) at
# P_LAW, the smallest |det D| the law takes at P_SINGULAR, the truth's core parameters
# (NPC) at P_CORE, the allocation's numbers at P_ALLOC (= ALLOC_AT), the
# thrust sensor's at P_THRUST, the RK4 steps per sample at P_SUBSTEPS, the input map
# (4, M, row-major; its zeros INPUT_PATTERN are structure) at P_INPUT_MAP, the path
# coordinates' data (NPATH, `CoordinateKernel.data`) at P_PATH)].
# Record: w (M), chains (TOTAL), v (M), IMU angles and rates as shown (6), IPS position and
# velocity sampled (6), IPS noise (6), thrust hold (1), the difference's two samples and
# its count (3), the law's input (NL), det D, whether b is finite.

def core_point(t, x, u_rb, P):
    w = core_input(t, u_rb, P)
    z = np.empty(1 + NC + NW + NPC)
    z[0] = t
    z[1:1 + NC] = x[0:NC]
    z[1 + NC:1 + NC + NW] = w
    z[1 + NC + NW:] = P[P_CORE:P_CORE + NPC]
    return z


def input_map_into(u, at, x, w, P):
    """u[at:at + 4] = the truth's (u_t, tau) of zeta1 (x[NC]) and the law's torques w[1:]
    (the input map at P_INPUT_MAP)."""
    for i in range(4):
        acc = 0.0
        for j in range(M):
            if INPUT_PATTERN[i, j]:  # the identity adds no 0 * w: the reference has no map
                acc += P[P_INPUT_MAP + i * M + j] * (x[NC] if j == 0 else w[j])
        u[at + i] = acc


def thrust_torque(x, w, P):
    u = np.empty(4)
    input_map_into(u, 0, x, w, P)
    return u


def held_point(t, x, w, P):
    """The RK4 steps' held argument over a sample under the law's w: the core point at
    (t, x), then w (M), whose time, state and core input `rate` overwrites."""
    z = np.empty(1 + NC + NW + NPC + M)
    z[0:1 + NC + NW + NPC] = core_point(t, x, thrust_torque(x, w, P), P)
    z[1 + NC + NW + NPC:] = w
    return z


def rate(t, x, z, P):
    """x' at (t, x) under the law's w held in `z` (`held_point`): the core's input follows
    zeta1 (x[NC]), zeta1'' = w[0]."""
    w = z[1 + NC + NW + NPC:]
    z[0] = t
    z[1:1 + NC] = x[0:NC]
    if ALLOCATION_OUTSIDE_CORE:
        z[1 + NC:1 + NC + NW] = core_input(t, thrust_torque(x, w, P), P)
    else:
        input_map_into(z, 1 + NC, x, w, P)
    d = np.empty(NX)
    d[0:NC] = core_rhs(z)
    d[NC] = x[NC + 1]
    d[NC + 1] = w[0]
    return d


def substep(t, x, w, h, P):
    return rk4(t, x, w, h, P)


def with_time(t, v):
    z = np.empty(1 + v.size)
    z[0] = t
    z[1:] = v
    return z


def thrust_rate(record):
    return backward_difference(record[R_DIFF], record[R_DIFF + 1], record[R_DIFF + 2], PERIOD)


def law_state(t, x, point, previous, ips_noise, P):
    """What the law reads at t: the holds' IMU and IPS samples (with the IPS noise), or
    the Euler chart of the truth's `point` (its core point at (t, x) under the input held
    before t); zeta from the thrust sensor or the integrators."""
    z = np.empty(NL)
    if SENSORS:
        z[0:6] = previous[R_IMU:R_IMU + 6]
        z[6:12] = previous[R_IPS:R_IPS + 6] + ips_noise
    else:
        z[0:12] = chart(with_time(t, core_state(point)))
    if THRUST_SENSOR:
        z[12] = previous[R_THRUST]
        z[13] = thrust_rate(previous)
    else:
        z[12:14] = x[NC:NC + 2]
    return z


def sample_holds(t, point, record, previous, imu_noise, ips_noise, motor_noise, first, P):
    """The holds' new samples at t (into `record`) of the truth's `point` (its core point
    under the input held before t)."""
    if SENSORS:
        s = core_state(point)
        record[R_IMU:R_IMU + 3] = imu_euler(with_time(t, s)) + imu_noise[3:6]
        record[R_IMU + 3:R_IMU + 6] = s[9:12] + imu_noise[0:3]
        if first:
            record[R_IPS:R_IPS + 6] = s[12:18]
            record[R_IPSN:R_IPSN + 6] = ips_noise
        else:
            record[R_IPS:R_IPS + 12] = previous[R_IPS:R_IPS + 12]
    if THRUST_SENSOR:
        speeds = core_outputs(point)[MOTOR_SPEEDS:MOTOR_SPEEDS + 4] + motor_noise
        z = np.empty(5 + NP_THRUST)
        z[0] = t
        z[1:5] = speeds
        z[5:] = P[P_THRUST:P_THRUST + NP_THRUST]
        record[R_THRUST] = thrust_of_speeds(z)[0]
        record[R_DIFF] = previous[R_THRUST]
        record[R_DIFF + 1] = previous[R_DIFF]
        record[R_DIFF + 2] = previous[R_DIFF + 2] + 1.0


def tfl_law(t, zl, zeta, P):
    """The law's (w, chains, v, det D, whether b is finite, its integral terms after the
    sample) at its sample t, reading the extended state `zl` (NL), the integral terms
    `zeta` (M) before it, its gains and model parameters from P."""
    z = np.empty(NL + NZ + NPL)
    z[0:NL] = zl
    z[NL:NL + NZ] = tfl_coordinates(zl, P[P_PATH:P_PATH + NPATH])
    z[NL + NZ:] = P[P_LAW:P_LAW + NPL]
    return tfl_command(t, z, P[P_COMMAND:P_COMMAND + NCOMMAND].copy(), zeta)


def law_sample(t, zl, previous, record, P):
    """The law's sample at t on the extended state `zl` after the sample `previous`,
    written into `record` (its w, chains, v, input, det D, whether b is finite, integral
    terms); returns w."""
    w, chains, v, det, b_finite, zeta = tfl_law(t, zl, previous[R_ZETA:R_ZETA + M].copy(), P)
    record[R_ZETA:R_ZETA + M] = zeta
    record[R_W:R_W + M] = w
    record[R_CH:R_CH + TOTAL] = chains
    record[R_V:R_V + M] = v
    record[R_LAW:R_LAW + NL] = zl
    record[R_DET] = det
    record[R_BF] = 1.0 if b_finite else 0.0
    return w


def sample_update(t, x, previous, imu_noise, ips_noise, motor_noise, first, P):
    record = np.zeros(REC)
    point = core_point(t, x, thrust_torque(x, previous[R_W:R_W + M], P), P)
    w = law_sample(t, law_state(t, x, point, previous, ips_noise, P), previous, record, P)
    sample_holds(t, point, record, previous, imu_noise, ips_noise, motor_noise, first, P)
    held = held_point(t, x, w, P)  # the RK4 steps' (`rate`)
    return record, advance(t, x, held, PERIOD, int(P[P_SUBSTEPS]), P)


def sample_fails(record, x_next, P):
    """Whether the law's checks fail at this sample (its guard's bounds, det D, b) or the
    state after it is not finite."""
    if not (abs(record[R_DET]) > P[P_SINGULAR] and record[R_BF] > 0.5):
        return True
    for i in range(NG):
        v = record[R_LAW + int(GUARD_INDEX[i])]
        if not (GUARD_LO[i] <= v <= GUARD_HI[i]):
            return True
    return not np.all(np.isfinite(x_next))


def block_step(j, count, s, imu_block, ips_noise, motor_block):
    out = s.copy()
    P = s[PARAMETERS:].copy()
    out[0] = j * NB * PERIOD
    out[FIRST] = NB
    x = s[XS + NB * NX:XS + (NB + 1) * NX].copy()
    previous = s[RECS + (NB - 1) * REC:RECS + NB * REC].copy()
    out[XS:XS + NX] = x
    for k in range(count):  # the block's samples up to the run's end
        t = (j * NB + k) * PERIOD
        i = 9 * (k // NO)  # the IPS sample of the last 10 ms and its noise
        record, x = sample_update(t, x, previous, imu_block[6 * k:6 * k + 6],
                                  ips_noise[i:i + 6], motor_block[4 * k:4 * k + 4], k % NO == 0,
                                  P)
        out[RECS + k * REC:RECS + (k + 1) * REC] = record
        out[XS + (k + 1) * NX:XS + (k + 2) * NX] = x
        if out[FIRST] == NB and sample_fails(record, x, P):
            out[FIRST] = k
        previous = record
    return out


def prime(t, s, imu_block, ips_noise, motor_block):
    """The holds primed at t with the samples of the current state (the law's held
    output at zero, as the reference's discrete state starts)."""
    out = s.copy()
    x = s[XS + NB * NX:XS + (NB + 1) * NX].copy()
    out[0] = t - NB * PERIOD
    blank = np.zeros(REC)
    record = np.zeros(REC)
    record[R_BF] = 1.0
    P = s[PARAMETERS:].copy()
    sample_holds(t, core_point(t, x, thrust_torque(x, blank[R_W:R_W + M], P), P), record, blank,
                 imu_block[0:6], ips_noise[0:6], motor_block[0:4], True, P)
    record[R_DIFF:R_DIFF + 3] = 0.0  # the difference has no sample yet
    for k in range(NB):
        out[RECS + k * REC:RECS + (k + 1) * REC] = record
        out[XS + k * NX:XS + (k + 1) * NX] = x
    return out


def observables_at(t, s):
    m = sample_index(t, s)
    x = s[XS + m * NX:XS + (m + 1) * NX].copy()
    k = RECS + hold_index(t, s) * REC
    record = s[k:k + REC].copy()
    out = np.empty(NOBSERVED)
    P = s[PARAMETERS:].copy()
    u = thrust_torque(x, record[R_W:R_W + M], P)
    point = core_point(t, x, u, P)
    state = core_state(point)
    out[0:18] = state
    if SENSORS:
        out[18:24] = record[R_IMU:R_IMU + 6]
        out[24:30] = record[R_IPS:R_IPS + 6] + record[R_IPSN:R_IPSN + 6]
    else:
        out[18:30] = chart(with_time(t, state))
    if THRUST_SENSOR:
        out[30] = record[R_THRUST]
        out[31] = thrust_rate(record)
    else:
        out[30:32] = x[NC:NC + 2]
    k = 32 + TOTAL
    out[32:k] = record[R_CH:R_CH + TOTAL]
    out[k:k + M] = record[R_W:R_W + M]
    out[k + M:k + 2 * M] = record[R_V:R_V + M]
    out[k + 2 * M:k + 2 * M + 4] = u
    out[k + 2 * M + 4:] = core_outputs(point)[0:NOBSERVED - k - 2 * M - 4]
    return out


_GLUE = (core_input, core_point, input_map_into, thrust_torque, held_point, rate, substep,
         with_time, thrust_rate, law_state, sample_holds, tfl_law, law_sample, sample_update,
         sample_fails, block_step, prime, sample_index, hold_index, observables_at,
         observables_at_times)
# read now: the kernels run the code imported
_GLUE_SOURCES = glue_sources(_GLUE) + tuple(SOURCES[n] for n in ("rk4", "advance",
                                                                  "backward_difference"))



def check_law_sample(controller, record, offsets, t):
    """The `TFLController` `controller`'s own checks (its guard, then the decoupling
    matrix) at its sample t on a kernel `record` (fields R_LAW, R_DET, R_BF at `offsets`):
    the reference's ValueError, at that instant, where one fails."""
    o = offsets
    try:
        if controller.guard is not None:
            controller.guard(record[o["R_LAW"]:o["R_LAW"] + _NL], t)
        det, b_finite = float(record[o["R_DET"]]), bool(record[o["R_BF"]] > 0.5)
        if not (abs(det) > SINGULAR_RATIO * controller.tfl.det_scale and b_finite):
            controller.tfl.check_decoupling(det, b_finite, t=t)
    except ValueError as err:
        err.event_time = t  # the reference's law fails at its own sample
        raise


class CVLoopKernel(BlockKernel):
    """Chapter 4's sampled loop (module doc); float-only (analysis uses the reference
    systems it is made from).

    Arguments: `truth`, a `VehicleDiagram` (its core, allocation and sensors' models are
    used; the block itself is not added) or a `RigidBodyPlant`; `controller`, the chapter-4
    `TFLController` sampled at 1 kHz at offset 0; `measurement` ("state" or "sensors") and
    `augmented` ("integrators" or "thrust-sensor") and `input_map` (4, m: the truth's
    (u_t, tau) from zeta1 and the law's torques) as for `build_cv_loop`; `noise`: which
    of the inputs ``imu_noise`` (60: ten samples of rate (3) and angle (3) noise),
    ``ips_noise`` (9) and ``motor_noise`` (40: ten samples of 4) to declare (a set of
    those names); `substeps`: RK4 steps per sample (default `sample_substeps`).

    Output port ``observables``: `layout` ((name, size) pairs): ``state`` (18),
    ``extended`` (14, what the law reads), ``transformed``, ``input`` (w), ``auxiliary``
    (v), ``thrust_torque`` (4: the input map of zeta1 and the held torques), then the
    vehicle core's outputs but its state.
    """

    def __init__(self, truth, controller, *, measurement="state", augmented="integrators",
                 noise=frozenset(), substeps=None, input_map=None):
        LeafSystem.__init__(self)
        from cvdrake.diagrams.vehicles import VehicleDiagram

        if controller.period is None:
            raise FastEngineUnavailable("the fast engine runs a sampled law (controller."
                                        "period > 0), not continuous feedback")
        events = controller.GetUniquePeriodicDiscreteUpdateAttribute()
        if not (np.isclose(events.period_sec(), IMU_PERIOD, rtol=1e-12, atol=0.0)
                and events.offset_sec() == 0.0):
            raise FastEngineUnavailable(
                f"the fast engine runs the chapter-4 law at the IMU's instants (every "
                f"{IMU_PERIOD * 1e3:g} ms from 0), not every {events.period_sec():g} s at "
                f"offset {events.offset_sec():g} s")
        vehicle = truth if isinstance(truth, VehicleDiagram) else None
        sensors, thrust_sensor = measurement == "sensors", augmented == "thrust-sensor"
        if (sensors or thrust_sensor) and vehicle is None:
            raise ValueError("CVLoopKernel: sensors and the thrust sensor need a vehicle block")
        if thrust_sensor and vehicle.motors is None:
            raise ValueError("CVLoopKernel: the thrust sensor needs rotor motors")
        self.controller, self.tfl, self.vehicle = controller, controller.tfl, vehicle
        self.period, self.block = IMU_PERIOD, _BLOCK
        core = fast_symbolic_form("truth", vehicle._core if vehicle is not None else truth,
                                  parameters=True)
        nc, nw = len(core.state), len(core.inputs)
        out_names = [n for n in core.outputs if n != "state"]
        functions = [("core_rhs", core.derivatives, core.variables),
                     ("core_state", core.outputs["state"], core.variables),
                     ("core_outputs", np.concatenate(
                         [core.outputs[n] for n in out_names] or [[Expression(0.0)]]),
                      core.variables)]
        outside = vehicle is not None and vehicle.model.allocation_outside_core
        allocation_numbers = thrust_numbers = np.zeros(0)
        if outside:
            allocate, allocation_numbers = allocation_function(vehicle)
            functions.append(allocate)
        elif nw != 4:
            raise ValueError(f"CVLoopKernel: the truth takes (u_t, tau), not {nw} inputs")
        chart = fast_symbolic_form("Euler chart", EulerStateFromRigidBody())
        functions.append(("chart", chart.outputs["euler_state"], chart.variables))
        euler = fast_symbolic_form("IMU's angles", EulerFromState())
        functions.append(("imu_euler", euler.outputs["euler"], euler.variables))
        motor_speeds = 0
        if thrust_sensor:
            thrust = fast_symbolic_form("thrust sensor",
                                        ThrustFromMotorSpeeds(vehicle.model.params),
                                        parameters=True)
            functions.append(("thrust_of_speeds", thrust.outputs["thrust"], thrust.variables))
            thrust_numbers = np.asarray(thrust.parameter_values, dtype=float)
            motor_speeds = sum(len(core.outputs[n]) for n in
                               out_names[:out_names.index("motor_speeds")])
        coordinates = coordinate_kernel(self.tfl)
        functions += list(coordinates.functions)
        law_functions, law_glue, law_constants, law_imports = law_kernel(controller)
        functions += law_functions
        m, total = law_constants["M"], law_constants["TOTAL"]
        input_map = np.eye(4) if input_map is None else np.asarray(input_map, float)
        if len(self.tfl.form.x) != _NL or input_map.shape != (4, m):
            raise ValueError(f"CVLoopKernel: the law must take the extended state (14), and "
                             f"the input map be (4, {m}) for its {m} inputs")
        sample = Layout([("R_W", m), ("R_CH", total), ("R_V", m), ("R_IMU", 6),
                         ("R_IPS", 6), ("R_IPSN", 6), ("R_THRUST", 1), ("R_DIFF", 3),
                         ("R_LAW", _NL), ("R_DET", 1), ("R_BF", 1), ("R_ZETA", m)])
        record = sample.offsets()
        rec = sample.size()
        nx = nc + 2
        # the numbers a user sets, data of the kernel rather than compiled in
        if substeps is None:
            substeps = sample_substeps(vehicle, self.period)
        self.substeps = int(substeps)
        self._parameters = Layout([("P_COMMAND", law_constants["NCOMMAND"]),
                                   ("P_LAW", len(self.tfl.parameter_values)),
                                   ("P_SINGULAR", 1), ("P_CORE", len(core.parameter_values)),
                                   ("P_ALLOC", len(allocation_numbers)),
                                   ("P_THRUST", len(thrust_numbers)), ("P_SUBSTEPS", 1),
                                   ("P_INPUT_MAP", 4 * m),
                                   ("P_PATH", len(coordinates.data))])
        self._parameter_values = np.concatenate([
            controller.command_numbers, self.tfl.parameter_values,
            [SINGULAR_RATIO * self.tfl.det_scale], core.parameter_values,
            allocation_numbers, thrust_numbers, [self.substeps], input_map.ravel(),
            coordinates.data])
        state = Layout([("T0", 1), ("XS", (_BLOCK + 1) * nx), ("RECS", _BLOCK * rec),
                        ("FIRST", 1), ("PARAMETERS", self._parameters.size())])
        records, first, parameters_at = (state.offset(n) for n in ("RECS", "FIRST",
                                                                   "PARAMETERS"))
        self._inputs_size = m
        self._offsets = {"XS": 1, "RECS": records, "FIRST": first, "PARAMETERS": parameters_at,
                         "REC": rec, "NX": nx, **record}
        # a guard with bounds is checked in the kernel, any other one (or one set later)
        # sample by sample here
        self._kernel_guard = kernel_guard(controller)
        guards = guard_constants(controller)
        core_sizes = [len(core.outputs[n]) for n in out_names]
        self.layout = [("state", 18), ("extended", _NL), ("transformed", total),
                       ("input", m), ("auxiliary", m), ("thrust_torque", 4)]
        self.layout += list(zip(out_names, core_sizes))
        observed = sum(size for _, size in self.layout)
        constants = {"NC": nc, "NW": nw, "NX": nx, "NL": _NL, "NB": _BLOCK,
                     "NO": IPS_SAMPLES,
                     "PERIOD": self.period, "REFINE": REFINE,
                     "REC": rec,
                     "XS": 1, "RECS": records, "FIRST": first, "PARAMETERS": parameters_at,
                     "NOBSERVED": observed, "NPC": len(core.parameter_values),
                     "NPL": len(self.tfl.parameter_values),
                     "NP_ALLOC": len(allocation_numbers), "NP_THRUST": len(thrust_numbers),
                     **self._parameters.offsets(), "ALLOC_AT": self._parameters.offset("P_ALLOC"),
                     "NZ": len(self.tfl.coordinates), "NPATH": len(coordinates.data),
                     "SENSORS": sensors,
                     "THRUST_SENSOR": thrust_sensor, "ALLOCATION_OUTSIDE_CORE": outside,
                     "MOTOR_SPEEDS": motor_speeds, "INPUT_PATTERN": input_map != 0.0,
                     **record, **guards, **law_constants,
                     **coordinates.constants}
        self._size = state.size()
        default = np.zeros(self._size)
        default[parameters_at:] = self._parameter_values
        noise_sizes = block_inputs(_BLOCK, {"imu_noise": "imu", "ips_noise": "ips",
                                            "motor_noise": "motor_speeds"})
        constants.update(row_cuts(noise_sizes))
        from numba.core.errors import NumbaError  # numba is loaded with the first kernel

        try:
            self.kernels = kernel_module("cv_loop", functions,
                                         law_glue + coordinates.glue + _GLUE_SOURCES +
                                         batch_glue(noise_sizes), constants, law_imports)
            warm_up(self.kernels, self._warm_up_calls(default, noise_sizes))
        except (OSError, RuntimeError, ValueError, NumbaError) as err:
            raise FastEngineUnavailable(f"no kernel for the fast engine ({note_line(err)})"
                                        ) from None
        self._declare_block_kernel("fast C_V loop", default, noise_sizes, noise, observed)
        self.failed_index = first

    def batch_refusal(self) -> str | None:
        if self.controller.guard is not self._kernel_guard:
            return "the law's guard is checked in Python at every sample"
        return None

    def _check(self, j, before, s):
        """The reference law's checks, in its order (the guard, then the decoupling matrix,
        then the state after the sample finite), at the first sample the kernel flagged;
        with a guard other than the one whose bounds the kernel holds (set after the
        build), at every sample. A failure names its sample's instant."""
        o = self._offsets
        first = int(s[o["FIRST"]])
        guard = self.controller.guard
        in_kernel = guard is self._kernel_guard
        if in_kernel and first == _BLOCK:
            return
        for k in range(first, first + 1) if in_kernel else range(self._samples_in(j)):
            t = (j * _BLOCK + k) * self.period
            try:
                try:
                    check_law_sample(self.controller, s[o["RECS"] + k * o["REC"]:
                                                        o["RECS"] + (k + 1) * o["REC"]], o, t)
                except ValueError as err:  # the bounds read the samples up to it first
                    raise self._law_stop(s, j, k, err) from None
                at = o["XS"] + (k + 1) * o["NX"]
                if not np.all(np.isfinite(s[at:at + o["NX"]])):
                    raise self._blow_up(s, j, k)
            except (ValueError, RuntimeError):
                self._log_until(t, s)  # the block's samples up to this one are the reference's
                raise
        if in_kernel:
            t = (j * _BLOCK + first) * self.period
            self._log_until(t, s)
            raise guard_disagreement(t)

    def _samples(self, s, j, k):
        """(slots, samples): where the state's samples sit in `s`, and the (t, x) of block
        j's samples 0..k."""
        o = self._offsets
        slots = [slice(o["XS"] + m * o["NX"], o["XS"] + (m + 1) * o["NX"])
                 for m in range(_BLOCK + 1)]
        return slots, [((j * _BLOCK + m) * self.period, s[slots[m]].copy())
                       for m in range(k + 1)]

    def _law_stop(self, s, j, k, err) -> BlowUp:
        """The law refused sample k of block j (`kernel_law_stop`: the block's samples up
        to it)."""
        return kernel_law_stop(self, self._state_index, s, *self._samples(s, j, k), err)

    def _blow_up(self, s, j, k) -> BlowUp:
        """Sample k of block j came out non-finite (`kernel_blow_up`: the block's samples
        up to k, then sample k re-integrated finely under its held input)."""
        o = self._offsets
        slots, samples = self._samples(s, j, k)
        record = s[o["RECS"] + k * o["REC"]:o["RECS"] + (k + 1) * o["REC"]]
        w = record[o["R_W"]:o["R_W"] + self._inputs_size].copy()
        P = s[o["PARAMETERS"]:].copy()
        z = self.kernels.held_point(samples[-1][0], samples[-1][1], w, P)
        return kernel_blow_up(self, self._state_index, s, slots, samples,
                              lambda t, x, h: self.kernels.rk4(t, x, z, h, P),
                              samples[-1][0],
                              self.period, "the vehicle's")

    def set_state(self, root_context, x_rb, thrust, thrust_rate=0.0):
        """Start the truth at the rigid-body state `x_rb` (18; a vehicle's motors at the
        steady state of the thrust) and the integrators at `thrust` [N] and its rate
        `thrust_rate` [N/s]; `prime_samples` then fills the holds."""
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(
            self._state_index, self.initial_state(x_rb, thrust, thrust_rate))

    def initial_state(self, x_rb, thrust, thrust_rate=0.0):
        """The kernel's state as `set_state` sets it."""
        o = self._offsets
        core = self.vehicle.core_state(x_rb, np.array([thrust, 0.0, 0.0, 0.0])) \
            if self.vehicle is not None else np.asarray(x_rb, float)
        s = np.zeros(self._size)
        start = o["XS"] + _BLOCK * o["NX"]
        s[start:start + o["NX"]] = np.concatenate([core, [thrust, thrust_rate]])
        s[o["PARAMETERS"]:] = self._parameter_values
        return s


class SampledCVLoop(KernelDiagram):
    """The fast engine's chapter-4 loop (module doc): a `CVLoopKernel` (same arguments) and
    the split of its observables into output ports ``state`` (18), ``extended`` (14),
    ``transformed``, ``input`` (w, m), ``auxiliary`` (v, m), ``thrust_torque`` (4) and
    the vehicle core's outputs (``thrust_torque_achieved``, ``vehicle_input``, with rotor
    motors ``pwm``, ``rotor_forces``, ``motor_speeds``). Inputs as the kernel's. Exact at
    the sample times, to the accuracy of its RK4 steps."""

    def __init__(self, truth, controller, **kwargs):
        KernelDiagram.__init__(self, CVLoopKernel(truth, controller, **kwargs),
                               "fast C_V loop")
        self.vehicle, self.substeps = self.kernel.vehicle, self.kernel.substeps
        self._stands_for = dict(truth=truth, controller=controller, **{
            k: kwargs.get(k) for k in ("measurement", "augmented")})

    def logical_parts(self):
        """What the loop stands for in a logical diagram
        (`cvdrake.diagrams.picture.logical_graph`), named and wired as the reference engine
        builds it: the vehicle block's parts (`VehicleDiagram.logical_parts`) or the bare
        rigid body and its Euler chart, the C_V law and its thrust integrators."""
        from cvdrake.diagrams.picture import LogicalParts, system_label

        parts = self._stands_for
        law = "path_following"
        nodes = {law: system_label(law, parts["controller"]),
                 "thrust_integrators": "thrust integrators"}
        edges = [(law, "thrust_integrators", "input")]
        if self.vehicle is None:
            vehicle = LogicalParts({"rigid_body": "rigid body"}, [], "rigid_body")
        else:
            vehicle = self.vehicle.logical_parts()
        nodes.update(vehicle.nodes)
        edges += vehicle.edges + [("thrust_integrators", vehicle.input_node("thrust_torque"),
                                   "u")]
        if (parts["measurement"] or "state") == "state":
            nodes["euler_state"] = "euler state\nEulerStateFromRigidBody"
            edges += [(vehicle.output_node("state"), "euler_state", "state"),
                      ("euler_state", law, "euler_state")]
        else:
            edges += [("imu", law, "imu_euler, imu_rates"),
                      ("ips", law, "ips_position, ips_velocity")]
        if (parts["augmented"] or "integrators") == "integrators":
            edges.append(("thrust_integrators", law, "zeta"))
        else:
            edges.append(("thrust_sensor", law, "thrust_sensor"))
        inputs = {"imu_noise": "imu", "ips_noise": "ips", "motor_noise": "thrust_sensor"}
        outputs = dict(vehicle.outputs, extended=law, transformed=law, input=law,
                       auxiliary=law, thrust_torque="thrust_integrators")
        return LogicalParts(nodes, edges, vehicle.default, inputs, outputs, vehicle.groups)

    def set_state(self, root_context, x_rb, thrust, thrust_rate=0.0):
        """As `CVLoopKernel.set_state`."""
        self.kernel.set_state(root_context, x_rb, thrust, thrust_rate)
