"""Recipe: add a vehicle. Put this file in `cvdrake/vehicles/` (any module of the package
is imported before the registry's first look-up) or import it before use: the vehicle is
then a choice of every `vehicle` key (`cvdrake run attitude-stabilization --set
vehicle=four-thrusters`) and, registered before the scenarios are first imported, has its
`vehicle-hover-four-thrusters` scenario."""

import numpy as np

from cvdrake.params import RigidBodyParams
from cvdrake.scalar import as_vector
from cvdrake.vehicles import VehicleModel, VehicleSpec, register_vehicle


class FourThrusters(VehicleModel):
    """Four thrusters mixed into thrust and torques by a fixed invertible matrix."""

    name = "four-thrusters"
    params_class = RigidBodyParams
    actuator_chain = ("allocation by the inverse mixing matrix, clipped", "four thrusters")
    reachable = "all of U_RB inside the thruster limits"
    hover_notes = "four mixed thrusters"
    input_names = ("a", "b", "c", "d")
    input_units = ("N", "N", "N", "N")
    M = np.array([[1, 1, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0.1, 0.3]], float)

    def __init__(self, params=None, *, limit=100.0):
        self.params = self.body = params or RigidBodyParams()
        self.lower, self.upper = np.full(4, -limit), np.full(4, limit)

    def map(self, u, x=None):
        """(u_t, tau) [N, N m] of the thruster forces u [N]."""
        return self.M @ as_vector(u, 4, "thruster forces")

    def allocate(self, u_rb, x=None):
        """The thruster forces [N] that give (u_t, tau)."""
        return np.linalg.solve(self.M, as_vector(u_rb, 4, "thrust_torque"))


register_vehicle(VehicleSpec(FourThrusters, options={"limit": 100.0}))
