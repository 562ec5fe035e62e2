"""Recipe: add an analysis. Put this file in `analysis/analyses/` (every module of
`cvdrake.analysis.analyses` is imported before the registry's first look-up): `cvdrake
analyze designed-roots --out DIR` then computes it, writes its figure and `result.json`, and
prints its headline numbers."""

import numpy as np

from cvdrake.analysis.attitude import attitude_eigenvalues, designed_roots
from cvdrake.analysis.catalogue import analysis


@analysis("designed-roots", "(6.19) linearised at R = R_d for K1 = 4, 9, 16 (K2 = 6): its "
          "eigenvalues against the roots of s^2 + K2 s + K1",
          thesis="Theorem 6.4.5: the designed error dynamics")
def designed_roots_analysis():
    """Per K1, the largest distance between the linearised loop's eigenvalues [1/s] and
    their nearest designed roots, and the slowest root's time constant [s]."""
    gains = [4.0, 9.0, 16.0]
    result = {"K2": 6.0, "K1": gains, "largest_error": [], "slowest_time_constant_s": []}
    for K1 in gains:
        ev, _ = attitude_eigenvalues("6.19", K1=K1, K2=6.0)
        roots = designed_roots(K1, 6.0)
        # each eigenvalue's distance to its nearest designed root (repeated roots: the
        # numerical eigenvalues of one value come in any order)
        result["largest_error"].append(float(max(np.min(np.abs(e - roots)) for e in ev)))
        result["slowest_time_constant_s"].append(float(-1.0 / np.max(roots.real)))

    def figure():
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(gains, result["slowest_time_constant_s"], "o-")
        ax.set_xlabel("K1 [1/s^2]")
        ax.set_ylabel("slowest time constant [s]")
        ax.set_title("(6.19), K2 = 6: the linearised loop's slowest mode")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig

    return result, {"designed_roots": figure}
