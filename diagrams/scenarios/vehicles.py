"""Vehicle scenarios: open-loop hover of every C_V vehicle, and the sensors of Table 4.1.

* `vehicle-hover-<name>`, one per registered vehicle (`cvdrake.vehicles.vehicle_names()`,
  summary from the model's hover notes): the hover command U_RB = (m g, 0, 0, 0)
  allocated open loop through the vehicle block (noise off by default). Keys: the body
  `body` (m, J as a number, diagonal or 3x3, g, k_t, k_r) and the vehicle's own parameters
  `vehicle_params.<name>.<field>` (the fields of its parameter class, e.g. the quadrotor's
  arm `l` and drag ratio `d`; validated by that class). Metrics `hover_position_drift` (m,
  the largest distance from the start), `saturation_fraction` (share of samples
  with an active actuator at a limit: `VehicleDiagram.actuator_limits`), `max_tilt_deg`,
  `final_body_rate` (rad/s). A body rate beyond 1000 rad/s stops the run as diverged.
* `sensors-table-4.1`: one minute of hover (quadrotor; `vehicle` selects any other, `body`
  is the body flown) with
  Table 4.1 noise; every sensor logged at its own rate; histograms of the measurement errors
  against the table's sigma; metrics `sigma_ratio_<channel>` (empirical / table sigma,
  worst axis), `bound_ratio_<channel>` (largest error / the table's range), sample counts,
  and for quadrotors `zeta1_sigma` [N], `zeta2_sigma` [N/s].
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cvdrake.params import RigidBodyParams
from cvdrake.plants import RIGID_BODY_STATE, RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.sensors import TABLE_4_1, NoiseProfile
from cvdrake.so3 import rotation_to_euler
from cvdrake.vehicles import vehicle_names, vehicle_spec
from cvdrake.diagrams.metrics import (limit_feasibility, rotations, saturation_fraction,
                                      tilt_degrees)
from cvdrake.diagrams.monitor import body_rate_bound
from cvdrake.diagrams.plotting import stacked_axes, stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, rigid_body_body, vehicle_kind
from cvdrake.diagrams.sensors import SENSOR_COLUMNS, SENSOR_PERIODS
from cvdrake.diagrams.simulation import IntegratorSettings, simulate_config
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.vehicles import body_table, config_vehicle_params, make_vehicle, own_params

__all__ = ["hover_defaults"]

_UNITS = {"ips_position": "m", "ips_velocity": "m/s", "ips_euler": "deg",
          "imu_euler": "deg", "imu_rates": "rad/s", "motor_speeds": "rad/s"}
_INF = float("inf")


def hover_defaults(name: str, duration: float = 5.0) -> dict:
    """The config of `vehicle-hover-<name>`: its body and own parameters as keys."""
    default = vehicle_spec(name).params_class()
    body = default if isinstance(default, RigidBodyParams) else default.body
    d = {
        "duration": duration,
        "log_period": 0.01,
        "plant": "compiled",
        "noise": {"profile": "none", "scale": 1.0},
        "body": body_table(body),
        "initial": {"position": [0.0, 0.0, -1.0]},
        "integrator": asdict(IntegratorSettings()),
    }
    own = own_params(name)
    if own:
        d["vehicle_params"] = {name: own}
    return d


def _build_hover(name, config, extra_logs=()):
    noise = NoiseProfile(config["noise"]["profile"], config["noise"]["scale"])
    params = config_vehicle_params({**config, "vehicle": name})
    vehicle = make_vehicle(name, params, noise=noise, compiled=config["plant"] == "compiled")
    builder = DiagramBuilder()
    builder.AddNamedSystem("vehicle", vehicle)
    body = vehicle.body
    hover = np.array([body.m * body.g, 0.0, 0.0, 0.0])
    command = builder.AddNamedSystem("hover_command", ConstantVectorSource(hover))
    builder.Connect(command.get_output_port(), vehicle.GetInputPort("thrust_torque"))
    logs = Logs()
    period = config["log_period"]
    model = vehicle.model
    logs.add(builder, "state", vehicle.GetOutputPort("state"), RIGID_BODY_STATE_NAMES, period)
    n_in = vehicle.GetOutputPort("vehicle_input").size()
    in_names = model.input_names if n_in == model.num_inputs else [f"f{i}" for i in range(1, 5)]
    logs.add(builder, "vehicle_input", vehicle.GetOutputPort("vehicle_input"), in_names, period)
    rb_names = ["u_t", "tau_x", "tau_y", "tau_z"]
    logs.add(builder, "thrust_torque_achieved", vehicle.GetOutputPort("thrust_torque_achieved"),
             rb_names, period)
    logs.add(builder, "thrust_torque_error", vehicle.GetOutputPort("thrust_torque_error"),
             rb_names, period)
    if vehicle.HasOutputPort("pwm"):
        logs.add(builder, "pwm", vehicle.GetOutputPort("pwm"), ["pwm1", "pwm2", "pwm3", "pwm4"],
                 period)
    for channel in extra_logs:
        if vehicle.HasOutputPort(channel):
            logs.add(builder, channel, vehicle.GetOutputPort(channel), SENSOR_COLUMNS[channel],
                     SENSOR_PERIODS[channel])
    diagram = builder.Build()
    x0 = rigid_body_state(chi=config["initial"]["position"])

    def initialize(context):
        vehicle.set_state(context, x0, hover)

    return diagram, vehicle, logs, initialize


def _actuator_figure(name, vehicle):
    model = vehicle.model

    def make(series):
        has_pwm = "pwm" in series
        fig, ax = stacked_axes(3 if has_pwm else 2, f"{name}: actuators in open-loop hover")
        u = series["vehicle_input"]
        for k, col in enumerate(u.columns):
            unit = model.input_units[min(k, len(model.input_units) - 1)] if \
                len(u.columns) == model.num_inputs else "N"
            scale = np.degrees(1.0) if unit == "rad" else 1.0
            ax[0].plot(u.t, u.data[:, k] * scale, label=f"{col} [{'deg' if unit == 'rad' else unit}]")
        ax[0].set_ylabel("vehicle inputs")
        ax[0].legend(loc="best", fontsize=8)
        err = series["thrust_torque_error"]
        for k, col in enumerate(err.columns):
            ax[1].plot(err.t, err.data[:, k], label=col)
        ax[1].set_ylabel("achieved - commanded U_RB")
        ax[1].legend(loc="best", fontsize=8)
        if has_pwm:
            p = series["pwm"]
            for k, col in enumerate(p.columns):
                ax[2].plot(p.t, p.data[:, k], label=col)
            ax[2].axhline(vehicle.motors.params.pwm_cap, color="k",
                          ls="--", lw=0.8, label="pwm cap")
            ax[2].set_ylabel("pwm")
            ax[2].legend(loc="best", fontsize=8)
        fig.tight_layout()
        return fig

    return make


def _drift_figure(name):
    def draw(ax, series):
        s = series["state"]
        chi = s.block("x", "y", "z")
        for k, col in enumerate("xyz"):
            ax[0].plot(s.t, chi[:, k] - chi[0, k], label=col)
        ax[0].set_ylabel("position - start [m]")
        ax[0].legend(loc="best")
        ax[1].plot(s.t, tilt_degrees(rotations(s)))
        ax[1].set_ylabel("tilt [deg]")

    return stacked_figure(2, f"{name}: open-loop hover", draw)


def _hover_scenario(name):
    def run(config, *, seed=0, progress=None):
        diagram, vehicle, logs, initialize = _build_hover(name, config)
        series = simulate_config(diagram, logs, config, initialize=initialize,
                                 bounds=(body_rate_bound(),), seed=seed,
                                 label=f"vehicle-hover-{name}", progress=progress)
        s = series["state"]
        chi = s.block("x", "y", "z")
        port, lower, upper, active = vehicle.actuator_limits()
        metrics = {
            "hover_position_drift": float(np.max(np.linalg.norm(chi - chi[0], axis=1))),
            "saturation_fraction": saturation_fraction(series[port].data, lower,
                                                                upper, active),
            "max_tilt_deg": float(np.max(tilt_degrees(rotations(s)))),
            "final_body_rate": float(np.linalg.norm(s.block("Omega1", "Omega2", "Omega3")[-1])),
        }
        return ScenarioOutput(diagram=diagram, series=series, metrics=metrics,
                              sim_time_s=config["duration"],
                              figures={"actuators": _actuator_figure(name, vehicle),
                                       "drift": _drift_figure(name)},
                              feasibility=limit_feasibility(
                                  metrics["saturation_fraction"]))

    return run


def _hover_scene(name):
    def scene(config, series):
        vehicle = config.get("vehicle", name)
        kind, failed = vehicle_kind(vehicle)
        return Scene([rigid_body_body(series, "state", kind, vehicle, failed_rotor=failed)])

    return scene


_HOVER_THESIS = {"satellite": "§2.3.1: the satellite's input map",
                 "quadrotor": "§2.3.2: N_Q (2.8), the pwm map (2.9)",
                 "quadrotor-3rotor": "§5.2: the failed-rotor input map (5.1)",
                 "underwater": "§2.3.3: the underwater vehicle's input map",
                 "tailsitter": "§2.3.4: the tailsitter's input map (2.11)-(2.14)"}

for _name in vehicle_names():
    register(Scenario(
        name=f"vehicle-hover-{_name}",
        summary=f"open-loop hover command allocated on the {vehicle_spec(_name).hover_notes}",
        defaults=hover_defaults(_name),
        simulate=_hover_scenario(_name),
        scene=_hover_scene(_name),
        thesis=_HOVER_THESIS.get(_name, "§2.3: the input map of a registered vehicle"),
    ))


# --- sensors-table-4.1 ----------------------------------------------------------------

_TABLE_CHANNELS = ("ips_position", "ips_velocity", "ips_euler", "imu_euler", "imu_rates")


def _truth(channel, state):
    if channel == "ips_position":
        return state[:, RIGID_BODY_STATE["chi"]]
    if channel == "ips_velocity":
        return state[:, RIGID_BODY_STATE["v"]]
    if channel in ("ips_euler", "imu_euler"):
        return np.array([rotation_to_euler(x[RIGID_BODY_STATE["R"]].reshape(3, 3)) for x in state])
    if channel == "imu_rates":
        return state[:, RIGID_BODY_STATE["Omega"]]
    raise ValueError(channel)


def _sensor_errors(series):
    """Measurement minus truth per Table 4.1 channel (truth: the true state, logged at the
    IMU rate, at the same instants)."""
    truth_log = series["state"]
    out = {}
    for channel in _TABLE_CHANNELS:
        s = series[channel]
        idx = np.clip(np.searchsorted(truth_log.t, s.t - 1e-12), 0, len(truth_log.t) - 1)
        out[channel] = s.data - _truth(channel, truth_log.data[idx])
    return out


def _histogram_figure(scale):
    def make(series):
        import matplotlib.pyplot as plt

        errors = _sensor_errors(series)
        fig, axes = plt.subplots(2, 3, figsize=(13, 7))
        fig.suptitle("Sensor errors against Table 4.1 (Gaussian of the table's sigma, "
                     "dashed: the table's range)")
        for ax, channel in zip(axes.ravel(), _TABLE_CHANNELS + ("thrust_sensor",)):
            if channel == "thrust_sensor" and channel not in series:
                ax.axis("off")
                continue
            if channel == "thrust_sensor":
                z = series["thrust_sensor"]
                ax.hist(z["zeta1"] - np.median(z["zeta1"]), bins=60, density=True, alpha=0.7)
                ax.set_title(f"zeta1 from motor speeds, sigma {np.std(z['zeta1']):.3g} N")
                ax.set_xlabel("N")
                continue
            noise = TABLE_4_1[channel].scaled(scale)
            factor = np.degrees(1.0) if _UNITS[channel] == "deg" else 1.0
            err = errors[channel] * factor
            sigma, bound = noise.sigma * factor, noise.bound * factor
            for k, col in enumerate(SENSOR_COLUMNS[channel]):
                ax.hist(err[:, k], bins=60, density=True, histtype="step", label=col)
            grid = np.linspace(-bound, bound, 200)
            ax.plot(grid, np.exp(-0.5 * (grid / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi)),
                    "k", lw=1.2, label=f"sigma {sigma:.3g}")
            ax.axvline(-bound, color="k", ls="--", lw=0.8)
            ax.axvline(bound, color="k", ls="--", lw=0.8)
            ax.set_title(f"{channel} ({len(err)} samples)")
            ax.set_xlabel(_UNITS[channel])
            ax.legend(fontsize=7)
        fig.tight_layout()
        return fig

    return make


def _thrust_sensor_figure(series):
    z = series["thrust_sensor"]
    fig, ax = stacked_axes(2, "Augmented states from the motor-speed sensors (§4.6.3)")
    ax[0].plot(z.t, z["zeta1"], lw=0.5)
    ax[0].set_ylabel("zeta1 = thrust [N]")
    ax[1].plot(z.t, z["zeta2"], lw=0.5)
    ax[1].set_ylabel("zeta2 = d thrust/dt [N/s]")
    fig.tight_layout()
    return fig


def _sensors_table(config, *, seed=0, progress=None):
    channels = _TABLE_CHANNELS + ("imu_attitude", "motor_speeds", "thrust_sensor")
    diagram, vehicle, logs, initialize = _build_hover(config["vehicle"], config, channels)
    series = simulate_config(diagram, logs, config, initialize=initialize,
                             bounds=(body_rate_bound(),), seed=seed,
                             label="sensors-table-4.1", progress=progress)
    errors = _sensor_errors(series)
    scale = config["noise"]["scale"]
    metrics = {}
    for channel in _TABLE_CHANNELS:
        noise = TABLE_4_1[channel].scaled(scale)
        err = errors[channel]
        metrics[f"samples_{channel}"] = float(len(err))
        metrics[f"sigma_ratio_{channel}"] = float(np.max(np.abs(err.std(axis=0) / noise.sigma)))
        metrics[f"bound_ratio_{channel}"] = float(np.abs(err).max() / noise.bound)
    figures = {"histograms": _histogram_figure(scale)}
    if "thrust_sensor" in series:
        z = series["thrust_sensor"]
        metrics["zeta1_sigma"] = float(np.std(z["zeta1"]))
        metrics["zeta2_sigma"] = float(np.std(z["zeta2"]))
        figures["thrust_sensor"] = _thrust_sensor_figure
    return ScenarioOutput(diagram=diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures)


def _sensor_defaults():
    d = hover_defaults("quadrotor", 60.0)
    del d["vehicle_params"]  # the vehicle is a choice: only the body is a key
    d["noise"] = {"profile": "table-4.1", "scale": 1.0}
    d["log_period"] = SENSOR_PERIODS["imu_rates"]
    d["vehicle"] = "quadrotor"
    return d


register(Scenario(
    name="sensors-table-4.1",
    summary="one minute of quadrotor hover with every sensor of Table 4.1 at its own rate",
    defaults=_sensor_defaults(),
    simulate=_sensors_table,
    choices={"noise.profile": ["table-4.1"],
             "vehicle": list(vehicle_names())},
    scene=_hover_scene("quadrotor"),
    thesis="Table 4.1",
))
