"""Sensors and their noise: Table 4.1 at the rates of §2.3.2.

Table 4.1 (ERRATA 21: "Range" is a hard bound on a Gaussian of the given standard deviation,
angles in degrees), in SI units here:

| channel        | source | sigma            | bound            | rate    |
|----------------|--------|------------------|------------------|---------|
| position       | IPS    | 10e-6 m          | 50e-6 m          | 100 Hz  |
| velocity       | IPS    | 3e-4 m/s         | 2e-3 m/s         | 100 Hz  |
| euler (IPS)    | IPS    | 0.005 deg        | 0.02 deg         | 100 Hz  |
| euler (IMU)    | IMU    | 0.01 deg         | 0.1 deg          | 1 kHz   |
| body rates     | IMU    | 0.02 rad/s       | 0.08 rad/s       | 1 kHz   |
| motor speeds   | hall   | 2 rad/s (chosen) | 6 rad/s (chosen) | 1 kHz   |

The IMU attitude is also given as a rotation, `R_meas = R exp(hat(n))` with `n` the IMU
angle noise (the same `n` is added to the IMU Euler angles), so it is exactly a rotation.
Noise is Gaussian from Drake's `RandomSource`, clipped at the bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import sys

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from pydrake.math import cos, sin

from cvdrake.params import QuadrotorParams, declare_numbers, numbers_in
from cvdrake.plants.rigid_body import RIGID_BODY_STATE
from cvdrake.so3 import exp, rotation_to_euler

__all__ = [
    "SensorNoise",
    "NoiseProfile",
    "TABLE_4_1",
    "IPS_PERIOD",
    "IMU_PERIOD",
    "MOTOR_SPEED_PERIOD",
    "EulerFromState",
    "EulerFromState_",
    "RotationNoise",
    "RotationNoise_",
    "ThrustFromMotorSpeeds",
    "ThrustFromMotorSpeeds_",
    "PlanarMarker",
    "PlanarMarker_",
]

IPS_PERIOD = 0.01  # s, indoor positioning system (100 Hz)
IMU_PERIOD = 0.001  # s, IMU (1 kHz)
MOTOR_SPEED_PERIOD = 0.001  # s, hall-effect motor speed sensors (1 kHz)


@dataclass(frozen=True)
class SensorNoise:
    """Zero-mean Gaussian noise of standard deviation `sigma`, clipped at +-`bound` (SI)."""

    sigma: float
    bound: float
    unit: str

    def scaled(self, scale: float) -> "SensorNoise":
        """This noise with its sigma and bound multiplied by `scale` (unit kept)."""
        return SensorNoise(self.sigma * scale, self.bound * scale, self.unit)


TABLE_4_1 = {
    "ips_position": SensorNoise(10e-6, 50e-6, "m"),
    "ips_velocity": SensorNoise(3e-4, 2e-3, "m/s"),
    "ips_euler": SensorNoise(np.radians(0.005), np.radians(0.02), "rad"),
    "imu_euler": SensorNoise(np.radians(0.01), np.radians(0.1), "rad"),
    "imu_rates": SensorNoise(0.02, 0.08, "rad/s"),
    "motor_speeds": SensorNoise(2.0, 6.0, "rad/s"),
}

_PROFILES = ("none", "table-4.1")


@dataclass(frozen=True)
class NoiseProfile:
    """A named noise level: `none`, or `table-4.1` with every sigma and bound times `scale`;
    and a gyro bias (beyond Table 4.1, off by default): `gyro_bias` [rad/s] at t = 0 on
    each axis, drifting as a random walk of density `gyro_bias_walk` [rad/s/sqrt(s)] (a
    MEMS gyro: about 0.01 rad/s and 1e-4 rad/s/sqrt(s)). The bias is added to the IMU's
    body rates whatever the profile."""

    name: str = "none"
    scale: float = 1.0
    gyro_bias: tuple = (0.0, 0.0, 0.0)
    gyro_bias_walk: float = 0.0

    def __post_init__(self):
        if self.name not in _PROFILES:
            raise ValueError(f"noise profile must be one of {', '.join(_PROFILES)}, "
                             f"got {self.name!r}")
        if not (np.isfinite(self.scale) and self.scale >= 0):
            raise ValueError(f"noise scale must be a finite number >= 0, got {self.scale}")
        bias = np.asarray(self.gyro_bias, dtype=float)
        if bias.shape != (3,) or not np.all(np.isfinite(bias)):
            raise ValueError(f"gyro bias must be 3 finite numbers [rad/s], got {self.gyro_bias}")
        object.__setattr__(self, "gyro_bias", tuple(float(b) for b in bias))
        if not (np.isfinite(self.gyro_bias_walk) and self.gyro_bias_walk >= 0):
            raise ValueError(f"gyro bias walk must be a finite number >= 0 [rad/s/sqrt(s)], "
                             f"got {self.gyro_bias_walk}")

    @classmethod
    def from_table(cls, table: dict) -> "NoiseProfile":
        """The profile of a config's `noise` table (`profile`, `scale`, and optionally
        `gyro_bias`, `gyro_bias_walk`)."""
        return cls(table["profile"], table["scale"], tuple(table.get("gyro_bias", (0, 0, 0))),
                   float(table.get("gyro_bias_walk", 0.0)))

    @property
    def has_gyro_bias(self) -> bool:
        """Whether the profile has a constant gyro bias or a bias random walk."""
        return any(self.gyro_bias) or self.gyro_bias_walk > 0

    @property
    def enabled(self) -> bool:
        """Whether the profile adds any noise (not "none", scale above 0)."""
        return self.name != "none" and self.scale > 0

    def noise(self, channel: str) -> SensorNoise | None:
        """The noise of `channel` (a key of TABLE_4_1) under this profile, None if off."""
        if channel not in TABLE_4_1:
            raise ValueError(f"unknown sensor channel {channel!r}; "
                             f"known: {', '.join(TABLE_4_1)}")
        return TABLE_4_1[channel].scaled(self.scale) if self.enabled else None


@TemplateSystem.define("EulerFromState_", scope=sys.modules[__name__])
def EulerFromState_(T):
    class Impl(LeafSystem_[T]):
        """z-y-x Euler angles of the attitude in a rigid-body state.

        Input port ``state`` (18). Output port ``euler`` (3): (phi, theta, psi) [rad].
        """

        def _construct(self, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("state", 18)
            self.DeclareVectorOutputPort("euler", 3, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter)

        def _calc(self, context, output):
            x = self.get_input_port(0).Eval(context)
            R = np.asarray(x[RIGID_BODY_STATE["R"]]).reshape(3, 3)
            output.SetFromVector(rotation_to_euler(R))

    return Impl


@TemplateSystem.define("PlanarMarker_", scope=sys.modules[__name__])
def PlanarMarker_(T):
    class Impl(LeafSystem_[T]):
        """What an IPS sees of a ground robot: the pose of its marker frame, `offset` =
        (forward, left) [m] from the rear axle in the body frame (a calibration error of
        §3.3.2 when non-zero).

        Input port ``state`` (>= 3: x1, x2 [m], x3 [rad], ...). Output port ``pose`` (3):
        (x1 + a cos x3 - b sin x3, x2 + a sin x3 + b cos x3, x3). Numeric parameter: the
        offset (a, b) (set in a Context, it replaces `offset`).
        """

        def _construct(self, size, offset=(0.0, 0.0), converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.size = int(size)
            self.offset = np.asarray(offset, float)
            if self.size < 3 or self.offset.shape != (2,) or not np.all(
                    np.isfinite(self.offset)):
                raise ValueError(f"PlanarMarker: need a state of size >= 3 and a finite "
                                 f"(forward, left) offset, got {size}, {offset!r}")
            self.DeclareVectorInputPort("state", self.size)
            self._offset_index = self.DeclareNumericParameter(BasicVector_[T](self.offset))
            self.DeclareVectorOutputPort("pose", 3, self._calc, prerequisites_of_calc={
                self.all_input_ports_ticket(), self.all_parameters_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.size, other.offset, converter=converter)

        def _calc(self, context, output):
            x = self.get_input_port(0).Eval(context)
            a, b = context.get_numeric_parameter(self._offset_index).CopyToVector()
            c, s = cos(x[2]), sin(x[2])
            output.SetFromVector([x[0] + a * c - b * s, x[1] + a * s + b * c, x[2]])

    return Impl


PlanarMarker = PlanarMarker_[None]


@TemplateSystem.define("RotationNoise_", scope=sys.modules[__name__])
def RotationNoise_(T):
    class Impl(LeafSystem_[T]):
        """Attitude with rotation noise: `R_meas = R exp(hat(n))`, a rotation for any n.

        Input ports ``R`` (9, row-major) and ``noise`` (3) [rad]. Output ``R_measured`` (9).
        """

        def _construct(self, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.DeclareVectorInputPort("R", 9)
            self.DeclareVectorInputPort("noise", 3)
            self.DeclareVectorOutputPort("R_measured", 9, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter)

        def _calc(self, context, output):
            R = np.asarray(self.get_input_port(0).Eval(context)).reshape(3, 3)
            n = self.get_input_port(1).Eval(context)
            output.SetFromVector((R @ exp(n)).reshape(9))

    return Impl


@TemplateSystem.define("ThrustFromMotorSpeeds_", scope=sys.modules[__name__])
def ThrustFromMotorSpeeds_(T):
    class Impl(LeafSystem_[T]):
        """Total thrust from measured motor speeds: `sum_i a + b (omega_i / k)^2` ((2.9)).

        Input port ``motor_speeds`` (4) [rad/s]. Output port ``thrust`` (1) [N].
        (A stopped rotor reads the fit's offset `a`, as (2.9) does at pwm 0.) Numeric
        parameter `numbers_index`: the numbers of `params` (`cvdrake.params.VehicleNumbers`).
        """

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.params = QuadrotorParams() if params is None else params
            self.numbers_index = declare_numbers(self, T, self.params)
            self.DeclareVectorInputPort("motor_speeds", 4)
            self.DeclareVectorOutputPort("thrust", 1, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _calc(self, context, output):
            w = self.get_input_port(0).Eval(context)
            params = numbers_in(context, self.numbers_index, self.params)
            k = params.motor_speed_per_pwm
            output.SetFromVector([sum(params.rotor_force(w[i] / k) for i in range(4))])

    return Impl


EulerFromState = EulerFromState_[None]
RotationNoise = RotationNoise_[None]
ThrustFromMotorSpeeds = ThrustFromMotorSpeeds_[None]
