"""The analysis `lyapunov-body-rates`: Lemma 5.6.1: V = sum J_i x_i^2 along the body rates
with rotor drag (5.14)."""

from __future__ import annotations

import matplotlib.pyplot as plt

from cvdrake.analysis.catalogue import analysis


@analysis("lyapunov-body-rates", "Lemma 5.6.1: V = sum J_i x_i^2 along the body rates with "
          "rotor drag (5.14)",
          thesis='Lemma 5.6.1')
def _lyapunov_body_rates():
    """Lemma 5.6.1 on 10^4 sampled body rates: dV/dt of V = sum J_i x_i^2 along the body-rate
    dynamics with rotor drag (5.14), against -2 k_r |x|^2 (the largest difference, in the
    units of dV/dt, kg m^2 rad^2/s^3)."""
    from cvdrake.analysis.lyapunov import check_body_rate_drag

    rep = check_body_rate_drag()
    result = dict(rep.summary(), bound_error=rep.bound_error,
                  claim="dV/dt = -2 k_r |x|^2 with p_i = J_i")

    def figure():
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(rep.v_dot, bins=100)
        ax.set_xlabel("dV/dt [kg m^2 rad^2/s^3]")
        ax.set_ylabel("sampled body rates")
        ax.set_title("Lemma 5.6.1 on 10^4 body rates (|x| < 20 rad/s)")
        return fig

    return result, {"body_rates_histogram": figure}
