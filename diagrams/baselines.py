"""The controllers a comparison flies on the cascade, by name: each one's `attitude` and
`position` config tables for a body (`controller_tables`).

* "thesis": the outer loop (7.5) with its rate terms over (6.19), the cascade's defaults
  (`INNER_LAW`, k_x = k_v = 4);
* "lee-se3": the same outer loop over the attitude law on SE(3) of Lee, Leok and
  McClamroch (2010) with the same gains (its position part is (7.5)-(7.8) but for the
  thrust, which it projects on the current b3);
* "lqr": the hover LQR of `cvdrake.controllers.baselines.hover_lqr` for the body at its
  default weights, realised by the outer loop and the "linear" law (`HoverLQR.tables`).
"""

from __future__ import annotations

import copy

from cvdrake.controllers.baselines import hover_lqr
from cvdrake.params import RigidBodyParams
from cvdrake.diagrams.config import unknown_name

__all__ = ["CONTROLLERS", "controller_tables"]

CONTROLLERS = ("thesis", "lee-se3", "lqr")

_THESIS_POSITION = {"k_x": 4.0, "k_v": 4.0, "omega_terms": True}


def controller_tables(name: str, body: RigidBodyParams) -> dict:
    """{"attitude": table, "position": table} of the controller `name` (one of
    `CONTROLLERS`) for `body` (the LQR's design model); the position table carries the
    gains and rate terms, a scenario keeps its other keys. ConfigError naming the known
    ones for another name."""
    from cvdrake.diagrams.cascade import INNER_LAW

    if name == "thesis":
        return {"attitude": dict(INNER_LAW), "position": dict(_THESIS_POSITION)}
    if name == "lee-se3":
        return {"attitude": {**INNER_LAW, "law": "lee-se3"},
                "position": dict(_THESIS_POSITION)}
    if name == "lqr":
        return copy.deepcopy(hover_lqr(body).tables())
    raise unknown_name("controller", name, CONTROLLERS, "cvdrake.diagrams.baselines")
