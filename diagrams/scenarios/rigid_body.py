"""Free rigid-body scenarios: conservation laws and the SO(3) state kept on SO(3).

* `rigid-body-tumble`: the thesis' rigid body (§4.5) tumbling torque-free at ~10 rad/s;
  energy, spatial angular momentum and `||R^T R - I||` over time.
* `free-body-flips`: the intermediate-axis (tennis-racket) instability: a body spun about its middle
  principal axis flips over and back while energy and momentum stay constant — the attitude
  travels across the whole of SO(3), through every Euler-angle singularity, with `R` exact.
  Metric `flips`: how often the middle axis b2 turned over relative to the momentum
  (`cvdrake.diagrams.metrics.axis_flips`).

Keys: `body` (m, J as a number, diagonal or 3x3 with the triangle inequality of a physical
inertia, g, k_t, k_r: the rotational drag k_r makes the body lose energy, so the drift
metrics then measure the drag), `initial.omega` (rad/s, not all zero: a body at rest has no
energy or momentum to conserve), `initial.rotvec`. A body rate beyond 1000 rad/s stops the
run as diverged.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cvdrake.compiled import compile_system
from cvdrake.params import RigidBodyParams
from cvdrake.plants import (
    RIGID_BODY_STATE,
    RIGID_BODY_STATE_NAMES,
    RigidBodyPlant,
    rigid_body_state,
)
from cvdrake.so3 import exp
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.vehicles import body_from_table, body_table
from cvdrake.diagrams.metrics import axis_flips, orthogonality_errors
from cvdrake.diagrams.monitor import MAX_BODY_RATE, body_rate_bound
from cvdrake.diagrams.plotting import stacked_axes, stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, inertia_box, rigid_body_body
from cvdrake.diagrams.simulation import IntegratorSettings, simulate_config
from cvdrake.diagrams.timeseries import Logs

__all__ = ["free_body_metrics"]

_RANGES = {"initial.omega": (-MAX_BODY_RATE, MAX_BODY_RATE)}


def _defaults(body: RigidBodyParams, omega, duration: float) -> dict:
    return {
        "duration": duration,
        "log_period": 0.01,
        "plant": "python",
        "body": body_table(body),
        "initial": {"omega": [float(w) for w in omega], "rotvec": [0.0, 0.0, 0.0]},
        "integrator": asdict(IntegratorSettings()),
    }


def _unpack(series, J):
    s = series["state"]
    R = s.data[:, RIGID_BODY_STATE["R"]].reshape(-1, 3, 3)
    Omega = s.data[:, RIGID_BODY_STATE["Omega"]]
    energy = 0.5 * np.einsum("ni,ij,nj->n", Omega, J, Omega)
    momentum = np.einsum("nij,jk,nk->ni", R, J, Omega)  # spatial: R J Omega
    ortho = orthogonality_errors(R)
    return s.t, R, Omega, energy, momentum, ortho


def free_body_metrics(series, J) -> dict:
    """energy_drift and momentum_drift (max relative change) and orthogonality_error (max
    ||R^T R - I||_F) over the logged run."""
    _, _, _, energy, momentum, ortho = _unpack(series, J)
    h0 = np.linalg.norm(momentum[0])
    return {
        "energy_drift": float(np.max(np.abs(energy - energy[0])) / energy[0]),
        "momentum_drift": float(np.max(np.linalg.norm(momentum - momentum[0], axis=1)) / h0),
        "orthogonality_error": float(np.max(ortho)),
    }


def _drift_figure(J, title):
    def draw(ax, series):
        t, _, _, energy, momentum, ortho = _unpack(series, J)
        tiny = 1e-18
        ax[0].semilogy(t, np.abs(energy - energy[0]) / energy[0] + tiny)
        ax[0].set_ylabel("|E - E0| / E0")
        h0 = np.linalg.norm(momentum[0])
        ax[1].semilogy(t, np.linalg.norm(momentum - momentum[0], axis=1) / h0 + tiny)
        ax[1].set_ylabel("|h - h0| / |h0|")
        ax[2].semilogy(t, ortho + tiny)
        ax[2].set_ylabel("||R^T R - I||_F")

    return stacked_figure(3, title, draw)


def _rates_figure(series):
    s = series["state"]
    fig, ax = stacked_axes(1, "Body angular velocity")
    for k in range(3):
        ax[0].plot(s.t, s[f"Omega{k + 1}"], label=f"Omega{k + 1}")
    ax[0].set_ylabel("rad/s")
    ax[0].legend(loc="upper right")
    fig.tight_layout()
    return fig


def _flip_figure(J):
    def make(series):
        t, R, _, _, momentum, _ = _unpack(series, J)
        h_dir = momentum / np.linalg.norm(momentum, axis=1, keepdims=True)
        fig, ax = stacked_axes(1, "Intermediate-axis flips: body axes along the momentum h")
        for k, name in enumerate(["b1", "b2 (middle axis)", "b3"]):
            ax[0].plot(t, np.einsum("ni,ni->n", R[:, :, k], h_dir), label=name)
        ax[0].set_ylabel("<b_i, h / |h|>")
        ax[0].set_ylim(-1.1, 1.1)
        ax[0].legend(loc="lower right")
        fig.tight_layout()
        return fig

    return make


def _scene(config, series):
    """The free body in space, drawn still at the origin (it falls freely: its attitude is
    the point) as the box of its inertia's proportions."""
    J = RigidBodyParams(**body_from_table(config["body"])).J
    return Scene([rigid_body_body(series, "state", "rigid-body", "free rigid body",
                                  pinned=True, half_extents=inertia_box(J))])


