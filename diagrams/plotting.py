"""Figure helpers: one look for every scenario figure (matplotlib, Agg backend)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["stacked_axes"]


def stacked_axes(n: int, title: str, *, width: float = 8.0, height_per_axis: float = 2.2):
    """A figure with `n` axes stacked vertically sharing the time axis; returns (fig, axes)."""
    fig, axes = plt.subplots(n, 1, figsize=(width, 1.0 + height_per_axis * n), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    fig.suptitle(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return fig, axes
