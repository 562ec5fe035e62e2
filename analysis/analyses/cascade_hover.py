"""The analysis `cascade-hover`: the quadrotor cascade at hover: period-map eigenvalues, time
scales, and the outer-loop bandwidth sweep (with and without Omega_d terms)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("cascade-hover", "the quadrotor cascade at hover: period-map eigenvalues, time "
          "scales, and the outer-loop bandwidth sweep (with and without Omega_d terms)",
          thesis='§7 and §8.2.2: the inner loop "three to five times faster" than the outer')
def _cascade_hover():
    """The quadrotor cascade (motors, (6.19) at 1 kHz, the outer loop at 100 Hz) at hover,
    linearised as its 10 ms period map on AutoDiffXd: the multipliers and their continuous
    equivalents log(mu) / T [1/s], the slowest time scales of the loops [s] and their ratio,
    and the sweep of the outer bandwidth against the inner (with and without the Omega_d
    terms): where stability is lost, where convergence is fastest."""
    from cvdrake.analysis.cascade import bandwidth_sweep, cascade_spectrum

    nominal = cascade_spectrum(2.0, 10.0)  # the scenarios' gains: k_x = k_v = 4, k1 = 100
    slowest = nominal["slowest"][0]
    sweeps = {}
    for label, omega_terms in (("with Omega_d terms", True), ("without Omega_d terms", False)):
        points, lost = bandwidth_sweep(omega_terms=omega_terms)
        sweeps[label] = {"points": points, "largest_unstable_ratio": lost,
                         "smallest_stable_ratio": min(p["ratio"] for p in points
                                                      if p["stable"])}
    result = {
        "nominal": {"spectral_radius": nominal["spectral_radius"],
                    "stable": nominal["stable"],
                    "slowest_modes": nominal["slowest"],
                    "outer_time_constant_s": float(-1.0 / slowest.real),
                    "inner_time_constant_s": 0.1,
                    "time_scale_ratio": float(-1.0 / slowest.real / 0.1)},
        "sweeps": sweeps,
        "rule": "§7.1, Remark 7.1.1: the inner loop three to five times faster than the outer"}

    def eigen_map():
        s = nominal["continuous_equivalents"]
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(s.real, s.imag, "x")
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-120, 5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.set_title("hover cascade (k_x = k_v = 4, k1 = 100, k2 = 20): log(mu) / T")
        ax.grid(alpha=0.3)
        return fig

    def sweep_figure():
        fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
        for label, sweep in sweeps.items():
            r = [p["ratio"] for p in sweep["points"]]
            ax[0].plot(r, [p["spectral_radius"] for p in sweep["points"]], "o-", label=label)
            err = [min(p.get("final_error_m", np.nan), 10.0) for p in sweep["points"]]
            ax[1].semilogy(r, np.maximum(err, 1e-12), "o-", label=label)
        ax[0].axhline(1.0, color="k", ls="--")
        ax[0].set_ylabel("spectral radius of the\n10 ms period map")
        ax[1].set_ylabel("position error after 12 s\nfrom 0.2 m [m]")
        ax[1].set_xlabel("time-scale ratio w_inner / w_outer")
        for a in ax:
            a.axvspan(3, 5, color="g", alpha=0.1)
            a.legend(fontsize=8)
            a.grid(alpha=0.3)
        ax[0].set_title("the three-to-five rule, measured")
        fig.tight_layout()
        return fig

    return result, {"cascade_eigenvalues": eigen_map, "bandwidth_sweep": sweep_figure}


