"""Figure helpers: one look for every scenario figure (matplotlib; `select_backend`). The
quantities the figures show are computed in `cvdrake.diagrams.metrics`."""

import os

import matplotlib


def select_backend():
    """Draw into files (Agg: no window opens, any thread may draw), except inside a Jupyter
    kernel, whose inline backend (`MPLBACKEND`) is kept so that figures show in the
    notebook."""
    if "inline" not in os.environ.get("MPLBACKEND", ""):
        matplotlib.use("Agg")


select_backend()
import matplotlib.pyplot as plt  # noqa: E402

from cvdrake.plants import RIGID_BODY_STATE  # noqa: E402
from cvdrake.references import REFERENCE  # noqa: E402

__all__ = ["select_backend", "stacked_axes", "stacked_figure", "plot_rate_errors"]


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


def stacked_figure(n: int, title: str, draw, **options):
    """A scenario's figure maker (series -> Figure): `draw(axes, series)` on `n` stacked
    axes under `title` (`stacked_axes`, with its keyword `options`), then a tight layout."""
    def make(series):
        fig, axes = stacked_axes(n, title, **options)
        draw(axes, series)
        fig.tight_layout()
        return fig

    return make


def plot_rate_errors(ax, state, reference):
    """Omega - Omega_d per axis on `ax` (columns 9..11 of both series)."""
    rate_err = (state.data[:, RIGID_BODY_STATE["Omega"]]
                - reference.data[:, REFERENCE["Omega_d"]])
    for k in range(3):
        ax.plot(state.t, rate_err[:, k], label=f"Omega{k + 1} - Omega_d{k + 1}")
    ax.set_ylabel("body-rate error [rad/s]")
    ax.legend(loc="upper right", fontsize=8)
