"""The sensor suite of a vehicle block: the thesis' sensors wired at their own rates.

* `add_rigid_body_sensors(builder, state_port, profile)`: from the 18-state,
  ``ips_position`` (3) [m], ``ips_velocity`` (3) [m/s], ``ips_euler`` (3) [rad] at 100 Hz
  (motion capture) and ``imu_rates`` (3) [rad/s], ``imu_euler`` (3) [rad], ``imu_attitude``
  (9, row-major R) at 1 kHz (IMU);
* `add_motor_sensors(builder, motor_speeds_port, params, profile)`: ``motor_speeds`` (4)
  [rad/s, the hall-effect sensors, 1 kHz] and ``thrust_sensor`` (2): zeta1 = thrust from
  the measured speeds [N] and its backward difference zeta2 [N/s] (the augmented states of
  §4.6.3).

Every sensor samples and holds (ZeroOrderHold) at its rate; with a noise profile other than
`none` it adds clipped Gaussian noise from a `RandomSource` (`noise_source`, `add_noise`):
drawn at the sensor's rate for the 100 Hz sensors, and for the 1 kHz ones drawn ten samples
at a time every 10 ms and held one by one (`noise_block`, `NoiseBlockSampler`), so the fast
engine reads a whole outer period of noise at once. `SENSOR_COLUMNS` names the entries of each channel.
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    DiscreteDerivative,
    Gain,
    MatrixGain,
    Multiplexer,
    RandomSource,
    Saturation,
    ZeroOrderHold,
)

from cvdrake.sensors import (
    IMU_PERIOD,
    IPS_PERIOD,
    MOTOR_SPEED_PERIOD,
    EulerFromState,
    NoiseProfile,
    RotationNoise,
    SensorNoise,
    ThrustFromMotorSpeeds,
)

__all__ = ["SENSOR_COLUMNS", "SENSOR_PERIODS", "selector", "noise_source", "add_noise",
           "add_rigid_body_sensors", "add_ips_sensors", "add_imu_sensors", "add_imu_noise_blocks",
           "noise_block", "NoiseBlockSampler", "NOISE_BLOCK_PERIOD", "GyroBias",
           "gyro_bias_noise", "add_gyro_bias",
           "add_motor_sensors"]

SENSOR_COLUMNS = {
    "ips_position": ["x", "y", "z"],
    "ips_velocity": ["vx", "vy", "vz"],
    "ips_euler": ["phi", "theta", "psi"],
    "imu_rates": ["p", "q", "r"],
    "imu_euler": ["phi", "theta", "psi"],
    "imu_attitude": [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)],
    "motor_speeds": ["w1", "w2", "w3", "w4"],
    "thrust_sensor": ["zeta1", "zeta2"],
}
NOISE_BLOCK_PERIOD = IPS_PERIOD
"""Noise of channels faster than this is drawn this often, a block of samples at a time:
one random draw per outer period instead of one per sample."""
SENSOR_PERIODS = {"ips_position": IPS_PERIOD, "ips_velocity": IPS_PERIOD,
                  "ips_euler": IPS_PERIOD, "imu_rates": IMU_PERIOD, "imu_euler": IMU_PERIOD,
                  "imu_attitude": IMU_PERIOD, "motor_speeds": MOTOR_SPEED_PERIOD,
                  "thrust_sensor": MOTOR_SPEED_PERIOD}


def selector(indices, n=18):
    """The 0/1 matrix picking entries `indices` of an n-vector (for MatrixGain)."""
    S = np.zeros((len(indices), n))
    for row, col in enumerate(indices):
        S[row, col] = 1.0
    return S


def noise_block(builder, name, size, period, noise, block_period=NOISE_BLOCK_PERIOD):
    """Clipped Gaussian noise of `noise.sigma` (a SensorNoise, or one per entry) for a
    channel of `size` entries sampled every `period` s, drawn `n` samples at a time every
    `n * period` s (n = `block_period` / period, 1 for slow channels; a fast kernel asks
    for longer blocks: a seed draws the same samples in any blocks). Returns (port of the
    block (n * size: sample 0, sample 1, ...), n)."""
    entries = list(noise) if isinstance(noise, (list, tuple)) else [noise] * size
    n = max(1, int(round(block_period / period)))
    sigma = np.tile([e.sigma for e in entries], n)
    bound = np.tile([e.bound for e in entries], n)
    source = builder.AddNamedSystem(
        f"{name}_random", RandomSource(RandomDistribution.kGaussian, n * size, n * period))
    gain = builder.AddNamedSystem(f"{name}_sigma", Gain(sigma))
    clip = builder.AddNamedSystem(f"{name}_bound", Saturation(-bound, bound))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), clip.get_input_port())
    return clip.get_output_port(), n


def noise_source(builder, name, size, period, noise):
    """Clipped Gaussian noise of `noise.sigma` (a SensorNoise, or one per entry), a new
    sample every `period` s; returns its port. Channels faster than NOISE_BLOCK_PERIOD
    take their samples one by one from a `noise_block` (`NoiseBlockSampler`)."""
    block, n = noise_block(builder, name, size, period, noise)
    if n == 1:
        return block
    sampler = builder.AddNamedSystem(f"{name}_held", NoiseBlockSampler(size, n, period))
    builder.Connect(block, sampler.get_input_port())
    return sampler.get_output_port()


class NoiseBlockSampler(LeafSystem):
    """One sample at a time of a noise block: at t_m = m `period` the held sample becomes
    entry m mod n of the block the input shows then, the block drawn at the last multiple
    of n `period` up to t_m (Drake's random sources draw before the discrete updates of
    the same instant).

    Input ``block`` (n * size); output ``sample`` (size), held. Float only: it holds
    random draws, and a diagram with noise sources converts to no other scalar type."""

    def __init__(self, size: int, n: int, period: float):
        LeafSystem.__init__(self)
        self.size, self.n, self.period = int(size), int(n), float(period)
        self.block_port = self.DeclareVectorInputPort("block", self.n * self.size)
        state = self.DeclareDiscreteState(self.size)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("sample", state)

    def _entry(self, context):
        m = int(round(context.get_time() / self.period))
        k = m % self.n
        return self.block_port.Eval(context)[k * self.size:(k + 1) * self.size]

    def _update(self, context, discrete_state):
        discrete_state.set_value(self._entry(context))

    def prime_samples(self, root_context):
        """Hold the sample of the current time before the first update (see
        `cvdrake.diagrams.simulation.prime_sample_holds`)."""
        ctx = self.GetMyMutableContextFromRoot(root_context)
        ctx.SetDiscreteState(self._entry(ctx))


def add_noise(builder, name, port, size, period, noise):
    """`port` plus `noise_source(...)`, or `port` itself when `noise` is None."""
    if noise is None:
        return port
    return _noisy(builder, name, port, noise_source(builder, name, size, period, noise), size)


def add_rigid_body_sensors(builder, state_port, profile: NoiseProfile) -> dict:
    """IPS and IMU sensors of a rigid-body state port (see the module doc); returns their
    output ports by name."""
    out = add_imu_sensors(builder, state_port, profile)  # the IMU's sources draw first
    out.update(add_ips_sensors(builder, state_port, profile))
    return out


def _split(builder, name, port, sizes):
    """The parts of `port` (sizes in order) as ports, through a Demultiplexer."""
    demux = builder.AddNamedSystem(f"{name}_parts", Demultiplexer(list(sizes)))
    builder.Connect(port, demux.get_input_port(0))
    return [demux.get_output_port(i) for i in range(len(sizes))]


def _noisy(builder, name, port, noise_port, size):
    adder = builder.AddNamedSystem(f"{name}_noisy", Adder(2, size))
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(noise_port, adder.get_input_port(1))
    return adder.get_output_port()


def add_ips_noise(builder, profile: NoiseProfile, block_period=IPS_PERIOD):
    """The IPS's noise source (9 entries: position, velocity, angles per IPS sample), its
    port, drawing `block_period` s of samples at a time (`noise_block`; one IPS sample by
    default, longer blocks for a fast kernel); None where the profile has no IPS noise."""
    if profile.noise("ips_position") is None:
        return None
    entries = [profile.noise(c) for c in ("ips_position", "ips_velocity", "ips_euler")
               for _ in range(3)]
    return noise_block(builder, "ips", 9, IPS_PERIOD, entries, block_period)[0]


def add_vehicle_noise_sources(builder, profile: NoiseProfile, motors: bool,
                              block_period=NOISE_BLOCK_PERIOD) -> dict:
    """The noise sources of a vehicle block's sensors for a fast kernel that samples the
    sensors itself, created in the block's order (IMU, IPS, motor speeds: a seed draws the
    same noise), each drawing `block_period` s of samples at a time: {"imu": IMU noise
    blocks, "ips": IPS noise, "motor_speeds": motor-speed noise blocks} for those the
    profile has (`motors`: whether the vehicle has rotor motors)."""
    sources = {"imu": add_imu_noise_blocks(builder, profile, block_period)[0],
               "ips": add_ips_noise(builder, profile, block_period)}
    if motors and profile.noise("motor_speeds") is not None:
        sources["motor_speeds"] = noise_block(builder, "motor_speeds", 4, MOTOR_SPEED_PERIOD,
                                              profile.noise("motor_speeds"), block_period)[0]
    return {name: port for name, port in sources.items() if port is not None}


def add_ips_sensors(builder, state_port, profile: NoiseProfile) -> dict:
    """The 100 Hz motion-capture sensors ``ips_position``, ``ips_velocity``, ``ips_euler``
    of a rigid-body state port; returns their ports. Their noise comes from one source
    (9 entries: position, velocity, angles)."""
    ips = builder.AddNamedSystem("ips_sample", ZeroOrderHold(IPS_PERIOD, 18))
    builder.Connect(state_port, ips.get_input_port())
    out = {}
    for name, rows in (("ips_position", [12, 13, 14]), ("ips_velocity", [15, 16, 17])):
        sel = builder.AddNamedSystem(f"{name}_select", MatrixGain(selector(rows)))
        builder.Connect(ips.get_output_port(), sel.get_input_port())
        out[name] = sel.get_output_port()
    ips_euler = builder.AddNamedSystem("ips_euler_angles", EulerFromState())
    builder.Connect(ips.get_output_port(), ips_euler.get_input_port(0))
    out["ips_euler"] = ips_euler.get_output_port(0)
    noise = add_ips_noise(builder, profile)
    if noise is None:
        return out
    channels = ("ips_position", "ips_velocity", "ips_euler")
    for channel, part in zip(channels, _split(builder, "ips_noise", noise, [3, 3, 3])):
        out[channel] = _noisy(builder, channel, out[channel], part, 3)
    return out


def _imu_noise_entries(profile):
    rates, angles = profile.noise("imu_rates"), profile.noise("imu_euler")
    return None if rates is None else [rates] * 3 + [angles] * 3


def add_imu_noise_blocks(builder, profile: NoiseProfile, block_period=NOISE_BLOCK_PERIOD):
    """The IMU's noise blocks as one port: n samples of 6 (body-rate noise [rad/s] (3),
    angle noise [rad] (3)) every `block_period` s, from the same source as
    `add_imu_sensors`; returns (port, n), or (None, n) without noise. A seed gives the same
    draws as in a vehicle block, where the IMU's source comes first."""
    entries = _imu_noise_entries(profile)
    if entries is None:
        return None, max(1, int(round(block_period / IMU_PERIOD)))
    return noise_block(builder, "imu", 6, IMU_PERIOD, entries, block_period)