def _simulate_free_body(config, *, seed=0, progress=None, label=""):
    if not np.any(np.asarray(config["initial"]["omega"], dtype=float)):
        raise ConfigError("config key 'initial.omega': [0, 0, 0] leaves the free body at rest, "
                          "with no energy or momentum whose drift could be measured")
    try:
        params = RigidBodyParams(**body_from_table(config["body"]))
    except ValueError as err:
        raise ConfigError(f"config table 'body': {err}") from None
    plant = RigidBodyPlant(params)
    if config["plant"] == "compiled":
        plant = compile_system(plant)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("rigid_body", plant)
    torque_free = builder.AddNamedSystem("zero_input", ConstantVectorSource(np.zeros(4)))
    builder.Connect(torque_free.get_output_port(), plant.get_input_port(0))
    logs = Logs()
    logs.add(builder, "state", plant.get_output_port(0), RIGID_BODY_STATE_NAMES,
             period=config["log_period"])
    diagram = builder.Build()
    diagram.set_name(label)
    x0 = rigid_body_state(R=exp(config["initial"]["rotvec"]), Omega=config["initial"]["omega"])

    def initialize(context):
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)

    series = simulate_config(diagram, logs, config, initialize=initialize,
                             bounds=(body_rate_bound(),), seed=seed, label=label,
                             progress=progress)
    return diagram, series, params.J


def _tumble(config, *, seed=0, progress=None):
    diagram, series, J = _simulate_free_body(config, seed=seed, progress=progress,
                                             label="rigid-body-tumble")
    return ScenarioOutput(
        diagram=diagram,
        series=series,
        metrics=free_body_metrics(series, J),
        sim_time_s=config["duration"],
        figures={"drift": _drift_figure(J, "Torque-free rigid body: conservation and SO(3)"),
                 "body_rates": _rates_figure},
    )


def _free_body_flips(config, *, seed=0, progress=None):
    diagram, series, J = _simulate_free_body(config, seed=seed, progress=progress,
                                             label="free-body-flips")
    _, R, _, _, momentum, _ = _unpack(series, J)
    return ScenarioOutput(
        diagram=diagram,
        series=series,
        metrics={**free_body_metrics(series, J), "flips": float(axis_flips(R, momentum))},
        sim_time_s=config["duration"],
        figures={"flips": _flip_figure(J),
                 "drift": _drift_figure(J, "Flipping body: conservation and SO(3)"),
                 "body_rates": _rates_figure},
    )


register(Scenario(
    name="rigid-body-tumble",
    summary="torque-free tumble of the §4.5 rigid body at ~10 rad/s: energy, momentum, "
            "orthogonality drift",
    defaults=_defaults(RigidBodyParams(), [3.0, 9.0, 2.0], 20.0),
    simulate=_tumble,
    ranges=_RANGES,
    scene=_scene,
    thesis="§2.2: the model (2.3), (2.6) checked by its invariants",
))

register(Scenario(
    name="free-body-flips",
    summary="intermediate-axis flips of a free rigid body on SO(3), energy and momentum "
            "conserved to ~1e-11",
    defaults=_defaults(RigidBodyParams(J=np.diag([0.177, 0.25, 0.344])), [0.02, 6.0, 0.02],
                       30.0),
    simulate=_free_body_flips,
    ranges=_RANGES,
    scene=_scene,
    thesis="§2.2: the model (2.3), (2.6) checked by its invariants",
))
