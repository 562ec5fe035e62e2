"""`cv-other-vehicles`: the spline of §4.5 with the yaw sin t, flown by every registered
C_V vehicle block with all its rotors (the thesis: any vehicle of the class follows any
admissible curve), each with its own body as the controller's model, fed its true state;
a vehicle whose input map does not reach all of (u_t, tau) (rank below 4 at hover, e.g.
the underwater vehicle's tau_z = 0) still flies, and the table `vehicles` says in one
line what it cannot do.

Its keys and metrics: `cvdrake.diagrams.cv_runs`.
"""

from __future__ import annotations

import numpy as np

from cvdrake.controllers.cv import cv_path_following, speed_profile
from cvdrake.plants import rigid_body_state
from cvdrake.so3 import euler_to_rotation
from cvdrake.diagrams.cv import fly_cv_loop, hover_thrust
from cvdrake.diagrams.metrics import path_distances
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.scene import Scene, curve_of_path, rigid_body_body, vehicle_kind
from cvdrake.diagrams.simulation import SimulationError
from cvdrake.diagrams.cv_runs import (
    tfl_integral,
    CV_RANGES,
    QUADROTOR_GAINS,
    profile_metrics,
    profile_of,
    spline_defaults,
    spline_path,
    yaw_of,
)

__all__ = ["input_rank"]


def input_rank(model, body) -> int:
    """The rank of the input map's Jacobian d(u_t, tau)/du at the hover allocation (central
    differences): 4 where the vehicle's inputs reach every direction of (u_t, tau)."""
    x = rigid_body_state() if model.needs_state else None
    u0 = np.asarray(model.allocate(np.array([body.m * body.g, 0.0, 0.0, 0.0]), x), float)
    h = 1e-6 * max(1.0, float(np.max(np.abs(u0))))
    columns = [(np.asarray(model.map(u0 + e, x), float) - np.asarray(model.map(u0 - e, x),
                                                                      float)) / (2 * h)
               for e in h * np.eye(len(u0))]
    return int(np.linalg.matrix_rank(np.column_stack(columns), tol=1e-6))


def _other_defaults():
    d = spline_defaults()
    # the gains of the quadrotor's scenario: with (s + 10)^4 the quadrotor, started 0.2 m off
    # the path, asks for so little thrust that its pwm floor and det D's x13^2 stop it
    d["tfl"].update({"k_transversal": QUADROTOR_GAINS["transversal"],
                            "k_tangential": QUADROTOR_GAINS["tangential"],
                            "k_yaw": QUADROTOR_GAINS["yaw"]})
    d.update({"duration": 30.0, "settle_time": 5.0,
              "speed_profile": {"times": [0.0, 10.0, 20.0], "speeds": [1.0, 0.0, -1.0]},
              "initial": {"position": [0.0, -0.2, 2.8], "euler_deg": [0.0, 0.0, 0.0],
                          "velocity": [0.0, 0.0, 0.0]}})
    del d["model_error"], d["body"]  # each vehicle flies its own body, modelled exactly
    return d


def _other_vehicles():
    from cvdrake.vehicles import vehicle_names, vehicle_spec

    return [n for n in vehicle_names() if vehicle_spec(n).build(None).failed_rotor is None]


