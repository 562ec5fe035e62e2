"""Chapter-5 experiments: path following on three rotors (controller (5.11),
`cvdrake.controllers.fault_tolerant`).

* `fault-tolerant-path` (§5.7): the quadrotor with rotor 2 off on the curve (lambda,
  cos lambda, sin lambda + 3) (ERRATA 9; z down: the curve lies 2-4 m below the origin's
  plane) at 0.3 m/s from the printed start (0, 0.9, 0), 3 m above the curve. `actuators`:
  "ideal" (the default: the rigid body with the drag of (5.2) driven through the failed
  rotor's input map, no rotor limits, the thesis' setting) or "rotors" (the
  `quadrotor-3rotor` block: allocation on the three working rotors, pwm map capped at 160,
  first-order motors; its states from the IMU and the IPS with `measurement=sensors`).

What the law asks of the rotors (measured, README): the two beside the failed one carry
m g / 2 each, so the vehicle flies at 1.2 kg (the project's quadrotor without its 0.45 kg
payload: 5.9 N of the 8.09 N cap; at 1.65 kg they would sit at the cap). The opposite one
holds the roll torque l f4, which the exact law keeps at 0 on average and drives both ways
about it (some +-7 mN on the path, -0.6 N in the transient from 5 cm off): the law needs a
reversible rotor (`rotors.reversible`, `cvdrake.params.QuadrotorParams`); on one-way rotors
it loses the roll axis and the run stops. The spin at ~19 rad/s also turns a motor lag
into a phase error of the torques: the loop holds with motors of 7.5 ms (5 ms by
default, a speed-controlled ESC) and diverges from 10 ms on (the project's quadrotor has
20 ms). The transient from the printed start asks some 350 N of the rotors: on the rotor
block start within centimetres of the path (`initial.position`).

Keys: `path.domain` (of lambda; the run must stay inside it), `path.speed` [m/s], `initial`
(`position` [m]; level, at rest, hover thrust; `spin`: "rest" or "steady", spinning at d m
g / k_r already), `actuators`, `rotors` (the quadrotor's own numbers,
`cvdrake.diagrams.vehicles.FAULT_TOLERANT_ROTORS`: `l`, `d` [m] (also the law's input map),
the pwm map, `pwm_cap`, `motor_speed_per_pwm`, `reversible`, `motor_time_constant` [s]; the
rotor block's; kernel data, so another value compiles nothing), `body` (`m` [kg], `J` [kg
m^2], `g` [m/s^2], drag `k_t` [N s/m], `k_r` [N m s/rad]: the vehicle's and the
controller's model's, `cvdrake.diagrams.vehicles.fault_tolerant_body`), `noise` (`profile`
none or table-4.1, `scale`; with `measurement=sensors`), `measurement` ("state" or
"sensors", the rotors only), `tfl` (`period` [s], 0: continuous; gains
`k_transversal` (4), `k_tangential` (4, k1 = 0)), `settle_time` [s], `engine` (as chapter
4's: `cvdrake.diagrams.cv_runs`).

The logs carry the channel ``internal`` (mu1 = psi, mu2, the yaw rate psi'). Metrics
(after `settle_time` unless said): `path_error_max` (m), `speed_error_rms` (m/s,
eta2 against the speed), `yaw_rate_max` (rad/s, |psi'| over the whole run),
`yaw_rate_final` (the mean of psi' over the last second), `yaw_rate_predicted` (the level
hover's d m g / k_r, Lemma 5.6.1), `mu2_max` (|mu2| over the whole run, ERRATA 7),
`rotor_force_min`,
`rotor_force_max` (N, the two rotors beside the failed one after `settle_time`; "ideal":
the forces the allocation asks for), `opposite_rotor_force_min`, `..._max` (N, the rotor
opposite it), `rotor_force_peak` (N, the largest |force| over the whole run: the
transient's demand), `saturation_fraction` (rotors only, the whole run). The run's
`feasible` compares the working rotors' demand with the forces of the pwm range ("ideal":
the transient's peak is beyond the cap) or, on the rotor block, says how often their pwm sat
at a limit (`cvdrake.diagrams.metrics.Feasibility`). A run stops where
the law is singular (thrust 0, pitch beyond 85 deg), diverges farther than 10 m from the
path or faster than 20 m/s, and ends as diverged when `path_error_max` exceeds 0.1 m.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from cvdrake.controllers.cv import speed_profile
from cvdrake.controllers.fault_tolerant import (
    BESIDE_FAILED,
    FAILED_ROTOR,
    OPPOSITE_FAILED,
    FT_GAINS,
    FT_TRANSFORMED_NAMES,
    FT_W_NAMES,
    fault_tolerant_path_following,
    ft_input_map,
    internal_states,
    steady_yaw_rate,
)
from cvdrake.paths import Path
from cvdrake.plants import RIGID_BODY_STATE, rigid_body_state
from cvdrake.scalar import cos, sin
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.cv import fly_cv_loop, hover_thrust
from cvdrake.diagrams.plotting import stacked_figure
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput, register
from cvdrake.diagrams.scene import Scene, curve_of_path, rigid_body_body
from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR
from cvdrake.diagrams.metrics import path_distances
from cvdrake.diagrams.vehicles import (
    FAULT_TOLERANT_ROTORS,
    fault_tolerant_body,
    fault_tolerant_quadrotor,
    working_rotor_saturation,
)

__all__ = ["internal_series", "working_rotor_forces"]

_LIMITS = {"path_error_max": 0.1}
# the fast engine's RK4 steps per 1 ms sample: the transient from 3 m off asks some 350 N
# of the rotors, and one step per sample leaves 1e-7 rad against the reference, four 4e-10
_SUBSTEPS = 4


def _defaults():
    return {
        "duration": 60.0,
        "log_period": 0.01,
        "engine": "fast",
        "path": {"domain": [-5.0, 30.0], "speed": 0.3},
        "initial": {"position": [0.0, 0.9, 0.0], "spin": "rest"},
        "actuators": "ideal",
        "rotors": dict(FAULT_TOLERANT_ROTORS),
        "body": fault_tolerant_body(),
        "noise": {"profile": "none", "scale": 1.0},
        "measurement": "state",
        "tfl": {"period": 0.001, "k_transversal": list(FT_GAINS["transversal"]),
                       "k_tangential": list(FT_GAINS["tangential"])},
        "settle_time": 20.0,
        "integrator": asdict(SAMPLED_LOOP_INTEGRATOR),
    }


_CHOICES = {"actuators": ["ideal", "rotors"],
            "noise.profile": ["none", "table-4.1"], "measurement": ["state", "sensors"],
            "initial.spin": ["rest", "steady"]}
_RANGES = {
    "path.speed": (-5.0, 5.0),
    "tfl.period": (0.0, 0.1),
    "tfl.k_transversal": (0.0, 1e8), "tfl.k_tangential": (0.0, 1e8),
}


def internal_series(series, quad, body):
    """The internal dynamics as a logged channel: mu1 = psi [rad], mu2 (ERRATA 7) and the
    yaw rate mu1' = psi' [rad/s], per sample of the true state (not the measured one the
    law reads)."""
    from cvdrake.diagrams.metrics import euler_degrees, rotations, yaw_rates
    from cvdrake.diagrams.timeseries import Series

    state = series["state"]
    R, Omega = rotations(state), state.data[:, RIGID_BODY_STATE["Omega"]]
    angles_rates = np.column_stack([np.radians(euler_degrees(R)), Omega])
    mu = internal_states(angles_rates, quad, body)
    return Series(state.t, np.column_stack([mu, yaw_rates(R, Omega)]),
                  ["mu1", "mu2", "yaw_rate"])


def working_rotor_forces(series, quad):
    """(N, 3) forces [N] the working rotors are asked for: the allocation of the logged
    (u_t, tau_q, tau_r) (the ideal truth has no rotors of its own)."""
    from cvdrake.vehicles import vehicle_spec

    model = vehicle_spec("quadrotor-3rotor").build(quad, failed=FAILED_ROTOR,
                                                   free_axis="tau_x")
    u = series["thrust_torque"].data
    return np.array([model.allocate(row) for row in u])


def _path(config):
    lo, hi = config["path"]["domain"]
    if not lo < hi:
        raise ConfigError(f"config key 'path.domain': need lo < hi, got {[lo, hi]}")
    return Path.graph(cos, lambda q: sin(q) + 3.0, (lo, hi),
                      name="§5.7: (lambda, cos lambda, sin lambda + 3)")


def _run(config, *, seed=0, progress=None, name="fault-tolerant-path"):
    from cvdrake.sensors import NoiseProfile
    from cvdrake.diagrams.vehicles import make_vehicle

    path = _path(config)
    quad = fault_tolerant_quadrotor(config)
    body = quad.body
    rotors = config["actuators"] == "rotors"
    if config["measurement"] == "sensors" and not rotors:
        raise ConfigError("config key 'measurement': the sensors are the rotor block's; "
                          "set actuators=rotors")
    c = config["tfl"]
    controller = fault_tolerant_path_following(
        path, quad=quad, body=body,
        gains={"transversal": c["k_transversal"], "tangential": c["k_tangential"]},
        path_reference=speed_profile([(0.0, config["path"]["speed"])]),
        period=c["period"] or None)
    options = {"input_map": ft_input_map(quad),
               "names": (FT_TRANSFORMED_NAMES, list(FT_W_NAMES)),
               "substeps": _SUBSTEPS}
    if rotors:
        noise = NoiseProfile(config["noise"]["profile"], config["noise"]["scale"])
        options["vehicle"] = make_vehicle("quadrotor-3rotor", quad, noise=noise, compiled=True,
                                          failed=FAILED_ROTOR, free_axis="tau_x")
        options["measurement"] = config["measurement"]
    else:
        options["body"] = body
    spin = steady_yaw_rate(quad, body) if config["initial"]["spin"] == "steady" else 0.0
    x0 = rigid_body_state(Omega=[0.0, 0.0, spin],
                          chi=np.asarray(config["initial"]["position"], float))
    loop, series, engine, note = fly_cv_loop(config, path, controller, x0,
                                      hover_thrust(body, [0.0, 0.0]), seed=seed,
                                      progress=progress, label=name, **options)
    series["internal"] = internal_series(series, quad, body)
    metrics = _metrics(series, path, quad, body, config, rotors)
    figures = {"speed": _speed_figure(f"{name}: speed along the path (cf. Figure 5.2)",
                                      config["path"]["speed"]),
               "yaw_rate": _yaw_figure(f"{name}: yaw rate mu1' and mu2 (cf. Figure 5.3)",
                                       metrics["yaw_rate_predicted"])}
    return ScenarioOutput(diagram=loop.diagram, series=series, metrics=metrics,
                          sim_time_s=config["duration"], figures=figures, engine=engine,
                          engine_note=note, feasibility=_feasibility(series, quad, metrics))


def _feasibility(series, quad, metrics):
    """The rotor block: how often its pwm sat at a limit; ideal actuators: the working
    rotors' demand against the forces the pwm range gives."""
    from cvdrake.diagrams.metrics import demand_feasibility, limit_feasibility

    if "saturation_fraction" in metrics:
        return limit_feasibility(metrics["saturation_fraction"], "rotors")
    return demand_feasibility(working_rotor_forces(series, quad), quad.min_rotor_force(),
                              quad.max_rotor_force(), "rotor", "N")


