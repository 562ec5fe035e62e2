"""The inner-outer loop of chapter 7: position outer loop at 100 Hz over a class-C_R inner
loop at 1 kHz, around a vehicle block.

    trajectory -> outer loop (ips_position, ips_velocity; 100 Hz) -> thrust, attitude
    reference -> inner loop (imu_attitude, imu_rates; 1 kHz) -> torque -> vehicle

`add_cascade` wires the loop into a builder; `build_cascade(config)` builds the whole
logged Diagram of a cascade scenario from its config (the tables below), for the scenarios
and for the analyses alike:

* `trajectory`: `kind` (one of `cvdrake.references.TRAJECTORY_KINDS` but "function", or
  "sinusoid"), `center` [m] (the centre of a circle or figure eight, the start of a line or
  sinusoid, the hover point), `radius` [m] (circle), `size` [m] (figure eight, 2 by
  default), `direction` (line), `amplitude` [m], `wavenumber` [1/m] (sinusoid), `speed`
  [m/s], `phase` [rad], `ramp_time`, `hold_time` [s] (see `cvdrake.references`);
* `attitude`: the inner law: `law` (a registered name) and its parameters (the class-C_R
  laws' `K1`, `K2`: number, diagonal or 3 x 3; the exact law's `error_function`; the
  F_R,Omega law's `function`, `K`, `a`), following the law chosen (`INNER_LAW` by default);
* `position`: the outer loop: `type` ("tracking": (7.5) on the trajectory; "pathfollow":
  §7.2 on the trajectory's path, a circle, line or sinusoid, at its speed from t = 0),
  `k_x`, `k_v` (tracking; number, diagonal or 3 x 3), `k_i` [1/s^3] and `integral_limit`
  [m/s^2] (tracking: integral action with anti-windup, off at `k_i = 0`, the default;
  `cvdrake.controllers.position`), `omega_terms`, `heading_mode`, `thrust_projection`
  (u_t projected on the body's thrust axis, Lee et al.'s thrust; off by default);
* `body`: `m` [kg], `J` [kg m^2], `g`, `k_t`, `k_r`: the body (its defaults are the
  chosen vehicle's own body); `model_error`: `mass_scale`, `inertia_scale` (3): factors on
  the mass and the inertia's axes of the side `applies_to` names ("plant" by default: the
  body flown, the controllers keeping `body`; "controller": the controllers' model;
  `cvdrake.diagrams.vehicles.model_error_bodies`, the model error of §4.5; 1 = none);
* `vehicle_params.<name>.<field>`: the own parameters of each vehicle (its parameter
  class's fields, e.g. the quadrotor's arm `l`, drag ratio `d`, pwm map, `pwm_cap` and
  `motor_time_constant`; validated by that class), of which `vehicle`'s are flown; numbers
  of the fast engine's kernel, so another value compiles nothing;
* `engine` ("fast" | "reference", `cvdrake.diagrams.fast`), `vehicle`, `plant`
  ("compiled" | "python", the reference engine's vehicle core), `mixer`, `noise.profile`,
  `noise.scale`,
  `initial.position` [m], `initial.rotvec` [rad] (about the start heading),
  `initial.omega` [rad/s] (body rates), `log_period`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cvdrake.controllers.position import (
    INTEGRAL_LIMIT,
    PathFollowingController,
    PositionTrackingController,
)
from cvdrake.paths import Path
from cvdrake.plants import RIGID_BODY_STATE, RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.references import (
    PositionTrajectory,
    TrajectorySpec,
    circle,
    figure_eight,
    hover_at,
    initial_heading,
    line,
)
from cvdrake.sensors import NoiseProfile
from cvdrake.so3 import exp
from cvdrake.diagrams.attitude import (
    ESTIMATE_COLUMNS,
    FILTER_TABLE,
    add_attitude_loop,
    add_estimate_logs,
    attitude_controller,
    estimate_ports,
    estimator_from_config,
    noise_table,
)
from cvdrake.diagrams.fast import (
    FastEngineUnavailable,
    FastOuterLoop,
    add_fast_inner_loop,
    check_log_period,
    on_engine,
)
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import (
    body_table,
    config_vehicle_params,
    make_vehicle,
    model_error_bodies,
    model_error_table,
    own_body,
    own_params_tables,
)

__all__ = ["Cascade", "CascadeBuild", "add_cascade", "add_fast_cascade", "build_cascade",
           "cascade_defaults", "cascade_start", "INNER_LAW",
           "trajectory_table", "trajectory_from_table", "path_from_trajectory",
           "TRAJECTORY_TABLE_KINDS", "TRAJECTORY_KEYS", "tracking_options"]

TRAJECTORY_TABLE_KINDS = ("hover", "circle", "line", "figure-eight", "sinusoid")
# the keys of the `trajectory` table each kind reads (besides `kind`)
TRAJECTORY_KEYS = {
    "hover": ("center",),
    "circle": ("center", "radius", "speed", "phase", "ramp_time", "hold_time"),
    "line": ("center", "direction", "speed", "ramp_time", "hold_time"),
    "figure-eight": ("center", "size", "speed", "phase", "ramp_time", "hold_time"),
    "sinusoid": ("center", "amplitude", "wavenumber", "speed"),
}
_REF = [f"Rd{i}{j}" for i in range(1, 4) for j in range(1, 4)] + ["Wd1", "Wd2", "Wd3",
                                                                  "dWd1", "dWd2", "dWd3"]
_TRAJ = [f"{q}{a}" for q in ("p", "v", "a", "j", "s") for a in "xyz"]


@dataclass
class Cascade:
    """The parts of a cascade: vehicle block, outer and inner controllers, trajectory source
    (None for path following), and on the fast engine a note on what does not run fast."""

    vehicle: object
    outer: object
    inner: object
    trajectory: object
    state_port: object
    torque_port: object
    engine_note: str | None = None
    estimator: object = None

    def set_state(self, root_context, x0):
        """Set the vehicle's rigid-body state (18), motors at hover, and the outer loop's
        held command to the one for that state (so the inner loop's first sample of the
        attitude reference is the true R_d at t = 0, not the identity)."""
        self.vehicle.set_state(root_context, x0)
        if self.outer is self.vehicle:  # the fast engine's fused loop starts from x0 itself
            return
        x0 = np.asarray(x0, float)
        self.outer.set_initial_command(self.outer.GetMyMutableContextFromRoot(root_context),
                                       x0[RIGID_BODY_STATE["chi"]], x0[RIGID_BODY_STATE["v"]])


INNER_LAW = {"law": "6.19", "K1": 100.0, "K2": 20.0}
"""The cascade's inner law by default: (6.19) with K1 = 100, K2 = 20, a loop ten times
faster than chapter 6's (K1 = 9, K2 = 6) so that it follows the outer loop's attitudes
(§7.1)."""


_TRACKING_KEYS = ("k_x", "k_v", "k_i", "integral_limit", "omega_terms", "heading_mode")


def tracking_options(position: dict, heading) -> dict:
    """`PositionTrackingController`'s keyword arguments (`add_cascade`'s `tracking`) from a
    `position` config table: its gains, integral action, rate terms and heading mode where
    the table has them (the controller's defaults for the others), and the heading vector
    `heading` (v_d)."""
    return {"heading": heading, **{k: position[k] for k in _TRACKING_KEYS if k in position}}


def _tracking_loop(reference, model, tracking: dict):
    """The outer loop for `reference`: the tracking loop (7.5) of a TrajectorySpec with the
    keyword arguments `tracking`, or the PathFollowingController itself (which takes none)."""
    if isinstance(reference, TrajectorySpec):
        return PositionTrackingController(model, **tracking)
    if isinstance(reference, PathFollowingController):
        if tracking:
            raise ValueError("add_cascade: a path-following outer loop comes configured; "
                             f"got tracking arguments {sorted(tracking)}")
        return reference
    raise ValueError("add_cascade: reference must be a TrajectorySpec or a "
                     f"PathFollowingController, got {type(reference).__name__}")


def add_cascade(builder, reference, *, vehicle="quadrotor",
                noise: NoiseProfile | None = None, attitude=None, compiled=True,
                command_in=None, model=None, estimator=None, between=None,
                thrust_projection=False, **tracking) -> Cascade:
    """Add the cascade around `vehicle` (a name or a VehicleDiagram). `reference`: a
    TrajectorySpec (the tracking outer loop (7.5), `PositionTrackingController` with the
    keyword arguments `tracking`: `k_x`, `k_v`, `k_i`, `integral_limit`, `heading`,
    `heading_mode`, `omega_terms`), or a PathFollowingController (the path-following
    outer loop of §7.2, already configured). The inner loop: the attitude law of the
    config table `attitude` (`law` and its parameters,
    `cvdrake.diagrams.attitude.attitude_controller`; default `INNER_LAW`). `command_in`:
    where the command (u_t, tau) goes
    (`add_attitude_loop`; default the vehicle). `model`: the RigidBodyParams the
    controllers assume (default the vehicle's body). `estimator`: an attitude filter for the
    inner loop (`add_attitude_loop`). `between`: a function (builder, outer loop) ->
    (thrust port, attitude_reference port) that places systems between the outer loop
    and the inner loop (where an analysis breaks the loop, `cvdrake.analysis.margins`).
    `thrust_projection`: the inner loop applies u_t projected on the body's thrust axis,
    `u_t (R_d e3 . R e3)` (Lee et al.'s thrust, `ThrustProjection`), instead of u_t."""
    if isinstance(vehicle, str):
        vehicle = make_vehicle(vehicle, noise=noise, compiled=compiled)
    model = vehicle.body if model is None else model
    controller = _tracking_loop(reference, model, tracking)
    if controller is reference:
        traj = None
        outer = builder.AddNamedSystem("path_controller", reference)
    else:
        traj = builder.AddNamedSystem("trajectory", PositionTrajectory(reference))
        outer = builder.AddNamedSystem("position_controller", controller)
        builder.Connect(traj.get_output_port(0), outer.GetInputPort("trajectory"))
    inner = attitude_controller(attitude or INNER_LAW, model)
    thrust, attitude_reference = outer.GetOutputPort("thrust"), \
        outer.GetOutputPort("attitude_reference")
    if between is not None:
        thrust, attitude_reference = between(builder, outer)
    loop = add_attitude_loop(builder, inner, attitude_reference, vehicle=vehicle,
                             thrust=thrust, command_in=command_in, estimator=estimator,
                             thrust_projection=thrust_projection)
    builder.Connect(vehicle.GetOutputPort("ips_position"), outer.GetInputPort("position"))
    builder.Connect(vehicle.GetOutputPort("ips_velocity"), outer.GetInputPort("velocity"))
    return Cascade(vehicle, outer, loop.controller, traj, loop.state_port, loop.torque_port,
                   estimator=loop.estimator)


def add_fast_cascade(builder, reference, vehicle, noise, *, attitude=None, model=None,
                     estimator=None, thrust_projection=False, **tracking) -> Cascade:
    """`add_cascade` on the fast engine: `cvdrake.diagrams.fast.SampledInnerLoop` for the
    VehicleDiagram `vehicle` (not added itself) with the noise profile `noise`; the outer
    loop fused into it, else compiled on its own
    (`FastOuterLoop`), else the reference's Python outer loop, the Cascade's `engine_note`
    saying why. The Cascade's `vehicle` is the inner loop. FastEngineUnavailable (with
    nothing added to `builder`) where the fast engine cannot run the inner loop. `model`,
    `estimator`, `thrust_projection`, `tracking`: as for `add_cascade` (the inner loop's
    ports ``estimate``,
    ``imu_attitude``, ``imu_truth`` with a filter)."""
    model = vehicle.body if model is None else model
    inner = attitude_controller(attitude or INNER_LAW, model)
    notes = []
    controller = _tracking_loop(reference, model, tracking)
    if controller is not reference:
        trajectory = PositionTrajectory(reference)
        try:  # the outer loop inside the inner loop's kernel
            loop, _ = add_fast_inner_loop(builder, vehicle, inner, noise, outer=controller,
                                          trajectory=trajectory, estimator=estimator,
                                          thrust_projection=thrust_projection)
            return Cascade(loop, loop, inner, loop, loop.GetOutputPort("state"),
                           loop.GetOutputPort("torque"))
        except FastEngineUnavailable as err:
            notes.append(f"outer loop not fused: {err}")
        try:
            outer = builder.AddNamedSystem("position_controller",
                                           FastOuterLoop(controller, trajectory))
            traj = outer  # its output "trajectory"
        except FastEngineUnavailable as err:
            notes.append(f"outer loop in Python: {err}")
            traj = builder.AddNamedSystem("trajectory", trajectory)
            outer = builder.AddNamedSystem("position_controller", controller)
            builder.Connect(traj.get_output_port(0), outer.GetInputPort("trajectory"))
    else:
        traj = None
        try:  # the outer loop inside the inner loop's kernel
            loop, _ = add_fast_inner_loop(builder, vehicle, inner, noise, outer=reference,
                                          estimator=estimator,
                                          thrust_projection=thrust_projection)
            return Cascade(loop, loop, inner, None, loop.GetOutputPort("state"),
                           loop.GetOutputPort("torque"))
        except FastEngineUnavailable as err:
            notes.append(f"outer loop not fused: {err}")
        try:
            outer = builder.AddNamedSystem("path_controller", FastOuterLoop(reference))
        except FastEngineUnavailable as err:
            notes.append(f"outer loop in Python: {err}")
            outer = builder.AddNamedSystem("path_controller", reference)
    loop, ips = add_fast_inner_loop(builder, vehicle, inner, noise,
                                    command=outer.GetOutputPort("command"), estimator=estimator,
                                    thrust_projection=thrust_projection)
    builder.Connect(ips["ips_position"], outer.GetInputPort("position"))
    builder.Connect(ips["ips_velocity"], outer.GetInputPort("velocity"))
    return Cascade(loop, outer, inner, traj, loop.GetOutputPort("state"),
                   loop.GetOutputPort("torque"), "; ".join(notes) or None)


def trajectory_from_table(table: dict):
    """The reference of a `trajectory` config table (module doc): a TrajectorySpec, or for
    kind "sinusoid" the Path (z at center[2]) with its speed. ValueError for an unknown kind
    (naming the known ones) or bad numbers."""
    kind = table["kind"]
    c = table["center"]
    if kind == "hover":
        return hover_at(c)
    if kind == "circle":
        return circle(table["radius"], table["speed"], center=c, phase=table["phase"],
                      ramp_time=table["ramp_time"], hold_time=table["hold_time"])
    if kind == "line":
        return line(c, table["direction"], table["speed"], ramp_time=table["ramp_time"],
                    hold_time=table["hold_time"])
    if kind == "figure-eight":
        return figure_eight(table["size"], table["speed"], center=c, phase=table["phase"],
                            ramp_time=table["ramp_time"], hold_time=table["hold_time"])
    if kind == "sinusoid":
        if not (np.isfinite(table["speed"]) and table["speed"] >= 0):
            raise ValueError(f"sinusoid trajectory: speed must be >= 0, got {table['speed']}")
        return (Path.sinusoid(table["amplitude"], table["wavenumber"], center=c[:2]),
                float(c[2]), float(table["speed"]))
    raise ValueError(f"unknown trajectory kind {kind!r}; known kinds: "
                     f"{', '.join(TRAJECTORY_TABLE_KINDS)}")


def path_from_trajectory(reference):
    """(Path, height z [m], speed [m/s]) of a reference for the path-following loop: the
    circle or the horizontal line of a TrajectorySpec, or a sinusoid's path as given.
    ValueError for references that have no such path."""
    if isinstance(reference, tuple):
        return reference
    spec = reference
    if spec.kind == "circle":
        return Path.circle(spec.radius, spec.center[:2]), float(spec.center[2]), spec.speed
    if spec.kind == "line" and abs(spec.direction[2]) < 1e-12:
        return (Path.line(spec.center[:2], spec.direction[:2]), float(spec.center[2]),
                spec.speed)
    raise ValueError(f"the path-following outer loop follows a circle, a horizontal line or "
                     f"a sinusoid; a {spec.kind} trajectory has no such path")


@dataclass
class CascadeBuild:
    """What `build_cascade` returns: the built `diagram`, its `cascade` parts, the `logs`,
    `initialize(root_context)` (the vehicle's start), the `reference` (TrajectorySpec for
    tracking), the followed `path` (Path, for path following, else None), the start state
    `x0` (18), the trajectory's length scale `size` [m] (for divergence bounds), the
    `engine` that runs it and, when that is not the one asked for, the reason, the
    `vehicle` (its VehicleDiagram: model, motors, limits) and the outer loop's `heading`
    (3, `cascade_start`)."""

    diagram: object
    cascade: Cascade
    logs: Logs
    initialize: object
    reference: object
    path: Path | None
    x0: np.ndarray
    size: float
    engine: str = "reference"
    engine_note: str | None = None
    vehicle: object = None
    heading: np.ndarray | None = None


def build_cascade(config: dict, *, trajectory=None, label: str = "cascade",
                  estimator=None) -> CascadeBuild:
    """The logged cascade Diagram of a cascade scenario `config` (module doc).
    `trajectory`: a reference used instead of the config's `trajectory` table (a
    TrajectorySpec, e.g. `cvdrake.references.trajectory_function(fn)` for a trajectory from
    Python, or what `trajectory_from_table` returns). The body flown is `config["body"]`. The
    vehicle starts at
    `initial.position` with the heading the outer loop asks for at t = 0, turned by
    `initial.rotvec`. Logs: `state`, `trajectory` (tracking) or `path_errors` (path
    following), `attitude_reference`, `thrust`, `torque`, and `rotor_forces` (quadrotors)
    or `vehicle_input`. `estimator`: an attitude filter (system) used instead of the one the
    config's `estimator` key makes (e.g. one tuned for other noise than the run's)."""
    from cvdrake.references import trajectory_size

    reference = trajectory_from_table(config["trajectory"]) if trajectory is None \
        else trajectory
    a, o = config["attitude"], config["position"]
    pathfollow = o["type"] == "pathfollow"
    if o["type"] not in ("tracking", "pathfollow"):
        raise ValueError(f"position.type must be 'tracking' or 'pathfollow', got {o['type']!r}")
    if pathfollow and np.any(np.asarray(o["k_i"], dtype=float) != 0):
        raise ValueError("position.k_i: integral action is the tracking outer loop's "
                         "(position.type = 'tracking'); the path-following loop has none")
    if isinstance(reference, tuple) and not pathfollow:
        raise ValueError("a sinusoid trajectory is a path: it needs position.type = "
                         "'pathfollow'")
    noise = NoiseProfile.from_table(config["noise"])
    if estimator is None:
        estimator = estimator_from_config(config, noise)
    params = config_vehicle_params(config)
    nominal = _rigid_body(params)
    flown, model = model_error_bodies(nominal, config["model_error"])
    vehicle = make_vehicle(config["vehicle"],
                           flown if params is nominal else dataclasses.replace(params, body=flown),
                           noise=noise, compiled=config["plant"] == "compiled",
                           mixer=config["mixer"])
    duration = config.get("duration")
    path = None
    if pathfollow:
        path, height, speed = path_from_trajectory(reference)
        lam = path.closest_parameter(np.asarray(config["initial"]["position"][:2], float))
        tangent = path.sigma(lam)[1]
        heading = np.array([tangent[1], -tangent[0], 0.0]) / np.linalg.norm(tangent)
        outer = PathFollowingController(path, speed=speed, height_z=height, body=model,
                                        heading=heading, heading_mode=o["heading_mode"],
                                        omega_terms=o["omega_terms"])
        size = max(1.0, float(np.ptp(path.points(200), axis=0).max()))
    else:
        heading = initial_heading(reference)
        outer = reference
        size = trajectory_size(reference, duration)
    tracking = {} if pathfollow else tracking_options(o, heading)
    builder = None

    def fast():
        nonlocal builder
        builder = DiagramBuilder()
        check_log_period(config["log_period"])
        return add_fast_cascade(builder, outer, vehicle, noise, attitude=a, model=model,
                                estimator=estimator,
                                thrust_projection=o["thrust_projection"], **tracking)

    def reference():
        nonlocal builder
        builder = DiagramBuilder()
        return add_cascade(builder, outer, vehicle=vehicle, attitude=a, model=model,
                           estimator=estimator, thrust_projection=o["thrust_projection"],
                           **tracking)

    cascade, engine, note = on_engine(config.get("engine", "reference"), fast, reference)
    note = note or cascade.engine_note
    logs = Logs()
    period = config["log_period"]
    logs.add(builder, "state", cascade.state_port, RIGID_BODY_STATE_NAMES, period)
    if pathfollow:
        logs.add(builder, "path_errors", cascade.outer.GetOutputPort("path_errors"),
                 ["alpha1", "speed_error", "f_z"], period)
    else:
        logs.add(builder, "trajectory", cascade.trajectory.GetOutputPort("trajectory"), _TRAJ,
                 period)
    logs.add(builder, "attitude_reference", cascade.outer.GetOutputPort("attitude_reference"),
             _REF, period)
    logs.add(builder, "thrust", cascade.outer.GetOutputPort("thrust"), ["u_t"], period)
    logs.add(builder, "torque", cascade.torque_port, ["tau_x", "tau_y", "tau_z"], period)
    block = cascade.vehicle  # the vehicle block, or the fast engine's inner loop
    if block.HasOutputPort("rotor_forces"):
        logs.add(builder, "rotor_forces", block.GetOutputPort("rotor_forces"),
                 ["f1", "f2", "f3", "f4"], period)
    else:
        logs.add(builder, "vehicle_input", block.GetOutputPort("vehicle_input"),
                 list(vehicle.model.input_names), period)
    if engine == "fast" and block.HasOutputPort("estimate"):
        add_estimate_logs(builder, logs, {n: block.GetOutputPort(n) for n in ESTIMATE_COLUMNS},
                          period)
    elif engine != "fast" and cascade.estimator is not None:
        add_estimate_logs(builder, logs, estimate_ports(builder, cascade.estimator, vehicle),
                          period)
    diagram = builder.Build()
    diagram.set_name(label)
    x0 = cascade_start(config, heading)
    return CascadeBuild(diagram, cascade, logs, lambda ctx: cascade.set_state(ctx, x0),
                        reference, path, x0, float(size), engine, note, vehicle,
                        np.asarray(heading, dtype=float))


def cascade_start(config: dict, heading) -> np.ndarray:
    """The start state (18) of a cascade config: at `initial.position` with the outer
    loop's `heading` (3; v_d = (sin psi, -cos psi, 0) gives the yaw psi), turned by
    `initial.rotvec`, at `initial.omega`."""
    yaw = np.arctan2(heading[0], -heading[1])
    R0 = exp([0.0, 0.0, yaw]) @ exp(config["initial"]["rotvec"])
    return rigid_body_state(R=R0, Omega=config["initial"]["omega"],
                            chi=config["initial"]["position"])


def _rigid_body(params):
    """The rigid body of a vehicle's parameter set (itself for the satellite)."""
    from cvdrake.params import RigidBodyParams

    return params if isinstance(params, RigidBodyParams) else params.body


def trajectory_table(kind="circle", **values):
    """A full `trajectory` config table (every key of every kind) for `kind`: the unit
    circle at z = -1, 1.2 m/s after a 3 s ramp, with `values` replacing entries. The
    figure eight is 2 m: the velocity heading turns through pi at each crossing, and in
    1 m lobes at 1.2 m/s that asks more yaw than the quadrotor's rotor drag gives."""
    table = {"kind": kind, "center": [0.0, 0.0, -1.0], "radius": 1.0, "size": 2.0,
             "direction": [1.0, 0.0, 0.0], "amplitude": 0.8, "wavenumber": 1.0,
             "speed": 1.2, "phase": 0.0, "ramp_time": 3.0, "hold_time": 0.0}
    unknown = set(values) - set(table)
    if unknown:
        raise ValueError(f"trajectory_table: unknown keys {sorted(unknown)}")
    table.update(values)
    return table


def cascade_defaults(duration, vehicle="quadrotor", **extra):
    """The default config of a cascade (the tables of the module doc) flying `vehicle` on
    the unit circle from 0.1 m off it, with `extra` replacing whole entries (tables or
    values; an `initial` table replaces the entries it names)."""
    d = {
        "duration": duration,
        "log_period": 0.01,
        "settle_time": 5.0,
        "vehicle": vehicle,
        "engine": "fast",
        "plant": "compiled",
        "mixer": "priority",
        "noise": noise_table("table-4.1"),
        "estimator": "none",
        "filter": dict(FILTER_TABLE),
        "body": body_table(own_body(vehicle)),
        "vehicle_params": own_params_tables(),
        "attitude": dict(INNER_LAW),
        "position": {"type": "tracking", "k_x": 4.0, "k_v": 4.0, "k_i": 0.0,
                     "integral_limit": INTEGRAL_LIMIT, "omega_terms": True,
                     "heading_mode": "velocity", "thrust_projection": False},
        "trajectory": trajectory_table(),
        "initial": {"position": [1.1, 0.0, -1.0], "rotvec": [0.0, 0.0, 0.0],
                    "omega": [0.0, 0.0, 0.0]},
        "model_error": model_error_table("plant"),
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }
    extra = dict(extra)
    d["initial"].update(extra.pop("initial", {}))
    d.update(extra)
    return d
