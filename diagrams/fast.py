"""The fast engine: a vehicle's sampled inner loop as one float-only LeafSystem whose
updates run in numba kernels generated from the scalar-generic systems.

The reference engine's inner loop is a sampled-data system: at every sample t_m (1 kHz)
the IMU hold takes the true state, the reference hold the attitude reference, the command
hold (u_t, tau) the controller's output on the previous samples, and the noise hold its
next sample; between samples the vehicle's continuous core (allocation, motors, input
map, rigid body) integrates with the command held. `SampledInnerLoop` is the same system
with the core integrated by classical Runge-Kutta steps (RK4; one per sample, two with
motor dynamics), and the ten
samples of one 10 ms outer period computed in one event:

    at t = 0                keep the outer loop's command as sample 0 sees it (after the
                            outer loop's initialisation)
    at t = 10 ms j + 0.5 ms for m = 10 j ... 10 j + 9 (t_m = m T):
                              command_m <- (u_t, law(imu_{m-1} (+) noise_{m-1}, ref_{m-1}))
                              imu_m <- state(x(t_m)), ref_m <- reference(t_m)
                              x(t_{m+1}) <- RK4 over [t_m, t_{m+1}] with command_m held

The half-sample offset puts the block after the outer loop's update (at 0.1 ms), so samples
10 j + 1 ... 10 j + 9 find their command on the input; sample 10 j sees the command of
the update before, which the previous block keeps. Drake's random sources draw (an
unrestricted update) before the discrete updates of the same instant, so all ten samples
take their noise from the block drawn at 10 ms j (`cvdrake.diagrams.sensors.noise_block`),
sample 10 j + k its entry k. The state keeps
the block's start time, x at its 11 sample times and the holds of its 10 samples, so every
output at a sample time t_m (where Drake logs, before that instant's updates) is what the
reference shows there: the true state x(t_m), the holds of sample m - 1.

Every formula (core dynamics and outputs, allocation, IMU rotation noise, law, attitude
reference, an outer loop's carried reference) comes from the reference systems' symbolic
forms (`cvdrake.compiled.symbolic_form` -> `cvdrake.kernels`); the code here only wires
them in the order the reference diagram's holds sample. Noise comes from the same seeded
`RandomSource`s as in the reference engine, created in the same order.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from cvdrake.compiled import symbolic_form
from cvdrake.kernels import kernel_module
from cvdrake.references import AttitudeReference, ReferenceSpec
from cvdrake.sensors import IMU_PERIOD, RotationNoise

__all__ = ["SampledInnerLoop", "add_fast_inner_loop", "FastEngineUnavailable", "ENGINES"]

ENGINES = ("fast", "reference")
_RECORD = 43  # one sample's holds: imu (18), reference (15), command (4), noise (6)
_ONCE = 1e12  # s: the period of an event that happens at t = 0 only


class FastEngineUnavailable(ValueError):
    """The fast engine cannot run this configuration (the message says why); the
    reference engine can."""


# --- kernel glue: numba-compatible, compiled together with the generated formulas ---------
# Generated: core_rhs(z), core_state(z), core_outputs(z) with z = [t, x (NC), w (NW)];
# allocate([t, u_rb (4)]) -> w; measure([t, R (9), n (3)]) -> R_measured (9);
# law([t, R (9), Omega (3), reference (15)]) -> [tau (3), V, Lambda, f (3), f_dot (3)];
# reference([t]) -> 15 (own reference) or carried([t, command (18)]) -> 15 (outer loop).
# State: [T0, x at T0 + k T (k = 0..NB, NC each), NB records (_RECORD each),
#         command kept for the first sample of the next block (18), health (NaN once a
#         sample came out non-finite: the samples after it hold the last finite one)].

def core_input(t, command):
    if ALLOCATION_OUTSIDE_CORE:
        a = np.empty(5)
        a[0] = t
        a[1:5] = command
        return allocate(a)
    return command.copy()


def core_point(t, x, w):
    z = np.empty(1 + NC + NW)
    z[0] = t
    z[1:1 + NC] = x
    z[1 + NC:] = w
    return z


def rk4(t, x, w, h):
    k1 = core_rhs(core_point(t, x, w))
    k2 = core_rhs(core_point(t + 0.5 * h, x + (0.5 * h) * k1, w))
    k3 = core_rhs(core_point(t + 0.5 * h, x + (0.5 * h) * k2, w))
    k4 = core_rhs(core_point(t + h, x + h * k3, w))
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def controller(t, record):
    m = np.empty(13)
    m[0] = t
    m[1:10] = record[0:9]
    m[10:13] = record[40:43]
    z = np.empty(28)
    z[0] = t
    z[1:10] = measure(m)
    z[10:13] = record[9:12] + record[37:40]
    z[13:28] = record[18:33]
    return law(z)


def sampled_reference(t, command):
    if HAS_OUTER_LOOP:
        z = np.empty(19)
        z[0] = t
        z[1:19] = command
        return carried(z)
    z = np.empty(1)
    z[0] = t
    return reference(z)


def block_noise(block, k):
    n = np.zeros(6)
    if HAS_NOISE:
        n[0:3] = block[3 * k:3 * k + 3]
        n[3:6] = block[3 * NB + 3 * k:3 * NB + 3 * k + 3]
    return n


def sample_update(t, x, previous, noise, command):
    record = np.empty(43)
    c = controller(t, previous)
    record[33] = command[0] if HAS_OUTER_LOOP else THRUST
    record[34:37] = c[0:3]
    w = core_input(t, record[33:37])
    record[0:18] = core_state(core_point(t, x, w))
    record[18:33] = sampled_reference(t, command)
    record[37:43] = noise
    h = PERIOD / SUBSTEPS
    for i in range(SUBSTEPS):
        x = rk4(t + i * h, x, w, h)
    return record, x


def keep(s, command):
    out = s.copy()
    k = 1 + (NB + 1) * NC + NB * 43
    out[k:k + 18] = command
    return out


def block_step(j, s, block, command):
    out = s.copy()
    out[0] = j * NB * PERIOD
    xs, records, kept = 1, 1 + (NB + 1) * NC, 1 + (NB + 1) * NC + NB * 43
    x = s[xs + NB * NC:xs + (NB + 1) * NC].copy()
    previous = s[records + (NB - 1) * 43:records + NB * 43].copy()
    out[xs:xs + NC] = x
    for k in range(NB):
        t = (j * NB + k) * PERIOD
        # sample 10 j takes the command held before the outer loop's update
        noise = block_noise(block, k)
        record, x_next = sample_update(t, x, previous, noise, s[kept:kept + 18] if k == 0
                                       else command)
        if not np.all(np.isfinite(x_next)):
            # the loop blew up: hold the last finite samples (the monitor's bounds see
            # them) and mark the state non-finite (the monitor stops the run)
            for rest in range(k, NB):
                out[records + rest * 43:records + (rest + 1) * 43] = previous
                out[xs + (rest + 1) * NC:xs + (rest + 2) * NC] = x
            out[kept + 18] = np.nan
            return out
        x = x_next
        out[records + k * 43:records + (k + 1) * 43] = record
        out[xs + (k + 1) * NC:xs + (k + 2) * NC] = x
        previous = record
    out[kept:kept + 18] = command  # still held at the first sample of the next block
    return out


def prime(t, s, block, command):
    out = s.copy()
    xs, records = 1, 1 + (NB + 1) * NC
    x = s[xs + NB * NC:xs + (NB + 1) * NC].copy()
    out[0] = t - NB * PERIOD
    record = np.empty(43)
    record[0:18] = core_state(core_point(t, x, np.zeros(NW)))
    record[18:33] = sampled_reference(t, command)
    record[37:43] = block_noise(block, 0)
    c = controller(t, record)
    record[33] = command[0] if HAS_OUTER_LOOP else THRUST
    record[34:37] = c[0:3]
    for k in range(NB):
        out[records + k * 43:records + (k + 1) * 43] = record
        out[xs + k * NC:xs + (k + 1) * NC] = x
    return out


def sample_index(t, s):
    return min(NB, max(0, int(round((t - s[0]) / PERIOD))))


def hold_index(t, s):
    return min(NB - 1, max(0, int(math.ceil((t - s[0]) / PERIOD - 1e-6)) - 1))


def state_at(t, s):
    m = sample_index(t, s)
    return core_state(core_point(t, s[1 + m * NC:1 + (m + 1) * NC], np.zeros(NW)))


def record_at(t, s):
    k = 1 + (NB + 1) * NC + hold_index(t, s) * 43
    return s[k:k + 43].copy()


def lyapunov_at(t, s):
    return controller(t, record_at(t, s))[3:4]


def reference_at(t):
    return sampled_reference(t, np.zeros(18))


def outputs_at(t, s):
    m = sample_index(t, s)
    w = core_input(t, record_at(t, s)[33:37])
    return core_outputs(core_point(t, s[1 + m * NC:1 + (m + 1) * NC], w))


_GLUE = (core_input, core_point, rk4, controller, sampled_reference, block_noise,
         sample_update, keep, block_step, prime, sample_index, hold_index, state_at,
         record_at, lyapunov_at, reference_at, outputs_at)


def _first_outputs(form, names):
    return np.concatenate([form.outputs[n] for n in names])


class SampledInnerLoop(LeafSystem):
    """A vehicle block with its class-C_R inner loop at `period` s, float-only (module
    doc). `vehicle`: a `cvdrake.diagrams.vehicles.VehicleDiagram` (its core, allocation and
    body are used; the block itself is not added); `controller`: a law system of
    `cvdrake.controllers` (ports R, Omega, reference); `reference`: a ReferenceSpec (own
    attitude reference, with `thrust` [N]) or None (an outer loop's held command arrives
    on the input ``command``); `noise_samples`: samples per noise block (None: no noise).

    Input ports: ``noise`` (6 n: n IMU rate-noise samples [rad/s] (3 each), then n angle
    samples [rad]) with noise; ``command`` (18, an outer loop's held command, see
    `cvdrake.controllers.position`) without own reference.
    Output ports: ``state`` (18), ``thrust_torque`` (4) the held command, ``torque`` (3),
    ``lyapunov`` (1) (the law's V on the held samples), ``reference`` (15, own reference
    only: the attitude reference at the current time), and the core's outputs
    ``thrust_torque_achieved`` (4), ``vehicle_input`` (n) and with rotor motors ``pwm``,
    ``rotor_forces``, ``motor_speeds`` (4 each). Exact at the sample times.
    """

    def __init__(self, vehicle, controller, *, reference: ReferenceSpec | None = None,
                 thrust: float = 0.0, noise_samples: int | None = None,
                 period: float = IMU_PERIOD, block: int = 10):
        LeafSystem.__init__(self)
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
        core = symbolic_form(vehicle._core)
        self._out_names = list(core.outputs)
        self._out_sizes = [len(core.outputs[n]) for n in self._out_names]
        nc, nw = len(core.state), len(core.inputs)
        self._nc = nc
        functions = [("core_rhs", core.derivatives, core.variables),
                     ("core_state", core.outputs["state"], core.variables),
                     ("core_outputs", _first_outputs(core, self._out_names), core.variables)]
        if vehicle.model.allocation_outside_core:
            alloc = symbolic_form(vehicle._allocator())
            functions.append(("allocate", alloc.outputs["vehicle_input"], alloc.variables))
        rot = symbolic_form(RotationNoise())
        functions.append(("measure", rot.outputs["R_measured"], rot.variables))
        try:
            law = symbolic_form(controller)
        except ValueError:
            raise FastEngineUnavailable(
                f"the law {type(controller).__name__.split('_')[0]} has no symbolic form "
                f"for the fast engine") from None
        functions.append(("law", _first_outputs(law, ["torque", "lyapunov", "attitude_error",
                                                      "f", "f_dot"]), law.variables))
        has_outer = reference is None
        if has_outer:
            from pydrake.symbolic import MakeVectorVariable, Variable

            from cvdrake.controllers.position import carried_reference
            t, cmd = Variable("t"), MakeVectorVariable(18, "command")
            functions.append(("carried", carried_reference(cmd, t), [t, *cmd]))
        else:
            ref = symbolic_form(AttitudeReference(reference))
            functions.append(("reference", ref.outputs["reference"], ref.variables))
        # RK4 steps per sample: one for the rigid body; motors (time constants of tens of
        # ms) take two, which keeps the demo within 1e-8 m of the reference over 15 s
        self.substeps = 2 if vehicle.motors is not None and vehicle.motors.dynamic else 1
        constants = {"NC": nc, "NW": nw, "NB": self.block, "PERIOD": self.period,
                     "SUBSTEPS": self.substeps,
                     "THRUST": float(thrust), "HAS_OUTER_LOOP": has_outer,
                     "HAS_NOISE": noise_samples is not None,
                     "ALLOCATION_OUTSIDE_CORE": bool(vehicle.model.allocation_outside_core)}
        self.kernels = kernel_module(f"inner_loop_{vehicle.vehicle_name.replace('-', '_')}",
                                     functions, _GLUE, constants)
        self._size = 1 + (self.block + 1) * nc + self.block * _RECORD + 19
        self._state_index = self.DeclareDiscreteState(BasicVector(np.zeros(self._size)))
        self.noise_port = self.DeclareVectorInputPort("noise", 6 * self.block) \
            if noise_samples is not None else None
        self.command_port = self.DeclareVectorInputPort("command", 18) if has_outer else None
        self._no_noise = np.zeros(6 * self.block)
        self._no_command = np.zeros(18)
        outer_period = self.block * self.period
        # what sample 0 sees (after the outer loop's initialisation); each block keeps it
        # for the next one
        self.DeclarePeriodicDiscreteUpdateEvent(_ONCE, 0.0, self._keep)
        self.DeclarePeriodicDiscreteUpdateEvent(outer_period, 0.5 * self.period, self._block)
        deps = {self.all_state_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("state", 18, self._calc_state,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("thrust_torque", 4, self._calc_held(0, 4),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("torque", 3, self._calc_held(1, 4),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("lyapunov", 1, self._calc_lyapunov,
                                     prerequisites_of_calc=deps)
        if not has_outer:
            self.DeclareVectorOutputPort("reference", 15, self._calc_reference,
                                         prerequisites_of_calc={self.time_ticket()})
        offset = 0
        for name, size in zip(self._out_names, self._out_sizes):
            if name != "state":
                self.DeclareVectorOutputPort(name, size, self._core_output(offset, size),
                                             prerequisites_of_calc=deps)
            offset += size
        self.set_name("fast inner loop")

    # --- inputs and state -------------------------------------------------------------
    def _inputs(self, context):
        noise = self.noise_port.Eval(context) if self.noise_port is not None \
            else self._no_noise
        command = self.command_port.Eval(context) if self.command_port is not None \
            else self._no_command
        return noise, command

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _keep(self, context, discrete_state):
        _, command = self._inputs(context)
        discrete_state.get_mutable_vector(self._state_index).set_value(
            self.kernels.keep(self._state(context), command))

    def _block(self, context, discrete_state):
        noise, command = self._inputs(context)
        j = int(round((context.get_time() - 0.5 * self.period) / (self.block * self.period)))
        discrete_state.get_mutable_vector(self._state_index).set_value(
            self.kernels.block_step(j, self._state(context), noise, command))

    def actuator_limits(self):
        """The vehicle's actuator limits (`VehicleDiagram.actuator_limits`), on this
        system's ports of the same names."""
        return self.vehicle.actuator_limits()

    def set_state(self, root_context, x0):
        """Start the rigid body at `x0` (18) with the motors (if any) at hover, as
        `VehicleDiagram.set_state` does; `prime_samples` then fills the holds."""
        s = np.zeros(self._size)
        nc, nb = self._nc, self.block
        s[1 + nb * nc:1 + (nb + 1) * nc] = self.vehicle.core_state(x0)
        self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(self._state_index, s)

    def prime_samples(self, root_context):
        """Load the holds with their values at the current state, like
        `cvdrake.diagrams.simulation.prime_sample_holds` does for ZeroOrderHolds."""
        ctx = self.GetMyMutableContextFromRoot(root_context)
        noise, command = self._inputs(ctx)
        ctx.SetDiscreteState(self._state_index, self.kernels.prime(
            ctx.get_time(), self._state(ctx).copy(), noise, command))

    # --- outputs ----------------------------------------------------------------------
    def _calc_state(self, context, output):
        output.SetFromVector(self.kernels.state_at(context.get_time(), self._state(context)))

    def _calc_held(self, first, last):
        def calc(context, output):
            record = self.kernels.record_at(context.get_time(), self._state(context))
            output.SetFromVector(record[33 + first:33 + last])
        return calc

    def _calc_reference(self, context, output):
        output.SetFromVector(self.kernels.reference_at(context.get_time()))

    def _calc_lyapunov(self, context, output):
        output.SetFromVector(self.kernels.lyapunov_at(context.get_time(),
                                                      self._state(context)))

    def _core_output(self, offset, size):
        def calc(context, output):
            out = self.kernels.outputs_at(context.get_time(), self._state(context))
            output.SetFromVector(out[offset:offset + size])
        return calc


