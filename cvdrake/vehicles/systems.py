"""The vehicle models as Drake systems: input map (U_i -> U_RB) and allocator (U_RB -> U_i)."""

import sys

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.params import declare_numbers, numbers_in
from cvdrake.plants.rigid_body import RIGID_BODY_STATE_SIZE
from cvdrake.vehicles.models import VehicleModel

__all__ = ["InputMapSystem", "InputMapSystem_", "AllocatorSystem", "AllocatorSystem_"]


def _check_model(model, who):
    if not isinstance(model, VehicleModel):
        raise ValueError(f"{who}: model must be a VehicleModel, got {type(model).__name__}")


def _model_in(system, context):
    """The system's model on the numbers its Context holds (its own while they are)."""
    params = numbers_in(context, system.numbers_index, system.model.params)
    return system.model if params is system.model.params else system.model.with_params(params)


@TemplateSystem.define("InputMapSystem_", scope=sys.modules[__name__])
def InputMapSystem_(T):
    class Impl(LeafSystem_[T]):
        """M_i of a vehicle: vehicle inputs to rigid-body inputs.

        Input ports: ``vehicle_input`` (model.num_inputs, units of the model's inputs) and,
        for models whose map depends on the speed, ``state`` (18, rigid body state).
        Output port ``thrust_torque`` (4): U_RB = (u_t [N], tau [N m]). Stateless.
        Numeric parameter `numbers_index`: the numbers of the model's parameter set
        (`cvdrake.params.VehicleNumbers`; none for the satellite).
        """

        def _construct(self, model, converter=None):
            LeafSystem_[T].__init__(self, converter)
            _check_model(model, "InputMapSystem")
            self.model = model
            self.numbers_index = declare_numbers(self, T, model.params)
            self.input_port = self.DeclareVectorInputPort("vehicle_input", model.num_inputs)
            self.state_port = (self.DeclareVectorInputPort("state", RIGID_BODY_STATE_SIZE)
                               if model.needs_state else None)
            self.DeclareVectorOutputPort("thrust_torque", 4, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, converter=converter)

        def _calc(self, context, output):
            u = self.input_port.Eval(context)
            x = self.state_port.Eval(context) if self.state_port is not None else None
            output.SetFromVector(np.asarray(_model_in(self, context).map(u, x)))

    return Impl


@TemplateSystem.define("AllocatorSystem_", scope=sys.modules[__name__])
def AllocatorSystem_(T):
    class Impl(LeafSystem_[T]):
        """Allocation of a vehicle: rigid-body inputs to vehicle inputs.

        Input ports: ``thrust_torque_command`` (4) and, where the map needs it, ``state``
        (18). Output port ``vehicle_input`` (model.num_inputs): the exact allocation, held
        inside the actuator limits when ``clip`` (keyword, default True); with
        ``priority=True`` (models that have `mix`, the quadrotor) the attitude-priority mix
        instead. Stateless. Numeric parameter `numbers_index` as `InputMapSystem`'s.
        """

        def _construct(self, model, *, clip=True, priority=False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            _check_model(model, "AllocatorSystem")
            if priority and not model.priority_mixer:
                raise ValueError(f"AllocatorSystem: {model.name} has no priority mix")
            self.model = model
            self.numbers_index = declare_numbers(self, T, model.params)
            self.clip = bool(clip)
            self.priority = bool(priority)
            self.command_port = self.DeclareVectorInputPort("thrust_torque_command", 4)
            self.state_port = (self.DeclareVectorInputPort("state", RIGID_BODY_STATE_SIZE)
                               if model.needs_state else None)
            self.DeclareVectorOutputPort("vehicle_input", model.num_inputs, self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, clip=other.clip, priority=other.priority,
                            converter=converter)

        def _calc(self, context, output):
            u_rb = self.command_port.Eval(context)
            x = self.state_port.Eval(context) if self.state_port is not None else None
            model = _model_in(self, context)
            if self.priority:
                output.SetFromVector(np.asarray(model.mix(u_rb, x)))
                return
            u = model.allocate(u_rb, x)
            output.SetFromVector(np.asarray(model.clip(u) if self.clip else u))

    return Impl


InputMapSystem = InputMapSystem_[None]
AllocatorSystem = AllocatorSystem_[None]
