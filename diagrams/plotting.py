"""Figure helpers: one look for every scenario figure (matplotlib, Agg backend), and the
attitude quantities the figures and metrics read from logs."""

import matplotlib
import numpy as np

from cvdrake.so3 import rotation_to_euler

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["stacked_axes", "rotations", "attitude_error", "euler_degrees", "plot_rate_errors"]


def stacked_axes(n: int, title: str, *, width: float = 8.0, height_per_axis: float = 2.2,
                 sharex: bool = True):
    """A figure with `n` axes stacked vertically, sharing the time axis unless `sharex` is
    False; returns (fig, axes)."""
    fig, axes = plt.subplots(n, 1, figsize=(width, 1.0 + height_per_axis * n), sharex=sharex,
                             squeeze=False)
    axes = axes[:, 0]
    fig.suptitle(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return fig, axes


def rotations(series, start: int = 0):
    """The logged rotations (N, 3, 3) of a series whose columns start..start+9 hold R
    row-major."""
    return series.data[:, start:start + 9].reshape(-1, 3, 3)


def attitude_error(R, R_d):
    """Lambda = ||I - R_d^T R||_F per sample of two (N, 3, 3) rotation logs."""
    return np.linalg.norm(np.eye(3) - np.einsum("nji,njk->nik", R_d, R), axis=(1, 2))


def euler_degrees(R):
    """z-y-x Euler angles (phi, theta, psi) [deg] per sample of an (N, 3, 3) rotation log."""
    return np.degrees(np.array([rotation_to_euler(r) for r in R]))


def plot_rate_errors(ax, state, reference):
    """Omega - Omega_d per axis on `ax` (columns 9..11 of both series)."""
    rate_err = state.data[:, 9:12] - reference.data[:, 9:12]
    for k in range(3):
        ax.plot(state.t, rate_err[:, k], label=f"Omega{k + 1} - Omega_d{k + 1}")
    ax.set_ylabel("body-rate error [rad/s]")
    ax.legend(loc="upper right", fontsize=8)
