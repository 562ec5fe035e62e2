"""Swap the attitude law of a scenario: the same start, the same gains, three laws of the
class C_R -- the printed (6.19), the exact law (6.12) with the error function of Example
6.4.2, and the same exact law with an error function of your own.

    python docs/examples/swap_a_controller.py

Prints each law's settling time and peak torque.
"""

import numpy as np

from cvdrake import diagrams, so3
from cvdrake.controllers import ExactCRController
from cvdrake.params import RigidBodyParams
from cvdrake.plants import rigid_body_state
from cvdrake.references import constant
from cvdrake.diagrams.attitude import build_attitude_loop
from cvdrake.diagrams.simulation import make_simulator


def by_name(law):
    """A registered law through the scenario's config key `attitude.law`."""
    r = diagrams.run("attitude-stabilization", {"attitude.law": law}, duration=8.0)
    return r.metrics["settling_time"], r.metrics["max_torque"]


def my_error_function(R, R_d):
    """f = (E - E^T) / 2 with E = R_d^T R: the skew part of the attitude error (a member of
    F_R near the identity; the exact law inverts its derivative)."""
    E = R_d.T @ R
    return 0.5 * (E - E.T)


def own_function():
    body = RigidBodyParams()
    controller = ExactCRController(my_error_function, J=body.J, K1=9.0, K2=6.0)
    loop = build_attitude_loop(controller, constant(), vehicle=None, body=body)
    simulator = make_simulator(loop.diagram)
    context = simulator.get_mutable_context()
    loop.set_state(context, rigid_body_state(R=so3.exp([1.2, 0.0, 0.0])))
    simulator.AdvanceTo(8.0)
    R = np.asarray(loop.state_port.Eval(loop.diagram.GetMutableSubsystemContext(
        loop.plant_or_vehicle, context)))[:9].reshape(3, 3)
    return so3.distance(np.eye(3), R)


def main():
    rows = {}
    for law in ("6.19", "exact"):
        rows[law] = by_name(law)
        print(f"law {law:>5}: settled in {rows[law][0]:.2f} s, peak torque {rows[law][1]:.2f} N m")
    final = own_function()
    print(f"exact law with my error function, from 69 deg: Lambda after 8 s = {final:.2e}")
    return rows, final


if __name__ == "__main__":
    main()
