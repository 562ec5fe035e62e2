"""The attitude loop: a class-C_R controller closing the loop around a vehicle block.

`build_attitude_loop(...)` wires reference (6.4) -> controller -> torque, with thrust held
constant, into either

* a vehicle block: the controller reads the IMU (`imu_attitude`, `imu_rates`, 1 kHz, with
  the block's noise) and the reference sampled at the same instants, and its torque (with
  a thrust that comes from a port, an outer loop's) is held by a ZeroOrderHold at the
  control rate (a digital inner loop: one sample of delay), or
* the bare `RigidBodyPlant` in continuous time (`vehicle=None`): the controller reads the
  true state; this is the loop the exactness and Lyapunov tests use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, ZeroOrderHold

from cvdrake.attitude_filters import FILTER_KINDS, make_attitude_filter
from cvdrake.controllers.laws import attitude_law, law_spec
from cvdrake.controllers.position import ThrustProjection
from cvdrake.params import RigidBodyParams
from cvdrake.plants import RigidBodyPlant
from cvdrake.references import AttitudeReference, ReferenceSpec
from cvdrake.sensors import IMU_PERIOD, NoiseProfile
from cvdrake.signals import Concatenate, ConstantSignal
from cvdrake.diagrams.config import as_matrix
from cvdrake.diagrams.glossary import LAW_TABLES
from cvdrake.diagrams.sensors import selector
from cvdrake.diagrams.vehicles import make_vehicle

__all__ = ["attitude_controller", "law_parameters", "law_table", "law_follows_choice",
           "LAW_TABLE_KEYS",
           "AttitudeLoop", "add_attitude_loop",
           "build_attitude_loop", "ESTIMATORS", "estimator_from_config", "noise_table",
           "FILTER_TABLE", "ESTIMATOR_RANGES", "ESTIMATE_COLUMNS", "estimate_ports",
           "add_estimate_logs"]


LAW_TABLE_KEYS = ("law", "rate_hz")
"""The keys of an attitude config table that are not the law's parameters."""


def law_parameters(table: dict, where: str = "attitude") -> dict:
    """The parameters of the law an attitude config table names (`law`, its parameters by
    name, and `rate_hz` where the loop is sampled): the matrix ones (`Key.matrix`) as n x n
    arrays (`as_matrix`, errors naming `where`.key). A name the law does not take is
    `attitude_law`'s to refuse."""
    out = {key: value for key, value in table.items() if key not in LAW_TABLE_KEYS}
    for key, entry in law_spec(table["law"]).parameters.items():
        if entry.matrix and key in out:
            out[key] = as_matrix(out[key], entry.matrix, f"{where}.{key}")
    return out


def law_table(table: dict, law: str) -> dict:
    """The attitude config table `table` made for the registered law `law`: its `rate_hz`
    where it has one, and each parameter `law` takes, from `table` where it has it (the
    gains a scenario chose), else the law's default."""
    spec = law_spec(law)
    out = {"law": law}
    for key, entry in spec.parameters.items():
        out[key] = table[key] if key in table else entry.default
    if "rate_hz" in table:
        out["rate_hz"] = table["rate_hz"]
    return out


def law_follows_choice(defaults: dict, config: dict) -> dict:
    """Scenario `dependent_defaults`: every law table of the defaults (`attitude`,
    `baseline`: `cvdrake.diagrams.glossary.LAW_TABLES`) made for the law `config` chooses
    (`law_table`), so that `--set attitude.law=fro` brings the F_R,Omega law's parameters
    and the recorded config says so."""
    for name in LAW_TABLES:
        if isinstance(defaults.get(name), dict) and "law" in defaults[name]:
            defaults[name] = law_table(defaults[name], config[name]["law"])
    return defaults


def attitude_controller(table: dict, J, where: str = "attitude"):
    """The controller system of an attitude config table (`law_parameters`), e.g.
    {"law": "6.19", "K1": 100.0, "K2": 20.0}, for the inertia `J` (3x3, diagonal or a
    RigidBodyParams)."""
    return attitude_law(table["law"], J=J, **law_parameters(table, where))