def _run_others(config, *, seed=0, progress=None, name="cv-other-vehicles"):
    from cvdrake.diagrams.metrics import saturation_fraction
    from cvdrake.diagrams.vehicles import make_vehicle

    path = spline_path(config)
    profile = profile_of(config)
    yaw = yaw_of(config)
    c = config["tfl"]
    gains = {"transversal": c["k_transversal"], "tangential": c["k_tangential"],
             "yaw": c["k_yaw"]}
    ini = config["initial"]
    euler = np.radians(ini["euler_deg"])
    x0 = rigid_body_state(R=euler_to_rotation(euler), chi=np.asarray(ini["position"], float),
                          v=np.asarray(ini["velocity"], float))
    metrics, lines, runs, diagram = {}, [f"path: {path.name}; yaw sin t; true state fed back"], \
        {}, None
    engines = []  # (vehicle, engine, note) of each run
    for vehicle_name in _other_vehicles():
        # a continuous law (period 0) reads the state the law drives: the compiled core
        # shows all its outputs as one vector fed through from its input, which Drake
        # takes for an algebraic loop; the Python core shows the state as state
        vehicle = make_vehicle(vehicle_name, compiled=c["period"] > 0)
        body, model = vehicle.body, vehicle.model
        rank = input_rank(model, body)
        controller = cv_path_following(path, body=body, gains=gains,
                                       path_reference=speed_profile(profile), yaw=yaw,
                                       period=c["period"] or None, **tfl_integral(c))
        thrust = hover_thrust(body, euler)
        reach = "" if rank == 4 else (f"; its input map reaches rank {rank} of (u_t, tau) "
                                      f"({model.reachable}): the law's commands in the "
                                      "missing direction are not produced")
        try:
            loop, series, engine, note = fly_cv_loop(
                config, path, controller, x0, thrust, seed=seed, progress=progress,
                label=f"{name} ({vehicle_name})", vehicle=vehicle)
        except SimulationError as err:
            lines.append(f"{vehicle_name}: {err}{reach}")
            engines.append((vehicle_name, err.engine, err.engine_note))
            continue
        diagram = loop.diagram
        engines.append((vehicle_name, engine, note))
        d = path_distances(series["state"].block("x", "y", "z"), path)
        late = series["state"].t >= config["settle_time"]
        port, lower, upper, active = vehicle.actuator_limits()
        yaw_rms = profile_metrics(series, profile, config["settle_time"], yaw)["yaw_error_rms"]
        m = {"path_error_max": float(d[late].max()), "yaw_error_rms": yaw_rms,
             "saturation_fraction": saturation_fraction(series[port].data, lower, upper,
                                                        active),
             "input_rank": float(rank)}
        for key, value in m.items():
            metrics[f"{vehicle_name}_{key}"] = value
        lines.append(f"{vehicle_name}: path error after {config['settle_time']:g} s "
                     f"{m['path_error_max']:.3g} m, yaw error RMS {yaw_rms:.3g} rad, "
                     f"{100 * m['saturation_fraction']:.3g} % of samples saturated{reach}")
        runs[vehicle_name] = (series, d)
    figures = {"paths": _vehicles_figure(f"{name}: distance to the path", runs,
                                         config["settle_time"])}
    return ScenarioOutput(diagram=diagram, series={f"{v}_{k}": ts for v, (ser, _) in
                                                   runs.items() for k, ts in ser.items()},
                          metrics=metrics, sim_time_s=len(_other_vehicles()) *
                          config["duration"], figures=figures,
                          tables={"vehicles": "\n".join(lines)}, **engine_of_runs(engines))


def _vehicles_figure(title, runs, settle_time):
    def draw(ax, _series):
        for vehicle_name, (series, d) in runs.items():
            t = series["state"].t
            ax[0].semilogy(t, np.maximum(d, 1e-12), lw=1, label=vehicle_name)
            psi = series["extended"]["psi"]
            ax[1].plot(t, psi, lw=1, label=vehicle_name)
        if runs:
            t = next(iter(runs.values()))[0]["state"].t
            ax[1].plot(t, np.sin(t), "k--", lw=1, label="reference sin t")
        ax[0].set_ylabel("distance to the path [m]")
        ax[1].set_ylabel("yaw [rad]")
        for a in ax:
            a.legend(loc="upper right", fontsize=8)

    return stacked_figure(2, title, draw, sharex=False)


def _others_scene(config, series):
    bodies = []
    for vehicle in (v for v in _other_vehicles() if f"{v}_state" in series):
        kind, failed = vehicle_kind(vehicle)
        bodies.append(rigid_body_body(series, f"{vehicle}_state", kind, vehicle,
                                      failed_rotor=failed))
    return Scene(bodies, [curve_of_path(spline_path(config))]) if bodies else None


register(Scenario(
    name="cv-other-vehicles",
    summary="the spline of §4.5 flown by every C_V vehicle block under (4.23); one line per "
            "vehicle on what its input map cannot do",
    defaults=_other_defaults(), simulate=_run_others,
    ranges=CV_RANGES,
    metric_limits={f"{v}_path_error_max": 0.1 for v in _other_vehicles()},
    scene=_others_scene,
    thesis="beyond the thesis: §4.5's path for every vehicle of §2.3"))
