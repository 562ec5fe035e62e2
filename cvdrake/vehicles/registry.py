"""The registry of vehicles: one `VehicleSpec` per vehicle name.

A vehicle is defined by its model class (a `VehicleModel` subclass that carries its name,
parameter class, actuator chain, reachable set and hover notes) and registered next to it:

    register_vehicle(VehicleSpec(MyVehicle))                     # name = MyVehicle.name
    register_vehicle(VehicleSpec(FailedRotorQuadrotor, options={"failed": 2}))

`vehicle_names()` lists them (in registration order), `vehicle_spec(name)` gives one,
`vehicle_model(name, params=None, **options)` builds its model, `unregister_vehicle(name)`
removes one. Every module of the `cvdrake.vehicles` package is imported before the first
look-up, so a vehicle defined and registered in a new module of the package needs no other
edit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

from cvdrake.registry import Registry

__all__ = ["VehicleSpec", "register_vehicle", "unregister_vehicle", "vehicle_names",
           "vehicle_spec", "vehicle_model", "DESCRIBED"]

DESCRIBED = ("name", "params_class", "actuator_chain", "reachable", "hover_notes")
"""What a vehicle model describes of itself and its spec reads through (`VehicleSpec`)."""


@dataclass(frozen=True)
class VehicleSpec:
    """A registered vehicle: its model class and the default options of its constructor
    (`model(params, **options)`). The descriptive fields are the model class's own."""

    model: type
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        from cvdrake.vehicles.models import VehicleModel

        if not (isinstance(self.model, type) and issubclass(self.model, VehicleModel)):
            raise ValueError(f"VehicleSpec: model must be a VehicleModel subclass, got "
                             f"{self.model!r}")
        for attr in DESCRIBED:
            if not getattr(self.model, attr, None):
                raise ValueError(f"VehicleSpec: {self.model.__name__} lacks '{attr}'")
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))

    def __getattr__(self, attr):
        """The model's description (`DESCRIBED`: name, parameter class, actuator chain,
        what it reaches, its hover notes) read through the spec."""
        if attr in DESCRIBED:
            return getattr(self.model, attr)
        raise AttributeError(f"VehicleSpec has no attribute {attr!r}")

    def build(self, params=None, **options):
        """The model with `params` (default: the parameter class's defaults) and `options`
        over the spec's defaults; ValueError naming a wrong parameter set or option."""
        if params is None:
            params = self.params_class()
        elif not isinstance(params, self.params_class):
            raise ValueError(f"vehicle {self.name!r} takes {self.params_class.__name__}, got "
                             f"{type(params).__name__}")
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            known = ", ".join(sorted(self.options)) or "none"
            raise ValueError(f"vehicle {self.name!r} has no option {', '.join(unknown)} "
                             f"(its options: {known})")
        return self.model(params, **{**self.options, **options})


_VEHICLES = Registry("vehicle", VehicleSpec, "cvdrake.vehicles")
register_vehicle, unregister_vehicle = _VEHICLES.register, _VEHICLES.unregister
vehicle_names, vehicle_spec = _VEHICLES.names, _VEHICLES.get
"""`register_vehicle(VehicleSpec)`, `unregister_vehicle(name)`, `vehicle_names()`
(registration order), `vehicle_spec(name)` (ValueError listing the known ones):
`cvdrake.registry.Registry`'s methods for the vehicles."""


def vehicle_model(name: str, params=None, **options):
    """The model of vehicle `name` with `params` and `options` (see `VehicleSpec.build`)."""
    return vehicle_spec(name).build(params, **options)