@dataclass
class AttitudeLoop:
    """The parts of an attitude loop: controller, reference (None when fed by a port or on
    the fast engine), plant or vehicle block (the fast engine's `SampledInnerLoop`), the
    true state and applied torque ports, the attitude filter between the IMU and the
    controller (None: the raw IMU), the reference, V and estimate ports, the engine that
    runs and why not the one asked for (`diagram` is set once built)."""

    controller: object
    reference: object
    plant_or_vehicle: object
    state_port: object
    torque_port: object
    diagram: object = None
    estimator: object = None
    reference_port: object = None  # the attitude reference (15) the law follows
    lyapunov_port: object = None  # the law's V (1)
    engine: str = "reference"
    engine_note: str | None = None

    def estimate_channels(self, builder) -> dict | None:
        """The ESTIMATE_COLUMNS channels' ports of a loop closed on an attitude filter (None
        without one): the fast kernel's own, or on the reference engine built into
        `builder` from the filter and the vehicle block (`estimate_ports`, once)."""
        if self.estimator is None:
            return None
        if self.plant_or_vehicle.HasOutputPort("estimate"):
            return {n: self.plant_or_vehicle.GetOutputPort(n) for n in ESTIMATE_COLUMNS}
        return estimate_ports(builder, self.estimator, self.plant_or_vehicle)

    def set_state(self, root_context, x0):
        """Set the rigid-body state (18) of the loop."""
        if isinstance(self.plant_or_vehicle, RigidBodyPlant):
            self.plant_or_vehicle.GetMyMutableContextFromRoot(root_context).SetContinuousState(
                np.asarray(x0, dtype=float))
        else:
            self.plant_or_vehicle.set_state(root_context, x0)


ESTIMATORS = ("none",) + FILTER_KINDS + ("truth",)
"""The values of a scenario's `estimator` key: the raw IMU, an attitude filter, or the true
attitude and rates at the IMU's instants (the loop as if its sensors were perfect)."""


def estimator_from_config(config: dict, noise: NoiseProfile):
    """The attitude filter a scenario's `estimator` key asks for (None for "none"), tuned to
    the IMU's noise under `noise` and its gyro-bias walk; the complementary filter takes
    its gains from the `filter` table (`k_P` [1/s], `k_I` [1/s^2])."""
    kind = config.get("estimator", "none")
    if kind in ("none", "truth"):
        return None if kind == "none" else "truth"
    rates, angles = noise.noise("imu_rates"), noise.noise("imu_euler")
    gains = dict(config.get("filter", {})) if kind == "complementary" else {}
    return make_attitude_filter(kind, gyro_sigma=rates.sigma if rates else 1e-4,
                                attitude_sigma=angles.sigma if angles else 1e-5,
                                bias_walk=noise.gyro_bias_walk, period=IMU_PERIOD, **gains)


def noise_table(profile: str = "table-4.1") -> dict:
    """A fresh `noise` table of the attitude and cascade scenarios
    (`NoiseProfile.from_table`): the profile, its scale, no gyro bias."""
    return {"profile": profile, "scale": 1.0, "gyro_bias": [0.0, 0.0, 0.0],
            "gyro_bias_walk": 0.0}
FILTER_TABLE = {"k_P": 100.0, "k_I": 30.0}
"""The `filter` table: the complementary filter's gains."""
ESTIMATOR_RANGES = {"noise.gyro_bias": (-1.0, 1.0), "noise.gyro_bias_walk": (0.0, 1.0),
                    "filter.k_P": (0.0, 2000.0), "filter.k_I": (0.0, 4e6)}


ESTIMATE_COLUMNS = {"estimate": [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]
                    + ["b1", "b2", "b3"],
                    "imu_attitude": [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)],
                    "imu_truth": [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]}
"""The channels of a loop closed on an attitude filter: ``estimate`` (the filter's R_hat
(9) and b_hat (3)), ``imu_attitude`` (9, the raw measurement it filters) and
``imu_truth`` (9: the true attitude at the IMU's sampling instants, held like the IMU, so
that the three belong to one instant; the logged state is the one of the log's instant,
up to an IMU period later)."""


def estimate_ports(builder, estimator, vehicle) -> dict:
    """The ESTIMATE_COLUMNS channels' ports of a reference-engine loop with the attitude
    filter `estimator` on the vehicle block `vehicle`."""
    truth = builder.AddNamedSystem("imu_truth", ZeroOrderHold(IMU_PERIOD, 18))
    builder.Connect(vehicle.GetOutputPort("state"), truth.get_input_port())
    truth_R = builder.AddNamedSystem("imu_truth_attitude", MatrixGain(selector(range(9))))
    builder.Connect(truth.get_output_port(), truth_R.get_input_port())
    both = builder.AddNamedSystem("estimate", Concatenate([9, 3]))
    builder.Connect(estimator.GetOutputPort("attitude"), both.get_input_port(0))
    builder.Connect(estimator.GetOutputPort("bias"), both.get_input_port(1))
    return {"estimate": both.get_output_port(0),
            "imu_attitude": vehicle.GetOutputPort("imu_attitude"),
            "imu_truth": truth_R.get_output_port()}


def add_estimate_logs(builder, logs, ports: dict, period):
    """Log the ESTIMATE_COLUMNS channels `ports` (name -> output port: `estimate_ports`, or
    the fast engine's inner loop's ports of those names) every `period` s."""
    for name, columns in ESTIMATE_COLUMNS.items():
        logs.add(builder, name, ports[name], columns, period)


