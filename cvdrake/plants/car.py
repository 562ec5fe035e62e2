"""The kinematic car-like robot (3.1)."""

import math
import sys

import numpy as np
from pydrake.math import cos, sin, tan
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.params import CarParams, declare_numbers, numbers_in
from cvdrake.plants.ports import declare_state_ports
from cvdrake.scalar import is_symbolic, value_of

__all__ = ["CarPlant", "CarPlant_", "CAR_STATE_SIZE", "STEERING_COS_LIMIT", "check_steering"]

CAR_STATE_SIZE = 4
# Steering angles with |cos x4| below this stop the run (tan x4 is unbounded at 90 deg).
STEERING_COS_LIMIT = 1e-6


def check_steering(steering, t):
    """ValueError where the steering angle `steering` [rad] at time `t` [s] has |cos| below
    `STEERING_COS_LIMIT`: at 90 deg, where tan x4 is unbounded."""
    if abs(math.cos(steering)) < STEERING_COS_LIMIT:
        raise ValueError(f"CarPlant: steering angle x4 = {math.degrees(steering):.4f} deg at "
                         f"t = {t:.6g} s reached 90 deg (tan x4 unbounded)")


# implements: (3.1)
@TemplateSystem.define("CarPlant_", scope=sys.modules[__name__])
def CarPlant_(T):
    class Impl(LeafSystem_[T]):
        """Kinematic car (3.1): x1' = v cos x3, x2' = v sin x3, x3' = (v / l) tan x4,
        x4' = omega.

        Input port ``speed_steering_rate`` (2): (v [m/s], omega [rad/s]).
        Output port ``state`` (4): (x1, x2 [m] rear-axle position, x3 [rad] heading,
        x4 [rad] steering angle). Continuous state: the same.
        Keyword arguments: ``params`` (CarParams: wheelbase l, steering limit);
        ``linkage_error`` [rad]: the wheels stand at x4 + linkage_error (an error of the
        steering linkage that a controller's model does not know, §3.3.1);
        ``limit_steering``: hold x4 inside +-max_steering_deg (the servo's travel; floats
        only); ``linkage_state``: the linkage error is a fifth state b (constant, b' = 0;
        ``state`` then has 5 entries, the wheels stand at x4 + b), for an estimator that
        learns it. With the defaults the model is (3.1) exactly. Numeric parameters: the
        CarParams numbers (`declare_numbers`) and the linkage error (set in a Context, they
        replace `params` and `linkage_error`).
        """

        def _construct(self, params=None, *, linkage_error=0.0, limit_steering=False,
                       linkage_state=False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = CarParams() if params is None else params
            if not isinstance(params, CarParams):
                raise ValueError("CarPlant: params must be a CarParams")
            if not (np.isfinite(linkage_error) and abs(linkage_error) < np.pi / 4):
                raise ValueError(f"CarPlant: linkage_error must be a finite angle below 45 deg "
                                 f"[rad], got {linkage_error}")
            self.params = params
            self.linkage_error = float(linkage_error)
            self.limit_steering = bool(limit_steering)
            self.linkage_state = bool(linkage_state)
            if self.linkage_state and self.linkage_error:
                raise ValueError("CarPlant: a linkage_state replaces the constant linkage_error")
            size = CAR_STATE_SIZE + self.linkage_state
            self.input_port, self.state_port = declare_state_ports(
                self, T, np.zeros(size), "speed_steering_rate", 2)
            self._numbers = declare_numbers(self, T, params)
            self._linkage = self.DeclareNumericParameter(
                BasicVector_[T](np.array([self.linkage_error])))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, linkage_error=other.linkage_error,
                            limit_steering=other.limit_steering,
                            linkage_state=other.linkage_state, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            if not is_symbolic(x[3]):
                check_steering(value_of(x[3]), value_of(context.get_time()))
            u = self.input_port.Eval(context)
            derivatives.get_mutable_vector().SetFromVector(self.dynamics(
                x, u, numbers_in(context, self._numbers, self.params),
                context.get_numeric_parameter(self._linkage).GetAtIndex(0)))

        def dynamics(self, x, u, params=None, linkage_error=None):
            """State derivative for state `x` (4, or 5 with the linkage state) and input
            `u` = (v, omega) (2); `params` and `linkage_error` default to the system's."""
            params = self.params if params is None else params
            linkage_error = self.linkage_error if linkage_error is None else linkage_error
            v, omega = u[0], u[1]
            if self.limit_steering:
                if is_symbolic(x[3], omega):
                    raise ValueError("CarPlant: the steering stop has no symbolic form "
                                     "(limit_steering=True runs on float and AutoDiffXd)")
                limit = np.radians(value_of(params.max_steering_deg))
                if value_of(x[3]) * np.sign(value_of(omega)) >= limit:
                    omega = 0.0 * omega  # at the stop, pushing outwards
            if self.linkage_state:
                wheels = x[3] + x[4]
            else:
                wheels = x[3] + linkage_error
            rates = [v * cos(x[2]), v * sin(x[2]), v * tan(wheels) / params.l, omega]
            return np.array(rates + [0.0 * omega] if self.linkage_state else rates)

    return Impl


CarPlant = CarPlant_[None]
