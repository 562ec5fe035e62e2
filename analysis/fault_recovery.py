"""A rotor failing in flight over many seeds: `rotor-failure-in-flight` (its defaults: Table
4.1 noise, rotor 2 failing at 5 s) once per seed, every run's metrics, the worst over the
seeds, and whether each run met the claims: caught, never outside the 0.5 m tube, back
within `recovery_radius` of the path within 5 s of the switch.
"""

from __future__ import annotations

import numpy as np

__all__ = ["seed_study", "distance_figure", "WORST_IS_LARGEST", "SCENARIO"]

SCENARIO = "rotor-failure-in-flight"
# the metrics whose worst case is the largest over the seeds (the rest: reported per seed)
WORST_IS_LARGEST = ("detection_delay", "switch_delay", "residual_max_before_failure",
                    "max_deviation_after_failure", "altitude_loss", "recovery_time",
                    "path_error_rms_after_recovery", "speed_error_rms_after_recovery",
                    "yaw_rate_max", "rotor_force_max")


def seed_study(seeds=range(10), overrides=None, duration=15.0):
    """Run the scenario with `overrides` for `duration` [s] once per seed. Returns a dict:
    `runs` (per seed: seed, status, reason, metrics), `worst` (metric -> the largest over
    the finished runs, for `WORST_IS_LARGEST`), `all_ok` (every run finished within the
    scenario's limits: the tube and the recovery time), and `distances` (per seed the
    logged (t, distance to the path) arrays, for a figure)."""
    from cvdrake import diagrams
    from cvdrake.diagrams.simulation import SimulationError

    runs, distances = [], {}
    for seed in seeds:
        try:
            result = diagrams.run(SCENARIO, dict(overrides or {}), duration=duration,
                                  seed=int(seed), progress=False)
        except SimulationError as err:
            result = err.result
        runs.append({"seed": int(seed), "status": result.status, "reason": result.reason,
                     "metrics": dict(result.metrics)})
        series = result.series.get("path_distance")
        if series is not None:
            distances[int(seed)] = (series.t, series["distance"])
    finished = [r["metrics"] for r in runs if r["metrics"]]
    worst = {key: float(max(m[key] for m in finished)) for key in WORST_IS_LARGEST
             if finished}
    return {"runs": runs, "worst": worst,
            "all_ok": all(r["status"] == "ok" for r in runs), "distances": distances}


def distance_figure(study, title):
    """Every seed's distance to the path against time (log scale), the tube and the
    scenario's recovery radius marked."""
    import matplotlib.pyplot as plt

    from cvdrake.diagrams.scenarios import get_scenario
    from cvdrake.diagrams.scenarios.rotor_failure import TUBE

    radius = get_scenario(SCENARIO).defaults["recovery_radius"]

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for seed, (t, d) in study["distances"].items():
        ax.semilogy(t, np.maximum(d, 1e-7), lw=0.8, label=f"seed {seed}")
    ax.axhline(TUBE, color="k", lw=0.8, label=f"tube {TUBE:g} m")
    ax.axhline(radius, color="g", ls="--", lw=0.8, label=f"recovered: {radius:g} m")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to the path [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="lower right")
    fig.tight_layout()
    return fig