def build_attitude_loop(controller, reference: ReferenceSpec, **kwargs) -> AttitudeLoop:
    """`add_attitude_loop` into a new Diagram; the loop's `diagram` is that Diagram."""
    builder = DiagramBuilder()
    loop = add_attitude_loop(builder, controller, reference, **kwargs)
    loop.diagram = builder.Build()
    loop.diagram.set_name("attitude loop")
    return loop


def add_attitude_loop(builder, controller, reference, *, vehicle="satellite",
                      body: RigidBodyParams | None = None, noise: NoiseProfile | None = None,
                      control_period: float = IMU_PERIOD, thrust=0.0,
                      compiled: bool = True, command_in=None, estimator=None,
                      engine: str = "reference", log_period=None,
                      thrust_projection: bool = False) -> AttitudeLoop:
    """The loop of `_add_reference_loop` (same arguments) on the `engine` asked for:
    "reference", or "fast": one `cvdrake.diagrams.fast.SampledInnerLoop` kernel for a
    vehicle block with its own attitude reference (a ReferenceSpec), a thrust in newtons
    and the vehicle's own command input, its outputs logged every `log_period` s (a
    multiple of its samples, where they are exact; None: not checked); where the fast
    engine cannot run the loop, the reference engine with the loop's `engine_note` saying
    why (`on_engine`)."""
    from cvdrake.diagrams.fast import (
        FastEngineUnavailable,
        add_fast_inner_loop,
        check_log_period,
        on_engine,
    )

    def fast():
        if log_period is not None:
            check_log_period(log_period)
        if vehicle is None:
            raise FastEngineUnavailable("the fast engine runs a vehicle block's sampled "
                                        "loop, not the bare rigid body in continuous time")
        if not (isinstance(reference, ReferenceSpec) and isinstance(thrust, (int, float))
                and command_in is None):
            raise FastEngineUnavailable("the fast engine runs a loop with its own attitude "
                                        "reference, a constant thrust and the vehicle's own "
                                        "command input")
        block = make_vehicle(vehicle, noise=noise, compiled=compiled) \
            if isinstance(vehicle, str) else vehicle
        loop, _ = add_fast_inner_loop(builder, block, controller, block.noise,
                                      reference=reference, thrust=float(thrust),
                                      period=control_period, estimator=estimator)
        return AttitudeLoop(controller, None, loop, loop.GetOutputPort("state"),
                            loop.GetOutputPort("torque"),
                            estimator=None if isinstance(estimator, str) else estimator,
                            reference_port=loop.GetOutputPort("reference"),
                            lyapunov_port=loop.GetOutputPort("lyapunov"))

    def reference_engine():
        return _add_reference_loop(builder, controller, reference, vehicle=vehicle, body=body,
                                   noise=noise, control_period=control_period,
                                   thrust=thrust, compiled=compiled, command_in=command_in,
                                   estimator=estimator, thrust_projection=thrust_projection)

    loop, chosen, note = on_engine(engine, fast, reference_engine)
    loop.engine, loop.engine_note = chosen, note
    return loop


