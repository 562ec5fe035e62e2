"""The analysis `lyapunov-fro`: the F_R,Omega controller g' = -K g (examples 1-5): a sampled
Lyapunov check of alpha |g|^2 / 2 + |log E|^2 / 2 and of the reduced dynamics on g = 0."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis

_CROSS_TERM_LIMIT = 2.785902114  # rad: the root of 8 sin(theta) = theta in (pi/2, pi)


@analysis("lyapunov-fro", "the F_R,Omega controller g' = -K g (examples 1-5): a sampled "
          "Lyapunov check of alpha |g|^2 / 2 + |log E|^2 / 2 and of the reduced dynamics on g = 0",
          thesis="beyond the thesis (§8.2.1): the family F_R,Omega and a first controller")
def _lyapunov_fro():
    """For each F_R,Omega example (K = 5 1/s, alpha = 1 / K), on 2000 tracking states (angles
    up to 175 deg, body rates up to 2 rad/s, reference rates and accelerations up to 1):
    dV/dt of V = alpha |g|^2 / 2 + |log E|^2 / 2 along the closed loop, by time jets through
    the plant. Result keys: per example, `violations` (samples where dV/dt > 1e-9 (1 + V))
    and `first_violation_deg` (the smallest angle of one, none without); `exactness_error`,
    the largest |g' + K g| / (1 + |g|) over all (g' from the jets, a differentiation
    independent of the controller's AutoDiffXd); `reduced_rate_error`, the largest error of
    dV_r/dt on g = 0 against the closed form (-theta^2 for 1, 2, 5; -2 theta sin theta for
    3, 4); `cross_term_limit_deg`, where 8 sin theta = theta (beyond it the cross term can
    win for 3 and 4); then `examples`, each example's full report (`max_v_dot`: the
    largest dV/dt itself, not over V as in the figure; `a2_fails`: samples skipped where
    A2 fails)."""
    from cvdrake.analysis.lyapunov import check_fro

    reports = {name: check_fro(name, samples=2000) for name in "12345"}
    traces = {name: {k: np.array(r.pop(k)) for k in ("angle_deg", "V", "v_dot")}
              for name, r in reports.items()}
    result = {
        "violations": {f"example {n}": r["violations"] for n, r in reports.items()},
        "first_violation_deg": {f"example {n}": r["min_angle_of_violation_deg"]
                                for n, r in reports.items()},
        "exactness_error": max(r["exactness_error"] for r in reports.values()),
        "reduced_rate_error": max(r["reduced_rate_error"] for r in reports.values()),
        "cross_term_limit_deg": float(np.degrees(_CROSS_TERM_LIMIT)),
        "examples": {f"example {n}": r for n, r in reports.items()}}

    def figure():
        fig, ax = plt.subplots(figsize=(8, 4.8))
        for name, t in traces.items():
            rate = t["v_dot"] / np.maximum(t["V"], 1e-300)
            (dots,) = ax.plot(t["angle_deg"], rate, ".", ms=2, label=f"example {name}: "
                              f"{reports[name]['violations']} violations (x)")
            bad = t["v_dot"] > 1e-9 * (1 + np.abs(t["V"]))
            ax.plot(t["angle_deg"][bad], rate[bad], "x", ms=6, mew=1.5,
                    color=dots.get_color())
        ax.axhline(0.0, color="k", lw=0.5)
        ax.axvline(np.degrees(_CROSS_TERM_LIMIT), color="r", ls="--", lw=0.8,
                   label=f"8 sin(theta) = theta ({np.degrees(_CROSS_TERM_LIMIT):.1f} deg)")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_xlabel("attitude error angle theta [deg]")
        ax.set_ylabel("(dV/dt) / V [1/s]  (x: V does not decrease, in its example's colour)")
        ax.set_title("F_R,Omega controllers: V = |g|^2 / (2K) + |log E|^2 / 2 along the loop")
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig

    return result, {"lyapunov_fro": figure}
