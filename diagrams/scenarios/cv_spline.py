"""`cv-spline-profiles` (§4.5): the rigid body of §4.5 (m = 4.493 kg, J = diag(0.177, 0.177,
0.344)) on the spline (lambda, p(lambda), 3) (ERRATA 8: `cvdrake.paths.SPLINE_COEFFICIENTS`;
z down, so the path lies 3 m below the origin's plane) at the speed profile 1 m/s for
20 s, stopped for 20 s, -1 m/s after, the yaw following sin t, 60 s, with the model
error of §4.5: the controller's model has J 10 % and m 1 % larger than the body's.

Its keys and metrics: `cvdrake.diagrams.cv_runs`.
"""

from __future__ import annotations

import numpy as np

from cvdrake.controllers.cv import cv_path_following, speed_profile
from cvdrake.params import RigidBodyParams
from cvdrake.plants import rigid_body_state
from cvdrake.so3 import euler_to_rotation
from cvdrake.diagrams.cv import fly_cv_loop, hover_thrust
from cvdrake.diagrams.metrics import path_distances
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, curve_of_path, inertia_box, rigid_body_body
from cvdrake.diagrams.vehicles import body_from_table, model_error_bodies
from cvdrake.diagrams.cv_runs import (
    tfl_integral,
    CVSetup,
    CV_LIMITS,
    CV_RANGES,
    cv_batched,
    path_error_figure,
    profile_metrics,
    profile_of,
    spline_defaults,
    spline_path,
    yaw_of,
)


def _profiles_figure(title, profile, yaw):
    def draw(ax, series):
        tr, ext = series["transformed"], series["extended"]
        t = tr.t
        times = np.array([p[0] for p in profile])
        ref = np.array([profile[max(int(np.searchsorted(times, tt, side="right")) - 1, 0)][1]
                        for tt in t])
        ax[0].plot(t, tr["eta12"], "r", label="speed along the path eta12")
        ax[0].plot(t, ref, "g--", label="reference")
        ax[0].set_ylabel("speed [m/s]")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(t, ext["psi"], "r", label="yaw psi")
        ax[1].plot(t, [yaw(tt)[0] for tt in t], "g--", label="reference")
        ax[1].set_ylabel("yaw [rad]")
        ax[1].legend(loc="upper right", fontsize=8)

    return stacked_figure(2, title, draw)


def _spline_setup(config) -> CVSetup:
    path = spline_path(config)
    flown, model = model_error_bodies(RigidBodyParams(**body_from_table(config["body"])),
                                      config["model_error"])
    c = config["tfl"]
    controller = cv_path_following(
        path, body=model, gains={"transversal": c["k_transversal"],
                                 "tangential": c["k_tangential"], "yaw": c["k_yaw"]},
        path_reference=speed_profile(profile_of(config)), yaw=yaw_of(config),
        period=c["period"] or None, **tfl_integral(c))

    def start(config):
        ini = config["initial"]
        euler = np.radians(ini["euler_deg"])
        x0 = rigid_body_state(R=euler_to_rotation(euler), chi=np.asarray(ini["position"], float),
                              v=np.asarray(ini["velocity"], float))
        return x0, hover_thrust(flown, euler)

    return CVSetup(path, controller, {"body": flown}, start)


def _det_start(config, setup) -> float:
    """det D of the controller's model at the start of `config` (ERRATA 22)."""
    ini = config["initial"]
    start = np.concatenate([np.radians(ini["euler_deg"]), np.zeros(3), ini["position"],
                            ini["velocity"], [setup.start(config)[1], 0.0]])
    return float(np.linalg.det(setup.controller.tfl.decoupling_matrix(start)))


def _spline_metrics(config, setup, series) -> dict:
    distances = path_distances(series["state"].block("x", "y", "z"), setup.path)
    late = series["state"].t >= config["settle_time"]
    metrics = {"path_error_max": float(distances[late].max()) if late.any() else float("nan")}
    metrics.update(profile_metrics(series, profile_of(config), config["settle_time"],
                                   yaw_of(config)))
    metrics["det_D_start"] = _det_start(config, setup)
    metrics["relative_degree_sum"] = float(sum(setup.controller.tfl.relative_degree))
    return metrics


def _run_spline(config, *, seed=0, progress=None, name="cv-spline-profiles"):
    setup = _spline_setup(config)
    path, tfl = setup.path, setup.controller.tfl
    x0, thrust = setup.start(config)
    loop, series, engine, note = fly_cv_loop(config, path, setup.controller, x0, thrust, seed=seed,
                                      progress=progress, label=name, **setup.options)
    distances = path_distances(series["state"].block("x", "y", "z"), path)
    metrics = _spline_metrics(config, setup, series)
    table = "\n".join([
        f"path: {path.name}",
        f"virtual outputs: {', '.join(o.name for o in tfl.outputs)}",
        f"relative degree: {tfl.relative_degree} (sum {sum(tfl.relative_degree)} of "
        f"{len(tfl.form.x)} states; internal dynamics of dimension {tfl.internal_dimension})",
        f"det D at the start state: {metrics['det_D_start']:.6g} (the controller's model; "
        "proportional to x13^2 cos(phi) / cos(theta), no l^2: ERRATA 22)"])
    figures = {"profiles": _profiles_figure(f"{name}: speed and yaw (cf. Figure 4.2)",
                                            profile_of(config), yaw_of(config)),
               "path_error": path_error_figure(f"{name}: distance to the path", distances,
                                           config["settle_time"])}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures,
                          tables={"derivation": table}, engine=engine, engine_note=note)


def _spline_scene(config, series):
    return Scene([rigid_body_body(series, "state", "rigid-body", "rigid body (§4.5)",
                                  half_extents=inertia_box(RigidBodyParams().J))],
                 [curve_of_path(spline_path(config))], caption="the spline (cf. Figure 4.1)")


register(Scenario(
    name="cv-spline-profiles",
    summary="§4.5: the rigid body on a spline at 1 / 0 / -1 m/s, yaw sin t, 10 % / 1 % "
            "model error (controller (4.23))",
    defaults=spline_defaults(), simulate=_run_spline, ranges=CV_RANGES,
    metric_limits=CV_LIMITS, scene=_spline_scene, thesis="§4.5, Figures 4.1-4.2",
    batched=cv_batched(_spline_setup, _spline_metrics),
    batch_keys=("initial.position", "initial.euler_deg", "initial.velocity")))
