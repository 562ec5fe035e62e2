"""The analysis `region-of-attraction-6.23`: (6.23) from rest at 300 sampled attitudes:
converged or not, against the claimed Lambda < 2."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("region-of-attraction-6.23", "(6.23) from rest at 300 sampled attitudes: converged "
          "or not, against the claimed Lambda < 2",
          thesis='§6.6, Example 6.4.3: the claimed region of attraction Lambda < 2')
def _roa():
    """(6.23) from rest at 300 attitudes sampled on SO(3) (none within 0.01 of the singular set
    Lambda = 2), each run until it converges or fails, on the campaigns' dask engine: the
    verdicts, the largest converging and the smallest failing Lambda."""
    from cvdrake.analysis.lyapunov import region_of_attraction

    runs = region_of_attraction(samples=300)
    lam = np.array([r[0] for r in runs])
    ok = np.array([r[1] for r in runs])
    result = {"samples": len(runs),
              "largest_converged_lambda": float(lam[ok].max()) if ok.any() else None,
              "smallest_failed_lambda": float(lam[~ok].min()) if (~ok).any() else None,
              "converged_below_2": float(np.mean(ok[lam < 2])),
              "converged_above_2": float(np.mean(ok[lam >= 2])) if (lam >= 2).any() else None}

    def figure():
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(lam[ok], np.ones(ok.sum()), "g|", ms=20, label="converged")
        ax.plot(lam[~ok], np.zeros((~ok).sum()), "r|", ms=20, label="not converged")
        ax.axvline(2.0, color="k", ls="--", label="Lambda = 2")
        ax.set_yticks([0, 1])
        ax.set_yticklabels(["no", "yes"])
        ax.set_xlabel("Lambda(R(0), R_d)")
        ax.legend(fontsize=8)
        ax.set_title("(6.23): region of attraction by simulation")
        fig.tight_layout()
        return fig

    return result, {"region_of_attraction": figure}
