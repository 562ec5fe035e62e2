"""A rotor-failure detector from commanded against measured motor speed.

Each motor is first order (`QuadrotorParams.motor_time_constant` tau_m, speed k pwm at
steady state), so the detector runs that model on the pwm the flight computer sends and
compares it with the hall-effect sensors:

    omega_hat(t_k) = a omega_hat(t_{k-1}) + (1 - a) k pwm_{k-1},   a = exp(-T / tau_m)
    r_i = omega_hat_i - omega_measured_i                            (residual, rad/s)

with T the sensors' period and pwm_{k-1} the command held over the last period (exact for
a healthy motor, whose measured speed then differs only by the sensor noise). A rotor
whose |r_i| exceeds `threshold` for `persistence` consecutive samples is declared failed;
the declaration reaches the output `latency` seconds later (the time to decide and act).
Only the first failure is reported (latched).

At an update instant Drake hands every discrete system the values from before that
instant's updates: the measured speed of the last sample and the command held since then,
which is what the model above needs (the residual is that of the previous sample). The
model starts at the second sample from the speeds measured at the first (before the
first, the command held is not the one the motors ran on).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from cvdrake.params import QuadrotorParams
from cvdrake.sampled import detector_report, detector_residuals, detector_step
from cvdrake.sensors import MOTOR_SPEED_PERIOD

__all__ = ["RotorFailureDetector", "DETECTOR_STATE_SIZE"]

# discrete state (`cvdrake.sampled.detector_step`): model speeds (4), counts (4), started,
# declared rotor, declared at, the largest |residual| outside the run of samples that
# declared, that of the current run
_DECLARED, _PEAK = 10, 11
DETECTOR_STATE_SIZE = 13


class RotorFailureDetector(LeafSystem):
    """The detector of the module doc, sampled with the motor-speed sensors.

    Input ports ``pwm`` (4, the commands sent to the motors) and ``motor_speeds`` (4,
    measured [rad/s]). Output ports ``failed_rotor`` (1): 0 while no failure is reported,
    then the rotor's number 1..4; ``residuals`` (4) [rad/s]; ``declared_at`` (1): the time
    [s] the failure was declared (before `latency`), -1 before; ``residual_peak`` (1): the
    largest |residual| [rad/s] of every sample but the run of samples that declared (the
    margin to a false alarm, against `threshold`). Keywords `threshold`
    [rad/s] (> 0), `persistence` (samples, >= 1), `latency` [s] (>= 0), `period` [s].
    Float only (a plain LeafSystem): it counts and latches a discrete decision, which has
    no derivative to take."""

    def __init__(self, params: QuadrotorParams, *, threshold=30.0, persistence=2,
                 latency=0.0, period=MOTOR_SPEED_PERIOD):
        LeafSystem.__init__(self)
        if not isinstance(params, QuadrotorParams):
            raise ValueError("RotorFailureDetector: params must be a QuadrotorParams")
        if not params.motor_time_constant > 0:
            raise ValueError("RotorFailureDetector: models first-order motors; "
                             "motor_time_constant must be > 0 s")
        if not (np.isfinite(threshold) and threshold > 0):
            raise ValueError(f"RotorFailureDetector: threshold must be > 0 rad/s, got "
                             f"{threshold}")
        if int(persistence) != persistence or persistence < 1:
            raise ValueError(f"RotorFailureDetector: persistence must be a whole number of "
                             f"samples >= 1, got {persistence}")
        if not (np.isfinite(latency) and latency >= 0):
            raise ValueError(f"RotorFailureDetector: latency must be >= 0 s, got {latency}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"RotorFailureDetector: period must be > 0 s, got {period}")
        self.params = params
        self.threshold, self.persistence = float(threshold), int(persistence)
        self.latency, self.period = float(latency), float(period)
        self.model_step = float(np.exp(-period / params.motor_time_constant))  # a above
        self.pwm_port = self.DeclareVectorInputPort("pwm", 4)
        self.speed_port = self.DeclareVectorInputPort("motor_speeds", 4)
        initial = np.zeros(DETECTOR_STATE_SIZE)
        initial[_DECLARED] = -1.0
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("failed_rotor", 1, self._calc_failed,
                                     prerequisites_of_calc={self.all_state_ticket(),
                                                            self.time_ticket()})
        self.DeclareVectorOutputPort("residuals", 4, self._calc_residuals,
                                     prerequisites_of_calc={self.all_state_ticket(),
                                                            self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort("declared_at", 1, self._calc_declared,
                                     prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("residual_peak", 1, self._calc_peak,
                                     prerequisites_of_calc={self.all_state_ticket()})

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        target = self.pwm_port.Eval(context) * self.params.motor_speed_per_pwm
        discrete_state.get_mutable_vector(self._state).SetFromVector(detector_step(
            x, self.speed_port.Eval(context), target, context.get_time(), self.threshold,
            self.persistence, self.model_step))

    def _calc_failed(self, context, output):
        output.SetAtIndex(0, detector_report(context.get_discrete_state(self._state)
                                             .get_value(), context.get_time(), self.latency))

    def _calc_residuals(self, context, output):
        output.SetFromVector(detector_residuals(
            context.get_discrete_state(self._state).get_value(), self.speed_port.Eval(context)))

    def _calc_declared(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[_DECLARED])

    def _calc_peak(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[_PEAK])
