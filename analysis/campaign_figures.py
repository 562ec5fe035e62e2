"""A campaign's figures (`write_figures`): histograms of each metric, each metric against each
varied value, and for a rotation key the outcome against the rotation angle (a success map
of cells where the runs are many).
"""

from __future__ import annotations

import math
import os

import numpy as np

from cvdrake.analysis.campaign_tables import COLUMNS, CampaignResult

__all__ = ["write_figures"]


def _with_unit(name: str, shown: str | None = None) -> str:
    """An axis label: `shown` (default the name) with the unit of the metric or config key
    `name` from the glossary ("final_position_error [m]"); without a unit where it has
    none."""
    from cvdrake.diagrams.glossary import key_doc, metric_doc

    shown = name if shown is None else shown
    for doc in (metric_doc, key_doc):
        try:
            unit = doc(name.split("[")[0] if doc is key_doc else name)[0]
        except KeyError:
            continue
        return f"{shown} [{unit}]" if unit else shown
    return shown


def _norms(result: CampaignResult, key: str) -> np.ndarray:
    """The Euclidean norm per run of a varied 3-vector key (its columns key[0..2])."""
    return np.linalg.norm(np.stack([result.column(f"{key}[{i}]") for i in range(3)],
                                   axis=1), axis=1)


_SCATTER_RUNS = 2000  # a success map of more runs than this shows cells, not points
_CELL_RUNS = 40  # runs per cell of a success map, on average
_CELL_MIN_RUNS = 5  # a cell of fewer runs is left blank


def _success_cells(x, y, ok):
    """(x edges, y edges, fraction ok per cell; NaN where a cell has fewer than
    `_CELL_MIN_RUNS` runs) of a success map: as many cells along each axis, about
    `_CELL_RUNS` runs each on average, over the runs' range."""
    side = max(4, min(60, int(math.sqrt(len(x) / _CELL_RUNS))))
    xs = np.linspace(np.min(x), np.max(x), side + 1)
    ys = np.linspace(np.min(y), np.max(y), side + 1)
    runs, _, _ = np.histogram2d(x, y, bins=(xs, ys))
    good, _, _ = np.histogram2d(x[ok], y[ok], bins=(xs, ys))
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(runs >= _CELL_MIN_RUNS, good / runs, np.nan)
    return xs, ys, fraction.T


