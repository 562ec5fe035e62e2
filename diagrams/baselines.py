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
  default weights, realised by the outer loop and the "linear" law (`HoverLQR.tables`).
"""

from __future__ import annotations

import copy

from cvdrake.controllers.baselines import hover_lqr
from cvdrake.params import RigidBodyParams
from cvdrake.diagrams.config import unknown_name

__all__ = ["CONTROLLERS", "controller_tables", "THESIS_INTEGRAL_GAIN"]

CONTROLLERS = ("thesis", "thesis-integral", "lee-se3", "lqr")
THESIS_INTEGRAL_GAIN = 2.0  # 1/s^3, k_i of "thesis-integral" (k_x = k_v = 4)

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
    raise unknown_name("controller", name, CONTROLLERS, "cvdrake.diagrams.baselines")
