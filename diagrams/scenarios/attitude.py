"""Attitude scenarios of chapter 6 (§6.5-6.6): the class-C_R inner loop at 1 kHz.

Each runs a registered attitude law (`attitude.law`: "6.19", "6.23", "exact" with
`attitude.error_function`, see `cvdrake.controllers.law_names()`) with gains `attitude.K1`,
`attitude.K2` (a number, a diagonal or a symmetric positive definite 3x3 matrix) around a
vehicle block (`vehicle`, default the satellite) that reads the IMU (1 kHz, `noise.profile`
none or table-4.1, `noise.scale`) and holds its torque at `attitude.rate_hz`. The body
flown is `body` (m [kg], J [kg m^2] as a number, diagonal or 3x3; g, k_t, k_r) whatever the
vehicle; another vehicle than the satellite needs a body its actuators can carry (the
quadrotor's own: m = 1.65, J = [0.0347, 0.0347, 0.0605]); its own parameters are
`vehicle_params.<vehicle>.<field>` (the fields of its parameter class, e.g. the
quadrotor's arm `l` or `motor_time_constant`). Thrust is `thrust_fraction` times the
weight.

Metrics: `initial_attitude_error`, `final_attitude_error` (Lambda of the true attitude),
`settling_time` (s, first time after which Lambda stays below 0.01; the duration if it never
does, with `settled` = 0), `max_torque` (N m, largest commanded torque norm), `revolutions`
(turns made by R: the norm of the summed spatial rotation increments over 2 pi),
`steady_state_attitude_error` and `steady_state_attitude_error_max` (mean and max of Lambda
over the last 20 %). A run whose final (stabilisation) or steady-state (tracking) error
stays above 0.05 has not converged (status "diverged"); a body rate beyond 1000 rad/s stops
the run as diverged (a sampled loop made unstable by its gains, say K2 above 2 / T).

Rates the thesis prints ambiguously (ERRATA 19) are chosen to show its claims within the
horizon: the sinusoid has 170 deg amplitude at 0.5 rad/s (a period of 12.6 s), the flips
turn at 2.5 rad/s (50 rad: 7.96 revolutions of the reference in 20 s).
"""

from __future__ import annotations

import copy

import numpy as np

from cvdrake.controllers.attitude import LocalController
from cvdrake.so3 import exp
from cvdrake.diagrams.attitude import law_follows_choice
from cvdrake.diagrams.attitude_runs import (
    FLIPS_START,
    STABILIZATION_START,
    ATTITUDE_CHOICES,
    ATTITUDE_RANGES,
    CONVERGED_LAMBDA,
    attitude_defaults,
    attitude_figure,
    attitude_metrics,
    attitude_scene,
    build_attitude_run,
    euler_figure,
    fly_attitude_loop,
    lambda_series,
    registered_law,
)
from cvdrake.diagrams.metrics import estimation_metrics
from cvdrake.diagrams.monitor import body_rate_bound
from cvdrake.diagrams.plotting import stacked_axes
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, engine_of_runs, register
from cvdrake.diagrams.vehicles import body_follows_vehicle, config_vehicle_params

__all__ = ["det_D"]


def det_D(angle):
    """det D of (6.23) for a relative rotation of `angle` about e1 (Example 6.4.3), from the
    controller's own input matrix D = trace(E) I - E^T."""
    return float(np.linalg.det(LocalController.input_matrix(exp([angle, 0.0, 0.0]),
                                                            np.eye(3))))


def _det_figure(series):
    import matplotlib.pyplot as plt

    angles = np.linspace(0.0, 2 * np.pi, 721)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(np.degrees(angles), [det_D(a) for a in angles], "k")
    ax.plot(np.degrees(angles), 4 * np.cos(angles) * (1 + np.cos(angles)), "r:", lw=2,
            label="4 cos a (1 + cos a)")
    for a in (90, 180, 270):
        ax.axvline(a, color="gray", ls="--", lw=0.8)
    ax.axhline(0.0, color="gray", lw=0.8)
    ax.set_xlabel("rotation angle a of R_d^T R [deg]")
    ax.set_ylabel("det D")
    ax.set_title("Figure 6.2: det(trace(E) I - E^T) for Example 6.4.3; zero at Lambda = 2")
    ax.legend()
    fig.tight_layout()
    return fig


