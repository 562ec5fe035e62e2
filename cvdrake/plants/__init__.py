"""Plants: the rigid body on SO(3), its Euler-angle chart, and the kinematic car."""

from cvdrake.plants.car import CAR_STATE_SIZE, CarPlant, CarPlant_
from cvdrake.plants.euler_rigid_body import (
    EULER_STATE_SIZE,
    EulerRigidBodyPlant,
    EulerRigidBodyPlant_,
    EulerStateFromRigidBody,
    EulerStateFromRigidBody_,
    euler_state_from_rigid_body,
)
from cvdrake.plants.rigid_body import (
    RIGID_BODY_PARAMETER_NAMES,
    RIGID_BODY_STATE,
    RIGID_BODY_STATE_NAMES,
    RIGID_BODY_STATE_SIZE,
    RigidBodyPlant,
    RigidBodyPlant_,
    rigid_body_parameters,
    rigid_body_state,
    split_rigid_body_state,
)

__all__ = [
    "RIGID_BODY_STATE",
    "RigidBodyPlant",
    "RigidBodyPlant_",
    "EulerRigidBodyPlant",
    "EulerRigidBodyPlant_",
    "EulerStateFromRigidBody",
    "EulerStateFromRigidBody_",
    "CarPlant",
    "CarPlant_",
    "RIGID_BODY_STATE_SIZE",
    "RIGID_BODY_STATE_NAMES",
    "RIGID_BODY_PARAMETER_NAMES",
    "EULER_STATE_SIZE",
    "CAR_STATE_SIZE",
    "rigid_body_parameters",
    "rigid_body_state",
    "split_rigid_body_state",
    "euler_state_from_rigid_body",
]
