"""Recipe: add an attitude law. Put this file in `cvdrake/controllers/` (any module of the
package is imported before the registry's first look-up) or import it before use: the law
is then a choice of `attitude.law` in every attitude and cascade scenario, its parameters
keys of the `attitude` table (`cvdrake run attitude-stabilization --set
attitude.law=6.19-damped --set attitude.factor=3`), and `check_attitude_candidate` takes
it. A law of your own keeps the contract `cvdrake.controllers.AttitudeController`; this one
reuses (6.19)."""

import numpy as np

from cvdrake.controllers import GAIN_K1, GAIN_K2, AttitudeLaw, register_law
from cvdrake.controllers.attitude import AlmostGlobalController
from cvdrake.declarations import Key


def damped(*, J, K1, K2, factor):
    """(6.19) with its rate gain K2 scaled by `factor`."""
    return AlmostGlobalController(J=J, K1=K1, K2=factor * np.asarray(K2))


register_law(AttitudeLaw(
    "6.19-damped", build=damped, summary="(6.19) with its damping K2 scaled",
    parameters={"K1": GAIN_K1, "K2": GAIN_K2,
                "factor": Key("", "factor on K2", range=(0.1, 10.0), default=2.0)}))
