"""The controllers a comparison flies on the cascade, by name: each one's `attitude` and
`position` config tables for a body (`controller_tables`).

* "thesis": the outer loop (7.5) with its rate terms over (6.19), the cascade's defaults
  (`INNER_LAW`, k_x = k_v = 4);
* "thesis-integral": the same with integral action on the position error (k_i = 2 1/s^3,
  `THESIS_INTEGRAL_GAIN`: poles -2.84, -0.58 +- 0.61i; the integral term bounded at
  2 m/s^2);
* "lee-se3": the same outer loop over the attitude law on SE(3) of Lee, Leok and
  McClamroch (2010) with the same gains; its position part is (7.5)-(7.8) with the thrust
  projected on the current b3 (`thrust_projection`);
* "lqr": the hover LQR of `cvdrake.controllers.baselines.hover_lqr` for the body at its
  default weights, realised by the outer loop and the "linear" law (`HoverLQR.tables`);
* "px4": PX4's structure (`cvdrake.controllers.px4`): its position P over velocity PI loop
  at its default gains (`px4_position_gains`: (7.5) with integral action, no rate terms,
  the yaw held as in PX4's position control),
  over the "px4" law (quaternion P over a PID rate loop) at the thesis cascade's
  bandwidth (K1 = 100, K2 = 20: attitude gain 5 1/s, rate gain 20 1/s), a rate integral
  of K_I = 20 1/s^2 (PX4's ratio of rate I to P, about 1 1/s) and no D term
  (`PX4_RATE_DERIVATIVE`: with Table 4.1's gyro noise, D at PX4's ratio of 0.02 s costs
  the circle 8 cm of its 6 mm).
"""

from __future__ import annotations

import copy

from cvdrake.controllers.baselines import hover_lqr
from cvdrake.controllers.px4 import px4_position_gains
from cvdrake.params import RigidBodyParams
from cvdrake.diagrams.config import unknown_name

__all__ = ["CONTROLLERS", "controller_tables", "THESIS_INTEGRAL_GAIN", "PX4_RATE_INTEGRAL",
           "PX4_RATE_DERIVATIVE"]

CONTROLLERS = ("thesis", "thesis-integral", "lee-se3", "lqr", "px4")
THESIS_INTEGRAL_GAIN = 2.0  # 1/s^3, k_i of "thesis-integral" (k_x = k_v = 4)
PX4_RATE_INTEGRAL = 20.0  # 1/s^2, K_I of "px4"
PX4_RATE_DERIVATIVE = 0.0  # K_D of "px4"

_THESIS_POSITION = {"k_x": 4.0, "k_v": 4.0, "k_i": 0.0, "omega_terms": True,
                    "thrust_projection": False}


def controller_tables(name: str, body: RigidBodyParams) -> dict:
    """{"attitude": table, "position": table} of the controller `name` (one of
    `CONTROLLERS`) for `body` (the LQR's design model); the position table carries the
    gains, the integral gain, the rate terms and the thrust projection, a scenario keeps
    its other keys. ConfigError naming the known
    ones for another name."""
    from cvdrake.diagrams.cascade import INNER_LAW

    if name == "thesis":
        return {"attitude": dict(INNER_LAW), "position": dict(_THESIS_POSITION)}
    if name == "thesis-integral":
        return {"attitude": dict(INNER_LAW),
                "position": {**_THESIS_POSITION, "k_i": THESIS_INTEGRAL_GAIN}}
    if name == "lee-se3":
        return {"attitude": {**INNER_LAW, "law": "lee-se3"},
                "position": {**_THESIS_POSITION, "thrust_projection": True}}
    if name == "lqr":
        return copy.deepcopy(hover_lqr(body).tables())
    if name == "px4":
        return {"attitude": {**INNER_LAW, "law": "px4", "K_I": PX4_RATE_INTEGRAL,
                             "K_D": PX4_RATE_DERIVATIVE},
                "position": {**_THESIS_POSITION, **px4_position_gains(),
                             "omega_terms": False, "heading_mode": "fixed"}}
    raise unknown_name("controller", name, CONTROLLERS, "cvdrake.diagrams.baselines")