def add_fast_inner_loop(builder, vehicle, controller, profile, *, reference=None,
                        thrust=0.0, command=None, period=IMU_PERIOD):
    """Add a `SampledInnerLoop` for `vehicle` (a VehicleDiagram, which itself is not
    added) with the IMU's noise sources and, with an outer loop, the 100 Hz IPS sensors,
    in the reference engine's order; returns (loop, IPS ports by name, empty without an
    outer loop). `reference` (a ReferenceSpec)
    and `thrust` [N], or `command`: the output port of an outer loop's held command."""
    from cvdrake.diagrams.sensors import add_imu_noise_blocks, add_ips_sensors

    # the IMU's sources draw their seeds first, as in the vehicle block; the IPS sensors
    # (and their sources) only where an outer loop reads them
    noise_port, n = add_imu_noise_blocks(builder, profile)
    loop = SampledInnerLoop(vehicle, controller, reference=reference, thrust=thrust,
                            noise_samples=None if noise_port is None else n, period=period)
    builder.AddNamedSystem("inner_loop", loop)
    if noise_port is not None:
        builder.Connect(noise_port, loop.GetInputPort("noise"))
    ips = {}
    if command is not None:
        builder.Connect(command, loop.GetInputPort("command"))
        ips = add_ips_sensors(builder, loop.GetOutputPort("state"), profile)
    return loop, ips
