"""The analysis `lyapunov-attitude`: dV/dt on 10^4 sampled states: exact law, (6.19) with
scalar and anisotropic K1, the printed V (6.14)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("lyapunov-attitude", "dV/dt on 10^4 sampled states: exact law, (6.19) with scalar "
          "and anisotropic K1, the printed V (6.14)",
          thesis='Theorem 6.4.5, (6.14)-(6.15): ERRATA 15')
def _lyapunov_attitude():
    """dV/dt evaluated exactly (second-order jets in time through the law and V) on 10^4
    states sampled uniformly on SO(3) within Lambda < 2 sqrt 2, body and reference rates in
    balls: the exact law's V, (6.19)'s V with scalar and with anisotropic K1, and the printed
    V (6.14). Result per candidate: the fraction of states where dV/dt > 0, the largest
    dV/dt [1/s] and the smallest Lambda of a violation."""
    from cvdrake.analysis.lyapunov import check_attitude_candidate

    cases = {"exact (V = 1/2|f'|^2 + 1/2 f'K1 f)": ("exact", 9.0),
             "6.19 scalar k1 (V = k1/2|log E|^2 + 1/2|e_Omega|^2)": ("6.19", 9.0),
             "6.19 anisotropic K1 = diag(4, 9, 25)": ("6.19", np.diag([4.0, 9.0, 25.0])),
             "6.19 with the printed V (6.14)": ("6.19-printed", 9.0)}
    reports, result = {}, {"samples": 10000, "region": "Lambda(R, R_d) < 2 sqrt 2, |Omega| "
                           "< 2 rad/s, |Omega_d| < 1 rad/s, |u_d| < 1 rad/s^2", "cases": {}}
    for label, (name, K1) in cases.items():
        rep = check_attitude_candidate(name, K1=K1, K2=6.0, samples=10000)
        reports[label] = rep
        result["cases"][label] = rep.summary()

    def histograms():
        fig, axes = plt.subplots(len(reports), 1, figsize=(8, 2.4 * len(reports)))
        for ax, (label, rep) in zip(axes, reports.items()):
            ax.hist(rep.v_dot, bins=100, color="tab:blue")
            bad = rep.violations
            if bad.size:
                ax.hist(rep.v_dot[bad], bins=50, color="tab:red", label="violations")
                ax.legend(fontsize=8)
            ax.set_title(label, fontsize=9)
            ax.set_yscale("log")
            ax.set_ylabel("samples", fontsize=8)
        axes[-1].set_xlabel("dV/dt [rad^2/s^3]")
        fig.tight_layout()
        return fig

    def where():
        fig, ax = plt.subplots(figsize=(8, 4))
        for label, rep in reports.items():
            bad = rep.violations
            if bad.size:
                ax.plot(rep.lam[bad], rep.v_dot[bad], ".", ms=3, label=label)
        ax.set_xlabel("Lambda(R, R_d)")
        ax.set_ylabel("dV/dt > 0 [rad^2/s^3]")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
        ax.set_title("where the candidates fail")
        fig.tight_layout()
        return fig

    return result, {"lyapunov_histograms": histograms, "lyapunov_violations": where}