def _metrics(series, path, quad, body, config, rotors):
    t = series["state"].t
    late = t >= config["settle_time"]
    d = path_distances(series["state"].block("x", "y", "z"), path)
    speed = series["transformed"]["eta2"]
    internal = series["internal"]
    rate, mu2 = internal["yaw_rate"], internal["mu2"]
    last = t >= t[-1] - 1.0
    beside = [k - 1 for k in BESIDE_FAILED]
    opposite = OPPOSITE_FAILED - 1
    if rotors:
        forces = series["rotor_forces"].data
        saturation = {"saturation_fraction": working_rotor_saturation(
            series["pwm"].data, quad)}
    else:
        working = [i for i in range(4) if i != FAILED_ROTOR - 1]
        forces = np.zeros((len(t), 4))
        forces[:, working] = working_rotor_forces(series, quad)
        saturation = {}
    m = {"path_error_max": float(d[late].max()) if late.any() else float("nan"),
         "speed_error_rms": float(np.sqrt(np.mean(
             (speed[late] - config["path"]["speed"]) ** 2)))
         if late.any() else float("nan"),
         "yaw_rate_max": float(np.max(np.abs(rate))),
         "yaw_rate_final": float(np.mean(rate[last])),
         "yaw_rate_predicted": steady_yaw_rate(quad, body),
         "mu2_max": float(np.max(np.abs(mu2)))}
    for name, columns in (("rotor_force", beside), ("opposite_rotor_force", [opposite])):
        late_forces = forces[late][:, columns]
        m[f"{name}_min"] = float(late_forces.min()) if late.any() else float("nan")
        m[f"{name}_max"] = float(late_forces.max()) if late.any() else float("nan")
    m["rotor_force_peak"] = float(np.abs(forces).max())
    m.update(saturation)
    return m