class GyroBias(LeafSystem):
    """The gyro's bias b [rad/s] (3): `initial` at t = 0, then at every later IMU instant
    t_m = m `period` b += walk sqrt(period) w_m, with w_m entry m mod n of the input
    ``white`` (3 n: n unit Gaussian samples, the block drawn at the last multiple of n
    periods up to t_m, `gyro_bias_noise`): a random walk of density `walk`
    [rad/s/sqrt(s)]. Output ``bias`` (3), held. Float only: like `NoiseBlockSampler` it
    holds random draws, and a diagram with noise sources converts to no other scalar
    type."""

    def __init__(self, initial, walk: float, period: float, n: int = 1):
        LeafSystem.__init__(self)
        self.period, self.n = float(period), int(n)
        self.step = float(walk) * np.sqrt(self.period)
        self.white = self.DeclareVectorInputPort("white", 3 * self.n)
        state = self.DeclareDiscreteState(np.asarray(initial, dtype=float))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("bias", state)

    def _update(self, context, discrete_state):
        b = context.get_discrete_state(0).get_value()
        m = int(round(context.get_time() / self.period))
        if m == 0:  # the initial bias holds until the first sample after t = 0
            discrete_state.set_value(b)
            return
        k = m % self.n
        white = np.asarray(self.white.Eval(context))[3 * k:3 * k + 3]
        discrete_state.set_value(b + self.step * white)


