"""Vehicles of the class C_V: input maps, allocations (plain functions and systems)."""

from cvdrake.vehicles.models import (
    AllocationResult,
    FailedRotorQuadrotor,
    Quadrotor,
    Satellite,
    Tailsitter,
    Underwater,
    VehicleModel,
    quadrotor_matrix,
)
from cvdrake.vehicles.systems import (
    AllocatorSystem,
    AllocatorSystem_,
    InputMapSystem,
    InputMapSystem_,
)

__all__ = [
    "AllocationResult",
    "VehicleModel",
    "Satellite",
    "Quadrotor",
    "FailedRotorQuadrotor",
    "Underwater",
    "Tailsitter",
    "quadrotor_matrix",
    "InputMapSystem",
    "InputMapSystem_",
    "AllocatorSystem",
    "AllocatorSystem_",
]
