"""Vehicles of the class C_V: input maps, allocations (plain functions and systems), and
the registry of vehicles (`vehicle_names()`, `vehicle_spec(name)`, `vehicle_model(name)`,
`register_vehicle(VehicleSpec(...))`)."""

from cvdrake.vehicles import models, registry, systems
from cvdrake.vehicles.models import (
    AllocationResult,
    FailedRotorQuadrotor,
    Quadrotor,
    Satellite,
    Tailsitter,
    Underwater,
    VehicleModel,
    quadrotor_matrix,
    quadrotor_matrix_inverse,
)
from cvdrake.vehicles.registry import (
    DESCRIBED,
    VehicleSpec,
    register_vehicle,
    unregister_vehicle,
    vehicle_model,
    vehicle_names,
    vehicle_spec,
)
from cvdrake.vehicles.systems import (
    AllocatorSystem,
    AllocatorSystem_,
    InputMapSystem,
    InputMapSystem_,
)

__all__ = [*models.__all__, *systems.__all__, *registry.__all__]
