"""The analysis `lyapunov-cascade`: the hover cascade: V = z^T P z (A^T P A - P = -I of its
period map), its decrease over one period on 10^4 sampled states, the largest sublevel set
without a violation and its extent."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("lyapunov-cascade", "the hover cascade: V = z^T P z (A^T P A - P = -I of its period "
          "map), its decrease over one period on 10^4 sampled states, the largest sublevel "
          "set without a violation and its extent",
          thesis='§8.2.2: the stability of the cascade system')
def _lyapunov_cascade():
    """V = z^T P z on the hover cascade's 70 reduced states, P from A^T P A - P = -I of its
    10 ms period map, stepped once through the nonlinear sampled loop from 10^4 states (on
    dask): c*, the largest V below which V decreases on every sample, the samples that do
    not decrease, and the extent of {V <= c*} in attitude [deg] and position [m]."""
    from cvdrake.analysis.cascade import cascade_lyapunov

    report = cascade_lyapunov(10000)
    V, dV = np.array(report.pop("V")), np.array(report.pop("dV"))
    report.pop("extent")

    def figure():
        fig, ax = plt.subplots(figsize=(8, 4.5))
        down = dV < 0
        ax.loglog(V[down], -dV[down], ".", ms=2, color="tab:green", label="V decreases")
        ax.loglog(V[~down], np.where(np.isfinite(dV[~down]), dV[~down], V[~down]), "x",
                  ms=3, color="tab:red", label="V does not decrease")
        ax.axvline(report["c_star"], color="k", ls="--", label=f"c* = {report['c_star']:.3g}")
        ax.set_xlabel("V(z) = z^T P z")
        ax.set_ylabel("|V(z+) - V(z)| over one 10 ms period")
        ax.set_title(f"hover cascade: {report['samples']} sampled states, "
                     f"{report['violations']} without decrease")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig

    return report, {"lyapunov_cascade": figure}