def _exact_vs_printed_scene(config, series):
    return attitude_scene(config, series, (("exact law", "exact_state", "exact_reference"),
                                   ("(6.19)", "printed_state", "printed_reference")))


_THESIS = {
    "attitude-stabilization": "§6.5.1, Figures 6.3-6.5",
    "attitude-sinusoid": "§6.5.2, Figures 6.6-6.8",
    "attitude-flips": "§6.5.3, Figures 6.9-6.11",
    "local-stabilization": "§6.6.1, Figure 6.12",
    "local-flips": "§6.6.2, Figures 6.13-6.14",
    "attitude-exact-vs-printed": "§6.4.1 against Example 6.4.2 and (6.19): ERRATA 14",
}


def _measured(config, series) -> dict:
    """A single run's metrics (module doc)."""
    return {**attitude_metrics(series, config["duration"]),
            **estimation_metrics(series, series["state"].t >= 0.8 * series["state"].t[-1])}


def _batched(name):
    """The scenario's runs of one config but their start (`_BATCH_KEYS`) as a batch
    (`cvdrake.diagrams.batch.BatchPlan`)."""
    def plan(config):
        from cvdrake.diagrams.batch import BatchPlan, KernelBatch

        built = build_attitude_run(config, registered_law(config), name)
        batch = KernelBatch(built.diagram, built.logs)
        return BatchPlan(batch, (body_rate_bound(),),
                         lambda run: batch.kernel.initial_state(built.start(run)), _measured)

    return plan


_BATCH_KEYS = ("initial.rotvec", "initial.omega")


def _scenario(name, summary, defaults, *, local=False, tracking=False):
    def run(config, *, seed=0, progress=None):
        built, series = fly_attitude_loop(config, label=name, seed=seed, progress=progress)
        figures = {"attitude_error": attitude_figure(f"{name}: attitude and rate errors"),
                   "euler_torques": euler_figure(f"{name}: Euler angles and torques")}
        if local:
            figures["det_D"] = _det_figure
        return ScenarioOutput(diagram=built.diagram, series=series, engine=built.engine,
                              engine_note=built.engine_note, metrics=_measured(config, series),
                              sim_time_s=config["duration"], figures=figures)

    limit = "steady_state_attitude_error_max" if tracking else "final_attitude_error"
    register(Scenario(name=name, summary=summary, defaults=defaults, simulate=run,
                      choices=ATTITUDE_CHOICES, ranges=ATTITUDE_RANGES,
                      metric_limits={limit: CONVERGED_LAMBDA},
                      dependent_defaults=(body_follows_vehicle, law_follows_choice),
                      check=config_vehicle_params,
                      scene=attitude_scene, thesis=_THESIS[name], batched=_batched(name),
                      batch_keys=_BATCH_KEYS))


_scenario("attitude-stabilization",
          "(6.19) brings the satellite upright from 179.94 deg (§6.5.1)",
          attitude_defaults(**STABILIZATION_START))
_scenario("attitude-sinusoid",
          "(6.19) tracks a 170 deg sinusoid about e1 from 90 deg pitch, through gimbal lock "
          "(§6.5.2)",
          attitude_defaults(duration=20.0, rotvec=[0.0, np.pi / 2, 0.0],
                    reference={"kind": "sinusoid"}), tracking=True)
_scenario("attitude-flips",
          "(6.19) tracks flips about e1 at 2.5 rad/s: 7.96 reference revolutions in 20 s "
          "(§6.5.3)",
          attitude_defaults(**FLIPS_START), tracking=True)
