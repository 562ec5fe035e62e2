"""Path following for the car-like robot (chapter 3): dynamic extension (3.4) of the speed
by two integrators, virtual outputs (3.6) `pi` (tangential: the arc length at the closest
point) and `alpha = s o h` (transversal), the feedback (3.10) and the linear laws (3.12),
(3.13), all produced by the engine of `cvdrake.tfl` for any `cvdrake.paths.Path`.

Extended state (6): (x1, x2 [m], x3 heading [rad], x4 steering angle [rad], x5 = zeta1
[m/s] speed offset, x6 = zeta2 [m/s^2]); speed `v = v_bar + x5`; inputs w = (u1 = zeta2',
u2 = steering rate).
"""

from __future__ import annotations

import numpy as np

from cvdrake.params import CarParams
from cvdrake.paths import Path
from cvdrake.plants import CarPlant
from cvdrake.tfl import ControlAffineForm, TransverseFeedbackLinearization, VirtualOutput, extend
from cvdrake.tfl_law import TFLController, constant_speed_reference

__all__ = ["TABLE_3_1", "car_model", "car_path_following", "on_path_state"]

# Table 3.1 with the sign convention v = -(k1 xi1 + k2 xi2 + k3 xi3): s^3 + 10 s^2 + 20 s + 30
# (transversal) and s^2 + 20 s + 30 on the speed error (tangential, k4 = 0: no point on the
# path is stabilised) are Hurwitz.
TABLE_3_1 = {"transversal": (30.0, 20.0, 10.0), "tangential": (0.0, 30.0, 20.0)}
EXTENSION = ([2, 0], "speed through two integrators, steering rate direct")


# implements: (3.4) (3.5)
def car_model(params: CarParams | None = None, nominal_speed: float = 0.3, **plant_options):
    """The extended car (3.5): CarPlant behind the dynamic extension (3.4), input w (2),
    state (6). `plant_options` go to CarPlant (linkage_error, limit_steering)."""
    return extend(CarPlant(params, **plant_options), EXTENSION[0], [nominal_speed, 0.0],
                  name="car (extended)")


def on_path_state(path: Path, lam: float, params: CarParams | None = None):
    """The extended state on the path at parameter `lam`: on the curve, heading along its
    tangent, steering for its curvature, nominal speed (x5 = x6 = 0)."""
    params = CarParams() if params is None else params
    c, c1, c2 = path.sigma(lam)
    kappa = (c1[0] * c2[1] - c1[1] * c2[0]) / np.linalg.norm(c1) ** 3
    return np.array([c[0], c[1], np.arctan2(c1[1], c1[0]), np.arctan(params.l * kappa),
                     0.0, 0.0])


# implements: (3.6)-(3.13) -- Table 3.1 gains
def car_path_following(path: Path, *, params: CarParams | None = None, speed: float = 0.3,
                       gains=None, period: float | None = None, offset: float = 0.0):
    """The chapter-3 controller for `path` at `speed` [m/s] along it (the nominal speed of
    the extension too): a `TFLController` with input ``state`` (6) and output ``input``
    (w, 2). Its `.tfl` holds the derivation (relative degree {3, 3}, D, T)."""
    params = CarParams() if params is None else params
    if path.dim != 2:
        raise ValueError(f"car_path_following: the car needs a planar path, got {path.name}")
    if not (np.isfinite(speed) and speed != 0):
        raise ValueError(f"car_path_following: speed must be non-zero (D is singular at "
                         f"v = 0), got {speed}")
    gains = TABLE_3_1 if gains is None else gains
    form = ControlAffineForm.from_system(car_model(params, speed), parameters=True)
    h, q = form.x[:2], path.number_variables
    lam0 = 0.5 * (path.domain[0] + path.domain[1])
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput.of("pi", path.tangential_output(h, q)),
                  VirtualOutput("alpha", path.transversal_outputs(h, q)[0])],
        at=on_path_state(path, lam0, params), numbers=(q, path.numbers),
        singular_hint="v + x5 = 0, the car stops (D needs a non-zero speed)")
    period_length = path.arclength(path.domain[1]) if path.closed else None
    return TFLController(
        tfl, [gains["tangential"], gains["transversal"]],
        [constant_speed_reference(speed, 3), None], periods=[period_length, None],
        period=period, offset=offset)
