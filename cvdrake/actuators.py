"""The quadrotor's actuator chain: force command -> pwm (inverse of (2.9)) -> saturation ->
first-order motor -> rotor force, with motor speeds (the hall-effect sensor of §2.3.2) and an
optional rotor failure at a chosen time."""

import sys

import numpy as np
from pydrake.math import max as smax
from pydrake.math import min as smin
from pydrake.symbolic import if_then_else
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.params import QuadrotorParams, declare_numbers, numbers_in
from cvdrake.scalar import is_symbolic, value_of

__all__ = ["QuadrotorActuators", "QuadrotorActuators_"]


@TemplateSystem.define("QuadrotorActuators_", scope=sys.modules[__name__])
def QuadrotorActuators_(T):
    class Impl(LeafSystem_[T]):
        """Four motors of a quadrotor.

        Input port ``rotor_force_command`` (4) [N]. Output ports ``rotor_forces`` (4) [N,
        produced], ``motor_speeds`` (4) [rad/s], ``pwm`` (4) [the saturated command, pwm_floor ..
        pwm_cap]. Continuous state: the motor speeds (4) when the motor time constant is
        positive; with 0 the motors are static (speed = commanded, no state).

        pwm = clip(pwm_for_force(f_cmd), pwm_floor, pwm_cap) (inverse (2.9); the floor 0,
        or -pwm_cap for reversible rotors); speed command
        k pwm (k = motor_speed_per_pwm); tau_m speed' = k pwm - speed; force
        f = a + b (speed / k)^2 (2.9). Keyword ``failed_rotor`` (1..4 or None) and
        ``failure_time`` [s]: from that time on the rotor gives no force and its speed
        decays to 0 (its motor ignores the command; the ``pwm`` port still shows what it
        is sent, which a fault detector compares the measured speed against). A failure
        time > 0 is a numeric parameter (1: the time; `failure_time_index` its group), so
        a compiled form serves every such time; a rotor failed from the start (0) is
        structure. So are the numbers of `params` (`numbers_index`: pwm map, cap, motor
        speed per pwm and time constant); whether the motors have dynamics (a time
        constant > 0) and reversible rotors are structure.
        """

        def _construct(self, params=None, *, failed_rotor=None, failure_time=0.0,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = QuadrotorParams() if params is None else params
            if not isinstance(params, QuadrotorParams):
                raise ValueError("QuadrotorActuators: params must be a QuadrotorParams")
            if failed_rotor not in (None, 1, 2, 3, 4):
                raise ValueError(
                    f"QuadrotorActuators: failed_rotor must be 1..4 or None, got {failed_rotor!r}")
            if not np.isfinite(failure_time) or failure_time < 0:
                raise ValueError(
                    f"QuadrotorActuators: failure_time must be >= 0 s, got {failure_time}")
            self.params = params
            self.failed_rotor = failed_rotor
            self.failure_time = float(failure_time)
            self.command_port = self.DeclareVectorInputPort("rotor_force_command", 4)
            self.numbers_index = declare_numbers(self, T, params)
            self.failure_time_index = self.DeclareNumericParameter(
                BasicVector_[T]([self.failure_time])) if self.switches_off() else None
            self.dynamic = params.motor_time_constant > 0
            if self.dynamic:
                self.DeclareContinuousState(BasicVector_[T](np.full(4, self.hover_speed())))
            prereq = {self.all_state_ticket(), self.all_input_ports_ticket(), self.time_ticket()}
            self.DeclareVectorOutputPort("rotor_forces", 4, self._calc_forces,
                                         prerequisites_of_calc=prereq)
            self.DeclareVectorOutputPort("motor_speeds", 4, self._calc_speeds,
                                         prerequisites_of_calc=prereq)
            self.DeclareVectorOutputPort("pwm", 4, self._calc_pwm,
                                         prerequisites_of_calc=prereq)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, failed_rotor=other.failed_rotor,
                            failure_time=other.failure_time, converter=converter)

        def hover_speed(self) -> float:
            """Motor speed [rad/s] of hover with four rotors."""
            return self.params.hover_pwm() * self.params.motor_speed_per_pwm

        def speed_for_force(self, force: float) -> float:
            """Steady motor speed [rad/s] that gives `force` [N] (inside the pwm range)."""
            params = self.params
            pwm = float(np.clip(params.pwm_for_force(force), params.pwm_floor, params.pwm_cap))
            return pwm * self.params.motor_speed_per_pwm

        def switches_off(self) -> bool:
            """Whether a rotor fails during the run (at `failure_time` > 0)."""
            return self.failed_rotor is not None and self.failure_time > 0

        def _alive(self, context):
            """Per-rotor factor: 1 while the rotor works, 0 once it has failed."""
            t = context.get_time()
            alive = [1.0 + 0.0 * t for _ in range(4)]
            if self.failed_rotor is not None:
                i = self.failed_rotor - 1
                if not self.switches_off():  # failed from the start: no switch at all
                    alive[i] = 0.0 * t
                    return alive
                when = context.get_numeric_parameter(self.failure_time_index)[0]
                if is_symbolic(t) or is_symbolic(when):
                    alive[i] = if_then_else(t >= when, 0.0, 1.0)
                else:
                    alive[i] = 0.0 * t if value_of(t) >= value_of(when) else 1.0 + 0.0 * t
            return alive

        def _params(self, context):
            """The parameter set on the numbers the `context` holds."""
            return numbers_in(context, self.numbers_index, self.params)

        def _pwm(self, context, params):
            f_cmd = self.command_port.Eval(context)
            cap, floor = params.pwm_cap, params.pwm_floor
            return np.array([smin(smax(params.pwm_for_force(f_cmd[i]), floor), cap)
                             for i in range(4)])

        def _speed_targets(self, context, params):
            """The speeds the motors run to: k pwm, 0 for a failed one [rad/s]."""
            alive = self._alive(context)
            return np.array(alive) * self._pwm(context, params) * params.motor_speed_per_pwm

        def _speeds(self, context, params):
            if self.dynamic:
                return context.get_continuous_state_vector().CopyToVector()
            return self._speed_targets(context, params)

        def _calc_pwm(self, context, output):
            output.SetFromVector(self._pwm(context, self._params(context)))

        def _calc_speeds(self, context, output):
            output.SetFromVector(self._speeds(context, self._params(context)))

        def _calc_forces(self, context, output):
            params = self._params(context)
            speeds = self._speeds(context, params)
            alive = self._alive(context)
            k = params.motor_speed_per_pwm
            output.SetFromVector(np.array(
                [alive[i] * params.rotor_force(speeds[i] / k) for i in range(4)]))

        def DoCalcTimeDerivatives(self, context, derivatives):
            if not self.dynamic:  # static motors: no state (Drake still asks a Diagram's leaves)
                return
            params = self._params(context)
            speeds = context.get_continuous_state_vector().CopyToVector()
            target = self._speed_targets(context, params)
            derivatives.get_mutable_vector().SetFromVector(
                (target - speeds) / params.motor_time_constant)

    return Impl


QuadrotorActuators = QuadrotorActuators_[None]