_scenario("local-stabilization",
          "(6.23) stabilises from Lambda = 1.6 (§6.6.1)",
          attitude_defaults(duration=10.0, law="6.23", reference={},
                    rotvec=list(np.radians([60.0, 30.0, 15.0]))), local=True)
_scenario("local-flips",
          "(6.23) tracks constant-rate flips from 60 deg roll (§6.6.2)",
          attitude_defaults(duration=20.0, law="6.23", rotvec=[np.radians(60.0), 0.0, 0.0],
                    reference={"kind": "flips"}), local=True, tracking=True)


# --- exact law against the printed closed form ------------------------------------------

def _exact_vs_printed(config, *, seed=0, progress=None):
    runs = {}
    for law in ("exact", "6.19"):
        runs[law] = fly_attitude_loop(copy.deepcopy(config), law=law, seed=seed, progress=progress,
                         label=f"attitude-exact-vs-printed ({law})")
    exact, printed = runs["exact"][1], runs["6.19"][1]
    m_exact = attitude_metrics(exact, config["duration"])
    m_printed = attitude_metrics(printed, config["duration"])
    series = {**{f"exact_{k}": v for k, v in exact.items()},
              **{f"printed_{k}": v for k, v in printed.items()}}
    lam_e, lam_p = lambda_series(exact), lambda_series(printed)
    metrics = {f"exact_{k}": v for k, v in m_exact.items()}
    metrics.update({f"printed_{k}": v for k, v in m_printed.items()})
    metrics["max_attitude_error_difference"] = float(np.max(np.abs(lam_e - lam_p)))
    metrics.update({k: m_exact[k] for k in ("initial_attitude_error", "final_attitude_error",
                                             "settling_time", "max_torque", "revolutions",
                                             "steady_state_attitude_error")})

    def figure(_series):
        fig, ax = stacked_axes(2, "Exact class-C_R law (f = log R_d^T R) against the printed "
                                  "(6.19)")
        t = exact["state"].t
        ax[0].plot(t, lam_e, label="exact law: f'' + K2 f' + K1 f = 0")
        ax[0].plot(printed["state"].t, lam_p, "--", label="(6.19): e_Omega' = -K1 f - K2 e_Omega")
        ax[0].set_ylabel("Lambda")
        ax[0].legend()
        ax[1].plot(t, np.linalg.norm(exact["torque"].data, axis=1), label="exact law")
        ax[1].plot(printed["torque"].t, np.linalg.norm(printed["torque"].data, axis=1), "--",
                   label="(6.19)")
        ax[1].set_ylabel("|torque| [N m]")
        ax[1].legend()
        fig.tight_layout()
        return fig

    return ScenarioOutput(diagram=runs["exact"][0].diagram, series=series, metrics=metrics,
                          **engine_of_runs((law, built.engine, built.engine_note)
                                           for law, (built, *_) in runs.items()),
                          sim_time_s=2 * config["duration"], figures={"exact_vs_printed": figure})


_exact_defaults = attitude_defaults(duration=8.0, law="exact", rotvec=[0.0, np.pi / 2, 0.0],
                            reference={"kind": "sinusoid"})
del _exact_defaults["attitude"]["law"]  # it runs both laws, with the exact law's gains
register(Scenario(
    name="attitude-exact-vs-printed",
    summary="the exact class-C_R law and the printed (6.19) from the same start (ERRATA 14)",
    defaults=_exact_defaults,
    simulate=_exact_vs_printed,
    choices=ATTITUDE_CHOICES,
    ranges=ATTITUDE_RANGES,
    dependent_defaults=body_follows_vehicle,
    metric_limits={"exact_steady_state_attitude_error_max": CONVERGED_LAMBDA,
                   "printed_steady_state_attitude_error_max": CONVERGED_LAMBDA},
    scene=_exact_vs_printed_scene,
    thesis=_THESIS["attitude-exact-vs-printed"],
))
