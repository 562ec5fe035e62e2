"""The analysis `relative-degree`: relative degrees and decoupling determinants: car (3.7),
C_V (4.13)/(4.16), failed rotor (5.4)-(5.9), x-y outer loop (7.19)-(7.20)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis


@analysis("relative-degree", "relative degrees and decoupling determinants: car (3.7), "
          "C_V (4.13)/(4.16), failed rotor (5.4)-(5.9), x-y outer loop (7.19)-(7.20)",
          thesis='(3.7), Lemma 4.4.3 and (4.19), (5.4)-(5.9), (7.19)-(7.20)')
def _relative_degree():
    """The vector relative degree, the decoupling determinant det D and the internal dynamics
    of the thesis' models by the symbolic engine of chapter 3: the car (3.7), the C_V model
    (4.13) with the outputs (4.16) on a circle and on the spline of §4.5, the failed-rotor
    quadrotor (5.4)-(5.9), and the x-y outer loop (7.19)-(7.20)."""
    from cvdrake.analysis import relative_degree as rd

    result = {"car": rd.car(), "cv_circle": rd.cv_extended("circle"),
              "cv_spline": rd.cv_extended("spline"), "failed_rotor": rd.failed_rotor(),
              "xy_outer_loop": rd.xy_outer_loop()}

    def det_map():
        tfl, _, at = rd.cv_tfl("circle")
        angles = np.radians(np.linspace(-89, 89, 90))
        det = np.zeros((len(angles), len(angles)))
        for i, pitch in enumerate(angles):
            for j, roll in enumerate(angles):
                x = at.copy()
                x[0], x[1] = roll, pitch
                det[i, j] = abs(np.linalg.det(tfl.decoupling_matrix(x)))
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
        im = ax[0].pcolormesh(np.degrees(angles), np.degrees(angles), np.log10(det + 1e-12),
                              shading="auto")
        fig.colorbar(im, ax=ax[0], label="log10 |det D|")
        ax[0].set_xlabel("roll x1 [deg]")
        ax[0].set_ylabel("pitch x2 [deg]")
        ax[0].set_title("(4.13)/(4.16) on a circle: zero at roll +-90 deg,\n"
                        "unbounded at pitch +-90 deg", fontsize=9)
        x4 = np.radians(np.linspace(-80, 80, 161))
        v = np.linspace(-0.5, 1.0, 151)
        X4, V = np.meshgrid(x4, v)
        car = np.zeros_like(X4)
        car_tfl = rd.car_tfl()
        for i in range(X4.shape[0]):
            for j in range(X4.shape[1]):
                car[i, j] = abs(np.linalg.det(car_tfl.decoupling_matrix(
                    [1.0, 0.0, 1.5, X4[i, j], V[i, j] - 0.3, 0.0])))
        im = ax[1].pcolormesh(np.degrees(x4), v, np.log10(car + 1e-12), shading="auto")
        fig.colorbar(im, ax=ax[1], label="log10 |det D|")
        ax[1].set_xlabel("steering x4 [deg]")
        ax[1].set_ylabel("speed v + x5 [m/s]")
        ax[1].set_title("(3.7): the car, zero at v + x5 = 0", fontsize=9)
        fig.tight_layout()
        return fig

    return result, {"det_D_maps": det_map}
