"""The analysis `attitude-eigenvalues`: exact C_R, (6.19), (6.23) linearised at R = R_d:
eigenvalues against the roots of s^2 + k2 s + k1 per axis."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis

_GAINS = {"K1": [9.0, 16.0, 4.0], "K2": [6.0, 5.0, 3.0]}


@analysis("attitude-eigenvalues", "exact C_R, (6.19), (6.23) linearised at R = R_d: "
          "eigenvalues against the roots of s^2 + k2 s + k1 per axis",
          thesis="Theorem 6.4.5 and (6.12): the designed error dynamics f'' + K2 f' + K1 f = 0")
def _attitude_eigenvalues():
    """Linearise the closed attitude loop of each law (the exact C_R law with Example 6.4.2,
    (6.19), (6.23)) at R = R_d, Omega = Omega_d by AutoDiffXd on the tangent space of SO(3),
    K1 = diag(9, 16, 4), K2 = diag(6, 5, 3). Result per law: the eigenvalues [1/s] (re, im),
    the modes and `max_error_to_designed` [1/s], the largest distance to the roots of
    s^2 + k2 s + k1 per axis (`designed_roots`)."""
    from cvdrake.analysis.attitude import attitude_eigenvalues, designed_roots
    from cvdrake.analysis.linearize import modes

    K1, K2 = np.diag(_GAINS["K1"]), np.diag(_GAINS["K2"])
    roots = designed_roots(K1, K2)
    result = {"gains": _GAINS, "designed_roots": roots, "laws": {}}
    evs = {}
    for law in ("exact", "6.19", "6.23"):
        ev, _ = attitude_eigenvalues(law, K1=K1, K2=K2)
        evs[law] = ev
        result["laws"][law] = {
            "eigenvalues": ev,
            "max_error_to_designed": float(np.max(np.abs(ev - roots))),
            "modes": [{"eigenvalue": m[0], "damping": m[1], "time_constant_s": m[2]}
                      for m in modes(ev)]}

    def figure():
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(roots.real, roots.imag, "ko", ms=12, mfc="none", label="s^2 + k2 s + k1")
        for marker, (law, ev) in zip("x+.", evs.items()):
            ax.plot(ev.real, ev.imag, marker, ms=9, label=law)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [1/s]")
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title("attitude loop at R = R_d: eigenvalues")
        return fig

    return result, {"eigenvalues": figure}
