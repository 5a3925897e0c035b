"""Figures of the map of where SSL helps (sglib.runs.studies.ssl_map): PF minus Baseline (No Aug.)
weighted F1 over difficulty level and share of labels, from the study's rows."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

from sglib.report.figures import DOUBLE_COLUMN
from sglib.report.numbers import MISSING

if TYPE_CHECKING:
    from sglib.runs.studies.ssl_map import SslMapCell

SUBSET_TITLES = {"all": "all windows", "transition": "transition windows"}
LEVEL_COLOURS = ("#0072B2", "#E69F00", "#D55E00")  # Okabe-Ito; one per level


def _grid(rows: list[SslMapCell], subset: str, sampling: str = "weighted"):
    """(levels, fractions, values, lows, highs) of the class-weighted cells."""
    rows = [r for r in rows if r.sampling == sampling]
    levels = sorted({r.level for r in rows})
    fractions = sorted({r.fraction for r in rows})
    shape = (len(levels), len(fractions))
    value, lo, hi = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    for r in rows:
        i, j = levels.index(r.level), fractions.index(r.fraction)
        value[i, j] = r.comparisons[subset].difference
        lo[i, j], hi[i, j] = r.comparisons[subset].ci
    return levels, fractions, value, lo, hi


def heatmap(rows: list[SslMapCell]):
    """PF - baseline per (level, label fraction), all windows and transition windows side by
    side; each cell shows the difference and its 95 % paired bootstrap interval."""
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.8), layout="constrained")
    grids = {s: _grid(rows, s) for s in SUBSET_TITLES}
    values = np.concatenate([a.ravel() for g in grids.values() for a in g[2:]])
    values = np.abs(values[np.isfinite(values)])
    bound = float(values.max()) if len(values) and values.max() > 0 else 0.1  # symmetric colour scale
    for ax, (subset, (levels, fractions, value, lo, hi)) in zip(axes, grids.items()):
        image = ax.imshow(value, cmap="RdBu", vmin=-bound, vmax=bound, aspect="auto", origin="lower")
        for i in range(len(levels)):
            for j in range(len(fractions)):
                text = MISSING if np.isnan(value[i, j]) else f"{value[i, j]:+.3f}\n[{lo[i, j]:+.2f}, {hi[i, j]:+.2f}]"
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(fractions)), [f"{f:g}" for f in fractions])
        ax.set_yticks(range(len(levels)), [str(level) for level in levels])
        ax.set_xlabel("share of training labels")
        ax.set_ylabel("difficulty level")
        ax.set_title(f"PF - baseline, {SUBSET_TITLES[subset]}")
    fig.colorbar(image, ax=list(axes), shrink=0.9, label="weighted F1 difference")
    return fig


def lines(rows: list[SslMapCell]):
    """PF - baseline against the share of labels (log x), one line per level with its interval
    band, for all and transition windows; hollow markers: plain sampling at fraction 1."""
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.6), sharey=False)
    for ax, subset in zip(axes, SUBSET_TITLES):
        levels, fractions, value, lo, hi = _grid(rows, subset)
        for i, level in enumerate(levels):
            colour = LEVEL_COLOURS[i % len(LEVEL_COLOURS)]
            ax.plot(fractions, value[i], marker="o", ms=3, color=colour, label=f"level {level}")
            ax.fill_between(fractions, lo[i], hi[i], color=colour, alpha=0.2, lw=0)
            plain = [r for r in rows if r.sampling == "plain" and r.level == level]
            for r in plain:
                c = r.comparisons[subset]
                low, high = c.ci
                ax.errorbar(
                    [r.fraction * 1.08],
                    [c.difference],
                    yerr=[[c.difference - low], [high - c.difference]],
                    marker="o",
                    ms=4,
                    mfc="white",
                    color=colour,
                    capsize=2,
                    ls="none",
                )
        ax.axhline(0.0, color="black", lw=0.6, ls=":")
        ax.set_xscale("log")
        ax.set_xticks(fractions, [f"{f:g}" for f in fractions])
        ax.minorticks_off()
        ax.set_xlabel("share of training labels (log scale)")
        ax.set_ylabel("PF - baseline weighted F1")
        ax.set_title(SUBSET_TITLES[subset])
    axes[0].plot([], [], marker="o", mfc="white", color="black", ls="none", label="plain sampling (fraction 1)")
    axes[0].legend(frameon=False)
    fig.tight_layout()
    return fig