def _add_reference_loop(builder, controller, reference, *, vehicle="satellite",
                        body: RigidBodyParams | None = None,
                        noise: NoiseProfile | None = None,
                        control_period: float = IMU_PERIOD, thrust=0.0,
                        compiled: bool = True, command_in=None,
                        estimator=None, thrust_projection: bool = False) -> AttitudeLoop:
    """Close the loop of `controller` around `vehicle` (a name of `cvdrake.diagrams.vehicles`, a
    VehicleDiagram, or None for the bare rigid body `body` in continuous time), inside
    `builder`. `reference`: a ReferenceSpec, or an output port giving the 15-vector
    (an outer loop's ``attitude_reference``); `thrust`: newtons, or an output port (1).
    `command_in`: the input port (4) the command (u_t, tau) goes to (default the
    vehicle's ``thrust_torque``; e.g. a supervisor's that may hand over to another law).
    `estimator`: an attitude filter (`cvdrake.attitude_filters`: inputs ``imu_rates``,
    ``imu_attitude``, outputs ``attitude``, ``rates``) the controller reads instead of the
    raw IMU, or "truth": the true R and Omega sampled at the IMU's instants (a vehicle block
    only). `thrust_projection`: the thrust port's u_t projected on the body's thrust axis
    as the law reads it (`cvdrake.controllers.position.ThrustProjection`; a thrust port and
    a vehicle block only)."""
    if controller.STATE_SIZE and vehicle is not None and not np.isclose(
            controller.period, control_period, rtol=1e-12, atol=0):
        raise ValueError(f"add_attitude_loop: the law's state is updated every "
                         f"{controller.period:g} s, the loop samples every {control_period:g} s")
    controller = builder.AddNamedSystem("attitude_controller", controller)
    if isinstance(reference, ReferenceSpec):
        ref = builder.AddNamedSystem("reference", AttitudeReference(reference))
        ref_port = ref.get_output_port(0)
    else:
        ref, ref_port = None, reference
    if thrust_projection and (vehicle is None or isinstance(thrust, (int, float))):
        raise ValueError("add_attitude_loop: the thrust projection needs a vehicle block and "
                         "an outer loop's thrust port")
    if vehicle is None:
        if estimator is not None:
            raise ValueError("add_attitude_loop: an attitude filter needs a vehicle block's "
                             "IMU (vehicle=None closes the loop on the true state)")
        builder.Connect(ref_port, controller.GetInputPort("reference"))
        plant = builder.AddNamedSystem("rigid_body", RigidBodyPlant(body or RigidBodyParams()))
        state = plant.get_output_port()
        for name, rows in (("R", range(9)), ("Omega", range(9, 12))):
            sel = builder.AddNamedSystem(f"{name}_true", MatrixGain(selector(rows)))
            builder.Connect(state, sel.get_input_port())
            builder.Connect(sel.get_output_port(), controller.GetInputPort(name))
        torque = controller.GetOutputPort("torque")
        default_in = plant.get_input_port()
        loop_plant = plant
    else:
        if isinstance(vehicle, str):
            vehicle = make_vehicle(vehicle, noise=noise, compiled=compiled)
        builder.AddNamedSystem("vehicle", vehicle)
        # the reference is sampled with the IMU, so measurement and reference belong to the
        # same instant (no artificial one-sample skew between them)
        ref_hold = builder.AddNamedSystem("reference_sample",
                                          ZeroOrderHold(IMU_PERIOD, ref_port.size()))
        builder.Connect(ref_port, ref_hold.get_input_port())
        builder.Connect(ref_hold.get_output_port(), controller.GetInputPort("reference"))
        attitude, rates = vehicle.GetOutputPort("imu_attitude"), vehicle.GetOutputPort("imu_rates")
        if isinstance(estimator, str) and estimator == "truth":
            truth = builder.AddNamedSystem("true_imu", ZeroOrderHold(IMU_PERIOD, 18))
            builder.Connect(vehicle.GetOutputPort("state"), truth.get_input_port())
            picks = {}
            for name, rows in (("R", range(9)), ("Omega", range(9, 12))):
                picks[name] = builder.AddNamedSystem(f"true_imu_{name}",
                                                     MatrixGain(selector(rows)))
                builder.Connect(truth.get_output_port(), picks[name].get_input_port())
            attitude, rates = picks["R"].get_output_port(), picks["Omega"].get_output_port()
            estimator = None
        elif estimator is not None:
            estimator = builder.AddNamedSystem("attitude_filter", estimator)
            builder.Connect(attitude, estimator.GetInputPort("imu_attitude"))
            builder.Connect(rates, estimator.GetInputPort("imu_rates"))
            attitude, rates = estimator.GetOutputPort("attitude"), estimator.GetOutputPort("rates")
        builder.Connect(attitude, controller.GetInputPort("R"))
        builder.Connect(rates, controller.GetInputPort("Omega"))
        hold = builder.AddNamedSystem("torque_hold", ZeroOrderHold(control_period, 3))
        builder.Connect(controller.GetOutputPort("torque"), hold.get_input_port())
        torque = hold.get_output_port()
        if thrust_projection:  # on the attitude and reference the law reads
            projection = builder.AddNamedSystem("thrust_projection", ThrustProjection())
            builder.Connect(thrust, projection.GetInputPort("thrust"))
            builder.Connect(attitude, projection.GetInputPort("R"))
            builder.Connect(ref_hold.get_output_port(), projection.GetInputPort("reference"))
            thrust = projection.GetOutputPort("thrust")
        if not isinstance(thrust, (int, float)):
            # the inner loop applies (u_t, tau) together at its own rate
            thrust_hold = builder.AddNamedSystem("thrust_hold",
                                                 ZeroOrderHold(control_period, 1))
            builder.Connect(thrust, thrust_hold.get_input_port())
            thrust = thrust_hold.get_output_port()
        default_in = vehicle.GetInputPort("thrust_torque")
        state = vehicle.GetOutputPort("state")
        loop_plant = vehicle
    if isinstance(thrust, (int, float)):
        thrust = builder.AddNamedSystem(
            "thrust", ConstantSignal([float(thrust)])).get_output_port()
    mux = builder.AddNamedSystem("thrust_torque", Concatenate([1, 3]))
    builder.Connect(thrust, mux.get_input_port(0))
    builder.Connect(torque, mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), command_in if command_in is not None
                    else default_in)
    return AttitudeLoop(controller, ref, loop_plant, state, torque, estimator=estimator,
                        reference_port=ref_port,
                        lyapunov_port=controller.GetOutputPort("lyapunov"))
