"""Run a scenario into a directory, read its log back and plot what you want from it: the
cascade's position error on the tracking circle, with and without Table 4.1 noise.

    python docs/examples/plot_a_result.py [OUT_DIR]

Writes position_error.png and prints the RMS errors after the settling time.
"""

import os
import sys

import numpy as np

from cvdrake import diagrams
from cvdrake.diagrams.timeseries import load_log


def position_error(log):
    """|chi - chi_d| per sample [m] from a cascade's log (state and trajectory channels)."""
    state, trajectory = log["state"], log["trajectory"]
    return state.t, np.linalg.norm(state.block("x", "y", "z")
                                   - trajectory.block("px", "py", "pz"), axis=1)


def main(out="results/plot_a_result"):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    rms = {}
    for profile in ("none", "table-4.1"):
        run_dir = os.path.join(out, profile)
        result = diagrams.run("cascade-tracking-circle", {"noise.profile": profile},
                              duration=10.0, out=run_dir)
        t, e = position_error(load_log(os.path.join(run_dir, "log.npz")))
        late = t >= result.config["settle_time"]
        rms[profile] = float(np.sqrt(np.mean(e[late] ** 2)))
        ax.semilogy(t, np.maximum(e, 1e-9), label=f"noise {profile}")
        print(f"noise {profile:>9}: position RMS after settling {1000 * rms[profile]:.2f} mm "
              f"(the scenario's own metric: {1000 * result.metrics['position_rms_error']:.2f} mm)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|chi - chi_d| [m]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "position_error.png"), dpi=90)
    return rms


if __name__ == "__main__":
    main(*sys.argv[1:])
