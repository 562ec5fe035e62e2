"""The attitude family's runs from a config, shared by the chapter-6 scenarios
(`cvdrake.diagrams.scenarios.attitude`) and the F_R,Omega ones (`...scenarios.fro`).

* `ATTITUDE_CHOICES`, `ATTITUDE_RANGES`: the family's own config declarations (the shared
  keys' are `cvdrake.diagrams.glossary`'s); `attitude_defaults(...)` a scenario's config,
  `STABILIZATION_START`, `FLIPS_START` the starts of §6.5.1 and §6.5.3;
* `build_attitude_run(config, make_law, label, extra_logs)` -> `AttitudeRun`: the logged
  class-C_R loop of a config around its vehicle block, with any law (`make_law(vehicle) ->
  (controller, rate [Hz])`; `registered_law(config)` the `attitude` table's);
  `fly_attitude_loop(config, ...)` -> (AttitudeRun, series): built and simulated within
  the body-rate bound;
* `lambda_series`, `attitude_metrics` (`SETTLED_LAMBDA`, `CONVERGED_LAMBDA`): Lambda per
  sample and the family's metrics (the attitude scenarios' module doc);
* `attitude_figure`, `euler_figure`, `attitude_scene`: its figures and its runs in space.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Callable, NamedTuple

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from cvdrake.plants import RIGID_BODY_STATE, RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.references import constant, flips, reference_at, sinusoid
from cvdrake.sensors import NoiseProfile
from cvdrake.so3 import exp
from cvdrake.diagrams.attitude import (
    ESTIMATOR_RANGES,
    ESTIMATORS,
    FILTER_TABLE,
    add_attitude_loop,
    add_estimate_logs,
    attitude_controller,
    estimator_from_config,
    law_table,
    noise_table,
)
from cvdrake.diagrams.metrics import (
    attitude_errors,
    euler_degrees,
    revolutions,
    rotations,
    settling_time,
)
from cvdrake.diagrams.monitor import MAX_BODY_RATE, body_rate_bound
from cvdrake.diagrams.plotting import plot_rate_errors, stacked_figure
from cvdrake.diagrams.scene import Scene, rigid_body_body, vehicle_kind
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, simulate_config
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import (
    body_table,
    config_vehicle_params,
    make_vehicle,
    own_body,
    own_params_tables,
)

__all__ = ["ATTITUDE_CHOICES", "ATTITUDE_RANGES", "attitude_defaults", "STABILIZATION_START",
           "FLIPS_START", "AttitudeRun",
           "registered_law", "build_attitude_run", "fly_attitude_loop", "lambda_series",
           "attitude_metrics", "attitude_figure", "euler_figure", "attitude_scene",
           "SETTLED_LAMBDA", "CONVERGED_LAMBDA"]

SETTLED_LAMBDA = 0.01  # Lambda below which the attitude counts as settled
CONVERGED_LAMBDA = 0.05  # largest final / steady-state Lambda of a converged run

_REF_COLUMNS = [f"Rd{i}{j}" for i in range(1, 4) for j in range(1, 4)] + \
    ["Wd1", "Wd2", "Wd3", "ud1", "ud2", "ud3"]


def attitude_defaults(*, duration, law="6.19", rotvec, reference):
    """The config of an attitude scenario: the satellite (`vehicle`, its `body`), the law
    `law` with its parameters' defaults at 1 kHz, the start `rotvec` [rad] at rest and the
    `reference` table's entries over the constant default, noise-free, on the fast engine."""
    return {
        "duration": duration,
        "log_period": 0.01,
        "vehicle": "satellite",
        "engine": "fast",
        "plant": "compiled",
        "thrust_fraction": 1.0,
        "noise": noise_table("none"),
        "estimator": "none",
        "filter": dict(FILTER_TABLE),
        "body": body_table(own_body("satellite")),
        "vehicle_params": own_params_tables(),
        "attitude": law_table({"rate_hz": 1000.0}, law),
        "initial": {"rotvec": [float(v) for v in rotvec], "omega": [0.0, 0.0, 0.0]},
        "reference": {"kind": "constant", "axis": [1.0, 0.0, 0.0], "amplitude_deg": 170.0,
                      "frequency": 0.5, "rate": 2.5, **reference},
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


STABILIZATION_START = {"duration": 10.0, "rotvec": [np.pi - 1e-3, 0.0, 0.0], "reference": {}}
"""§6.5.1's start: upright from 179.94 deg, a constant reference, 10 s."""
FLIPS_START = {"duration": 20.0, "rotvec": [0.0, np.pi / 2, 0.0], "reference": {"kind": "flips"}}
"""§6.5.3's start: 90 deg of pitch, flips about e1 at 2.5 rad/s, 20 s."""


def lambda_series(series):
    """Lambda(R(t), R_d(t)) from the logged true state and reference."""
    return attitude_errors(rotations(series["state"]), rotations(series["reference"]))


def attitude_metrics(series, duration: float) -> dict:
    """The attitude family's metrics (`cvdrake.diagrams.scenarios.attitude`'s module doc)
    from the logged series of a run of `duration` s."""
    t = series["state"].t
    lam = lambda_series(series)
    settled_at = settling_time(t, lam, SETTLED_LAMBDA)
    tail = lam[t >= 0.8 * t[-1]]
    torque = series["torque"].data
    return {
        "initial_attitude_error": float(lam[0]),
        "final_attitude_error": float(lam[-1]),
        "settling_time": float(duration) if settled_at is None else settled_at,
        "settled": float(settled_at is not None),
        "max_torque": float(np.max(np.linalg.norm(torque, axis=1))),
        "revolutions": revolutions(rotations(series["state"])),
        "steady_state_attitude_error": float(np.mean(tail)),
        "steady_state_attitude_error_max": float(np.max(tail)),
    }


ATTITUDE_CHOICES = {"estimator": list(ESTIMATORS)}
ATTITUDE_RANGES = {**ESTIMATOR_RANGES, "initial.omega": (-MAX_BODY_RATE, MAX_BODY_RATE)}


def _reference(cfg):
    kind = cfg["kind"]
    if kind == "constant":
        return constant()
    if kind == "sinusoid":
        return sinusoid(cfg["axis"], np.radians(cfg["amplitude_deg"]), cfg["frequency"])
    return flips(cfg["axis"], cfg["rate"])


def _make_vehicle(config, noise):
    """The vehicle block of `config["vehicle"]` flying `config["body"]` with its
    `vehicle_params` (`config_vehicle_params`)."""
    return make_vehicle(config["vehicle"], config_vehicle_params(config), noise=noise,
                        compiled=config["plant"] == "compiled")


class AttitudeRun(NamedTuple):
    """A built attitude loop: its Diagram, the system whose ``state`` output is the true
    state, its Logs, the AttitudeLoop, `start(config)` -> x0 (18, checked against the
    law's domain), the engine that runs and why not the one asked for (or None)."""

    diagram: object
    plant: object  # the system whose ``state`` output is the true state
    logs: Logs
    loop: object  # the AttitudeLoop
    start: Callable  # config -> its start x0 (18), checked against the law's domain
    engine: str
    engine_note: str | None


def registered_law(config, law=None):
    """`make_law(vehicle) -> (controller, rate [Hz])` of the config's `attitude` table (or
    of the registered `law` with the table's gains: `law_table`)."""
    a = config["attitude"] if law is None else law_table(config["attitude"], law)

    def make_law(vehicle):
        return attitude_controller(a, vehicle.body), a["rate_hz"]

    return make_law


def build_attitude_run(config, make_law, label="", extra_logs=None):
    """The logged attitude loop of `config` around its vehicle block, its law from
    `make_law(vehicle) -> (controller, rate [Hz])`; `extra_logs(builder, logs, law_port,
    period)` adds a law's own channels, `law_port(name)` the port of the law's output
    `name` (on the fast engine the inner loop's, for the law's `SHOWN_OUTPUTS`)."""
    noise = NoiseProfile.from_table(config["noise"])
    vehicle = _make_vehicle(config, noise)
    estimator = estimator_from_config(config, noise)
    controller, rate_hz = make_law(vehicle)
    builder = DiagramBuilder()
    body = vehicle.body
    reference = _reference(config["reference"])
    thrust = config["thrust_fraction"] * body.m * body.g
    loop = add_attitude_loop(builder, controller, reference, vehicle=vehicle,
                             control_period=1.0 / rate_hz, thrust=thrust,
                             estimator=estimator, engine=config["engine"],
                             log_period=config["log_period"])
    engine, note = loop.engine, loop.engine_note
    logs = Logs()
    period = config["log_period"]
    logs.add(builder, "state", loop.state_port, RIGID_BODY_STATE_NAMES, period)
    logs.add(builder, "reference", loop.reference_port, _REF_COLUMNS, period)
    logs.add(builder, "torque", loop.torque_port, ["tau_x", "tau_y", "tau_z"], period)
    logs.add(builder, "lyapunov", loop.lyapunov_port, ["V"], period)
    estimates = loop.estimate_channels(builder)
    if estimates is not None:
        add_estimate_logs(builder, logs, estimates, period)
    if extra_logs is not None:
        extra_logs(builder, logs, (loop.plant_or_vehicle if engine == "fast"
                                   else controller).GetOutputPort, period)
    diagram = builder.Build()
    diagram.set_name(label)
    R_d0, Omega_d0, _ = reference_at(reference, 0.0)

    def start(config):
        x0 = rigid_body_state(R=exp(config["initial"]["rotvec"]),
                              Omega=config["initial"]["omega"])
        controller.check_start(x0[RIGID_BODY_STATE["R"]].reshape(3, 3), R_d0,
                               x0[RIGID_BODY_STATE["Omega"]], Omega_d0)
        return x0

    return AttitudeRun(diagram, loop.plant_or_vehicle, logs, loop, start, engine, note)


def fly_attitude_loop(config, *, law=None, label="", seed=0, progress=None, make_law=None,
                      extra_logs=None):
    """Build and simulate (`build_attitude_run`; the law `make_law`, default the
    `attitude` table's or the registered `law`'s) within the body-rate bound: (the
    AttitudeRun, the series); a run that stops says which engine ran."""
    built = build_attitude_run(config, make_law or registered_law(config, law), label,
                               extra_logs)
    x0 = built.start(config)
    series = simulate_config(built.diagram, built.logs, config,
                             initialize=lambda ctx: built.loop.set_state(ctx, x0),
                             bounds=(body_rate_bound(),), seed=seed, label=label,
                             progress=progress, engine=built.engine,
                             engine_note=built.engine_note)
    return built, series


def attitude_figure(title):
    """The figure maker of Lambda and the rate errors over time."""
    def draw(ax, series):
        s, ref = series["state"], series["reference"]
        ax[0].plot(s.t, lambda_series(series), "k")
        ax[0].set_ylabel("Lambda = ||I - R_d^T R||_F")
        ax[0].set_ylim(bottom=0.0)
        plot_rate_errors(ax[1], s, ref)

    return stacked_figure(2, title, draw)


def euler_figure(title):
    """The figure maker of the z-y-x Euler angles (with R_d's) and the torques."""
    def draw(ax, series):
        s, ref = series["state"], series["reference"]
        eul, eul_d = euler_degrees(rotations(s)), euler_degrees(rotations(ref))
        for k, name in enumerate(["phi", "theta", "psi"]):
            line, = ax[0].plot(s.t, eul[:, k], label=name)
            ax[0].plot(s.t, eul_d[:, k], "--", color=line.get_color(), lw=0.9,
                       label=f"{name}_d")
        ax[0].set_ylabel("z-y-x Euler angles [deg]")
        ax[0].legend(loc="upper right", fontsize=7, ncol=3)
        tau = series["torque"]
        for k, col in enumerate(tau.columns):
            ax[1].plot(tau.t, tau.data[:, k], label=col)
        ax[1].set_ylabel("torque [N m]")
        ax[1].legend(loc="upper right", fontsize=8)

    return stacked_figure(2, title, draw)


def attitude_scene(config, series, runs=(("", "state", "reference"),)):
    """The attitude runs in space: each body drawn still (its position is not the point),
    side by side when there are several, R_d as the faint frame."""
    kind, failed = vehicle_kind(config["vehicle"])
    bodies = [rigid_body_body(series, state, kind, label or config["vehicle"],
                              reference=reference, pinned=True, failed_rotor=failed,
                              display_offset=(0.0, 1.4 * (k - (len(runs) - 1) / 2), 0.0))
              for k, (label, state, reference) in enumerate(runs) if state in series]
    return Scene(bodies) if bodies else None  # a run that stopped early logged none