def write_figures(result: CampaignResult, out: str) -> list:
    """Write the campaign's figures into folder `out` (a histogram per metric, labelled with
    its unit; a map over the grid's first two keys where the campaign has a grid); the paths
    written."""
    from cvdrake.diagrams.plotting import plt

    from cvdrake.diagrams.results import save_figure

    files = []
    metrics = result.metrics
    ok = np.array([r["status"] == "ok" for r in result.rows])
    if metrics:
        n = len(metrics)
        cols = min(3, n)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
        for ax, name in zip(axes.ravel(), metrics):
            values = result.column(f"metric.{name}")
            values = values[np.isfinite(values)]
            if values.size and np.ptp(values) <= 1e-12 * max(1.0, abs(values[0])):
                # one value: one bar centred on it (not bins spread around a rounding error)
                width = 0.05 * abs(values[0]) or 0.5
                ax.hist(values, bins=1, range=(values[0] - width, values[0] + width),
                        color="tab:blue")
                ax.set_title(f"{name}: all {values.size} runs {values[0]:.4g}", fontsize=8)
            else:
                ax.hist(values, bins=min(30, max(5, len(values) // 5)), color="tab:blue")
                ax.set_title(name, fontsize=8)
            ax.set_xlabel(_with_unit(name), fontsize=7)
            ax.set_ylabel("runs", fontsize=7)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        fig.suptitle(f"{result.campaign.name}: {len(result.rows)} runs, {ok.sum()} ok")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "histograms.png"))
        plt.close(fig)
        files.append("histograms.png")
    varied = [c for c in result.rows[0] if c not in COLUMNS + ("wall_time_s",)
              and not c.startswith("metric.")] \
        if result.rows else []
    for column in varied:
        x = result.column(column)
        if not np.isfinite(x).any() or not metrics:
            continue
        shown = metrics[:6]
        fig, axes = plt.subplots(len(shown), 1, figsize=(7, 2.0 * len(shown) + 0.8),
                                 sharex=True, squeeze=False)
        for ax, name in zip(axes[:, 0], shown):
            y = result.column(f"metric.{name}")
            ax.plot(x[ok], y[ok], ".", ms=3, label="ok")
            if (~ok).any():
                ax.plot(x[~ok], y[~ok], "x", color="tab:red", ms=4, label="not ok")
            ax.set_ylabel(_with_unit(name), fontsize=7)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel(_with_unit(column))
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"{result.campaign.name}: metrics against {column}")
        fig.tight_layout()
        stem = "vs_" + "".join(c if c.isalnum() else "_" for c in column).strip("_")
        save_figure(fig, os.path.join(out, f"{stem}.png"))
        plt.close(fig)
        files.append(f"{stem}.png")
    grid = result.campaign.grid
    if len(grid) == 2 and metrics:
        (kx, xs), (ky, ys) = grid.items()
        shown = metrics[:6]
        cols = min(3, len(shown))
        nrows = math.ceil(len(shown) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.4 * cols, 3.4 * nrows),
                                 squeeze=False)
        index = np.array([r["index"] for r in result.rows]) % result.campaign.grid_size
        for ax, name in zip(axes.ravel(), shown):
            values = result.column(f"metric.{name}")
            image = np.full((len(ys), len(xs)), np.nan)
            for i in range(len(xs)):
                for j in range(len(ys)):
                    cell = values[index == i * len(ys) + j]
                    cell = cell[np.isfinite(cell)]
                    image[j, i] = np.median(cell) if len(cell) else np.nan
            shown_image = ax.imshow(image, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, (int, float)) else
                                           str(x) for x in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, (int, float)) else
                                           str(y) for y in ys], fontsize=7)
            ax.set_xlabel(_with_unit(kx), fontsize=8)
            ax.set_ylabel(_with_unit(ky), fontsize=8)
            ax.set_title(f"{name} (median)", fontsize=8)
            fig.colorbar(shown_image, ax=ax).set_label(_with_unit(name), fontsize=8)
        for ax in axes.ravel()[len(shown):]:
            ax.axis("off")
        fig.suptitle(f"{result.campaign.name}: {kx} x {ky}")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "grid_map.png"))
        plt.close(fig)
        files.append("grid_map.png")
    vectors = [k for k, spec in result.campaign.vary.items()
               if spec.get("distribution") in ("ball", "direction")]
    grid = result.campaign.grid
    panels = [(None, np.ones(len(ok), bool))]
    if len(grid) == 1 and len(next(iter(grid.values()))) <= 4:  # one panel per grid value
        (gkey, gvalues), = grid.items()
        point = np.array([r["index"] for r in result.rows]) % len(gvalues)
        panels = [(f"{gkey} = {v}", point == i) for i, v in enumerate(gvalues)]
    for key, spec in result.campaign.vary.items():
        if spec.get("distribution") != "rotation":
            continue
        angle = np.degrees(_norms(result, key))
        other = _norms(result, vectors[0]) if vectors else None
        fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.2),
                                 squeeze=False, sharey=True)
        for ax, (title, mine) in zip(axes[0], panels):
            good, poor = mine & ok, mine & ~ok
            if other is not None and mine.sum() > _SCATTER_RUNS:
                # the fraction ok per cell of (angle, size of the other vector)
                cells = _success_cells(angle[mine], other[mine], ok[mine])
                shown = ax.pcolormesh(*cells, cmap="RdYlGn", vmin=0.0, vmax=1.0)
                fig.colorbar(shown, ax=ax, label="fraction of the runs ok")
                ax.set_ylabel(_with_unit(vectors[0], f"|{vectors[0]}|"))
            elif other is not None:  # the outcome over (angle, size of the other vector)
                ax.plot(angle[good], other[good], "o", color="tab:green", ms=3, label="ok")
                ax.plot(angle[poor], other[poor], "x", color="tab:red", ms=4, label="not ok")
                ax.set_ylabel(_with_unit(vectors[0], f"|{vectors[0]}|"))
            else:
                ax.plot(angle[good], np.ones(good.sum()), "|", color="tab:green", ms=20,
                        label="ok")
                ax.plot(angle[poor], np.zeros(poor.sum()), "|", color="tab:red", ms=20,
                        label="not ok")
                ax.set_yticks([0, 1], ["not ok", "ok"])
                ax.set_ylim(-0.5, 1.5)
            ax.set_xlabel(f"rotation angle of {key} [deg]")
            ax.set_title(f"{title + ': ' if title else ''}{good.sum()} of {mine.sum()} runs ok",
                         fontsize=9)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, loc="upper left")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{result.campaign.name}: outcome against the initial rotation")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "success_map.png"))
        plt.close(fig)
        files.append("success_map.png")
    return files