_UNIT_WHITE = SensorNoise(1.0, np.inf, "1")


def gyro_bias_noise(builder, block_period=NOISE_BLOCK_PERIOD):
    """The unit Gaussian draws of the gyro bias's walk, a block of n samples (3 each)
    every n IMU periods (`block_period` s, `noise_block`); returns (port, n). Add it after
    every other noise source of a diagram, so that setting a bias leaves their draws as
    they were."""
    return noise_block(builder, "gyro_bias", 3, IMU_PERIOD, _UNIT_WHITE, block_period)


def add_gyro_bias(builder, rates_port, profile: NoiseProfile):
    """`rates_port` plus the profile's gyro bias (`GyroBias` over `gyro_bias_noise`)."""
    white, n = gyro_bias_noise(builder)
    bias = builder.AddNamedSystem("gyro_bias", GyroBias(profile.gyro_bias,
                                                        profile.gyro_bias_walk, IMU_PERIOD, n))
    builder.Connect(white, bias.white)
    return _noisy(builder, "imu_rates_biased", rates_port, bias.get_output_port(0), 3)


def add_imu_sensors(builder, state_port, profile: NoiseProfile) -> dict:
    """The 1 kHz IMU ``imu_rates``, ``imu_euler``, ``imu_attitude`` of a rigid-body state
    port; returns their ports. One noise source (6: rates, angles) feeds them (a profile's
    gyro bias is added by `add_gyro_bias`)."""
    imu = builder.AddNamedSystem("imu_sample", ZeroOrderHold(IMU_PERIOD, 18))
    builder.Connect(state_port, imu.get_input_port())
    rates = builder.AddNamedSystem("imu_rates_select", MatrixGain(selector([9, 10, 11])))
    builder.Connect(imu.get_output_port(), rates.get_input_port())
    imu_euler = builder.AddNamedSystem("imu_euler_angles", EulerFromState())
    builder.Connect(imu.get_output_port(), imu_euler.get_input_port(0))
    attitude = builder.AddNamedSystem("imu_attitude_select", MatrixGain(selector(range(9))))
    builder.Connect(imu.get_output_port(), attitude.get_input_port())
    entries = _imu_noise_entries(profile)
    if entries is None:
        return {"imu_rates": rates.get_output_port(), "imu_euler": imu_euler.get_output_port(0),
                "imu_attitude": attitude.get_output_port()}
    noise = noise_source(builder, "imu", 6, IMU_PERIOD, entries)
    rate_noise, angle_noise = _split(builder, "imu_noise", noise, [3, 3])
    rot = builder.AddNamedSystem("imu_attitude_noisy", RotationNoise())
    builder.Connect(attitude.get_output_port(), rot.get_input_port(0))
    builder.Connect(angle_noise, rot.get_input_port(1))
    return {"imu_rates": _noisy(builder, "imu_rates", rates.get_output_port(), rate_noise, 3),
            "imu_euler": _noisy(builder, "imu_euler", imu_euler.get_output_port(0),
                                angle_noise, 3),
            "imu_attitude": rot.get_output_port(0)}


