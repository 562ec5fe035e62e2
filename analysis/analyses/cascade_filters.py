"""The analysis `cascade-filters`: the hover cascade closed on an attitude filter: period-map
eigenvalues against the filter-free ones and the filter's closed form, time scales, and the
complementary filter's gain sweep."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("cascade-filters", "the hover cascade closed on an attitude filter: period-map "
          "eigenvalues against the filter-free ones and the filter's closed form, time scales, "
          "and the complementary filter's gain sweep",
          thesis="beyond the thesis (§8.2.4): the controllers with a geometric filter")
def _cascade_filters():
    """The hover cascade of `cascade-hover` (k_x = k_v = 4, k1 = 100, k2 = 20) with the
    complementary filter (k_P = 100 1/s, k_I = 30 1/s^2) or the MEKF (Table 4.1 sensors,
    bias walk 1e-4 rad/s/sqrt(s), at its steady gain) between the IMU and the inner loop,
    linearised as its 10 ms period map; and the complementary filter's (k_P, k_I) swept
    across the closed-form boundary of its error dynamics, each point checked by its
    spectral radius and by a 3 s run from 0.2 m off hover with the bias estimate off by
    (0.01, -0.02, 0.015) rad/s. Result keys, per estimator (none, complementary, mekf):
    `spectral_radius` of the map; `eigenvalue_shift`, the largest move of a filter-free
    eigenvalue (|delta mu|); `filter_mode_error`, the largest distance of the filter's own
    eigenvalues in the map to the closed form (`error_modes`, or the MEKF's Riccati gain);
    `attitude_mode_rate`, `bias_mode_rate` [1/s], the filter modes' rates -ln|mu| / T. The
    sweep: `unstable_points` (k_P, k_I), `boundary_k_P` [1/s] at k_I = 30 and
    `boundary_k_I` [1/s^2] at k_P = 100 (closed form), `largest_mode_error` over the
    stable points (relative to max(1, |mu|)), `final_error_m` of the runs (stable,
    unstable: the largest and the smallest); then `spectra` and `sweep`, every number per
    estimator and per point (`sweep[i].predicted_radius`: the larger of the filter-free
    radius and the closed-form filter modes')."""
    from cvdrake.analysis.cascade import filter_gain_sweep, filter_spectra

    spectra = filter_spectra()
    equivalents = {k: spectra[k].pop("continuous_equivalents") for k in spectra}
    sweep = filter_gain_sweep()
    stable = [p for p in sweep if p["stable"]]
    lost = [p for p in sweep if not p["stable"]]
    filters = ("complementary", "mekf")
    result = {
        "spectral_radius": {k: spectra[k]["spectral_radius"] for k in spectra},
        "eigenvalue_shift": {k: spectra[k]["shift"] for k in filters},
        "filter_mode_error": {k: spectra[k]["prediction_error"] for k in filters},
        "attitude_mode_rate": {k: spectra[k]["attitude_mode_rate"] for k in filters},
        "bias_mode_rate": {k: spectra[k]["bias_mode_rate"] for k in filters},
        "unstable_points": "; ".join(f"({p['k_P']:g}, {p['k_I']:g})" for p in lost),
        "boundary_k_P": next(p["boundary_k_P"] for p in sweep if p["k_I"] == 30.0),
        "boundary_k_I": next(p["boundary_k_I"] for p in sweep if p["k_P"] == 100.0),
        "largest_mode_error": max(p["mode_error"] for p in stable),
        "final_error_m": {"stable_largest": max(p["final_error_m"] for p in stable),
                          "unstable_smallest": min(p["final_error_m"] for p in lost)},
        "spectra": spectra, "sweep": sweep}

    def eigen_map():
        kinds = (("none", "x", "no filter"), ("complementary", "+", "complementary"),
                 ("mekf", "1", "MEKF"))
        fig, ax = plt.subplots(figsize=(7, 5))
        inset = ax.inset_axes([0.08, 0.55, 0.35, 0.35])
        for kind, marker, label in kinds:
            s = equivalents[kind]
            ax.plot(s.real, s.imag, marker, ms=9, label=label)
            inset.plot(s.real, s.imag, marker, ms=8)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-130, 5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.set_title("hover cascade with an attitude filter: log(mu) / T")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
        inset.set_xlim(-3, 0.1)
        inset.set_ylim(-1.5, 1.5)
        inset.set_title("slowest modes (bias estimation near 0)", fontsize=8)
        inset.grid(alpha=0.3)
        return fig

    def sweep_figure():
        fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
        for a, fixed, value, free, label in (
                (ax[0], "k_I", 30.0, "k_P", "k_P [1/s] at k_I = 30 1/s^2"),
                (ax[1], "k_P", 100.0, "k_I", "k_I [1/s^2] at k_P = 100 1/s")):
            line = [p for p in sweep if p[fixed] == value]
            x = [p[free] for p in line]
            rate = [np.log(p["spectral_radius"]) / 0.01 for p in line]
            a.plot(x, rate, "o", label="period map (AutoDiffXd)")
            a.plot(x, [np.log(p["predicted_radius"]) / 0.01 for p in line], "k+", ms=12,
                   label="closed form: the filter-free radius or\nthe filter's modes, the larger")
            edge = line[0]["boundary_" + free]
            a.axvline(edge, color="r", ls="--", label=f"boundary {free} = {edge:.4g}")
            a.axhline(0.0, color="k", lw=0.5)
            a.set_xscale("log")
            a.set_yscale("symlog", linthresh=0.01)
            a.set_ylim(top=3.0 * max(max(rate), 0.01))  # the unstable points inside
            a.set_xlabel(label)
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8, loc="upper left")
        ax[0].set_ylabel("slowest mode's growth rate ln(rho) / T [1/s]\n(rho: spectral radius, "
                         "T = 10 ms; > 0: lost)")
        fig.suptitle("complementary filter gains: where the hover cascade is lost")
        fig.tight_layout()
        return fig

    return result, {"filter_eigenvalues": eigen_map, "filter_gain_sweep": sweep_figure}