def _speed_figure(title, speed):
    def draw(ax, series):
        tr = series["transformed"]
        ax[0].plot(tr.t, tr["eta2"], "r", label="speed along the path eta2")
        ax[0].axhline(speed, color="g", ls="--", label=f"desired {speed:g} m/s")
        ax[0].set_ylabel("speed [m/s]")
        ax[0].legend(loc="lower right", fontsize=8)

    return stacked_figure(1, title, draw)


def _yaw_figure(title, predicted):
    def draw(ax, series):
        internal = series["internal"]
        t = internal.t
        ax[0].plot(t, internal["yaw_rate"], "r", label="yaw rate mu1' = psi'")
        ax[0].axhline(predicted, color="k", ls=":", label=f"d m g / k_r = {predicted:.3g}")
        ax[0].set_ylabel("psi' [rad/s]")
        ax[0].legend(loc="lower right", fontsize=8)
        ax[1].plot(t, internal["mu2"], "b", label="mu2 = x4 / Jz + l x6 / (2 Jx d)")
        ax[1].set_ylabel("mu2 [1/(kg m^2 s)]")
        ax[1].legend(loc="lower right", fontsize=8)

    return stacked_figure(2, title, draw)


def _scene(config, series):
    return Scene([rigid_body_body(series, "state", "quadrotor", "quadrotor",
                                  failed_rotor=FAILED_ROTOR)], [curve_of_path(_path(config))],
                 caption="the path on three rotors (cf. Figure 5.1)")


register(Scenario(
    name="fault-tolerant-path",
    summary="§5.7: the quadrotor with rotor 2 off follows (l, cos l, sin l + 3) at 0.3 m/s "
            "under (5.11), spinning at a bounded yaw rate",
    defaults=_defaults(), simulate=_run, choices=_CHOICES, ranges=_RANGES,
    metric_limits=_LIMITS, scene=_scene, thesis="§5.7, Figures 5.1-5.3"))