def add_motor_sensors(builder, motor_speeds_port, params, profile: NoiseProfile) -> dict:
    """Motor-speed sensors (4, 1 kHz) of a port of true motor speeds [rad/s] and the thrust
    sensor computed from them with the QuadrotorParams `params` (see the module doc);
    returns the ports ``motor_speeds`` and ``thrust_sensor``."""
    speeds = builder.AddNamedSystem("motor_speed_sample", ZeroOrderHold(MOTOR_SPEED_PERIOD, 4))
    builder.Connect(motor_speeds_port, speeds.get_input_port())
    measured = add_noise(builder, "motor_speeds", speeds.get_output_port(), 4,
                         MOTOR_SPEED_PERIOD, profile.noise("motor_speeds"))
    thrust = builder.AddNamedSystem("thrust_from_speeds", ThrustFromMotorSpeeds(params))
    builder.Connect(measured, thrust.get_input_port(0))
    rate = builder.AddNamedSystem("thrust_rate", DiscreteDerivative(1, MOTOR_SPEED_PERIOD))
    builder.Connect(thrust.get_output_port(0), rate.get_input_port())
    mux = builder.AddNamedSystem("thrust_sensor", Multiplexer([1, 1]))
    builder.Connect(thrust.get_output_port(0), mux.get_input_port(0))
    builder.Connect(rate.get_output_port(), mux.get_input_port(1))
    return {"motor_speeds": measured, "thrust_sensor": mux.get_output_port(0)}
