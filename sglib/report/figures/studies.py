"""Figures of the studies beyond the paper (sglib.runs.studies), drawn from the runs' saved metrics:
weighted F1 against the share of labels, the ablation bars, and the spread over seeds."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.runs import results
from sglib.core.config import MODE_TITLES, MODES

MODE_COLOURS = dict(zip(MODES, ("#7f7f7f", "#bcbd22", "#1f77b4", "#d62728")))


def _mean_err(values: np.ndarray) -> tuple[float, float]:
    """Mean and sample std (0 for one seed, so no error bar is drawn)."""
    return float(values.mean()), float(values.std(ddof=1)) if len(values) > 1 else 0.0


def label_efficiency(cells):
    """Weighted F1 vs label fraction (log x), one line per method, ± std over seeds; the
    majority-class predictor of the full training set as the floor."""
    fig, ax = plt.subplots(figsize=(6, 4))
    fractions = sorted({c.labels["fraction"] for c in cells})
    for mode in dict.fromkeys(c.labels["mode"] for c in cells):
        by_fraction = {c.labels["fraction"]: _mean_err(c.values()) for c in cells if c.labels["mode"] == mode}
        mean, err = np.array([by_fraction[f] for f in fractions]).T
        ax.errorbar(fractions, mean, yerr=err, marker="o", capsize=3, color=MODE_COLOURS[mode], label=MODE_TITLES[mode])
    full = next(c for c in cells if c.labels["fraction"] == max(fractions))
    ax.axhline(results.load_metrics(full.runs[0])["majority_baseline_weighted_f1"], color="black", ls=":", lw=1, label="majority class")
    ax.set_xscale("log")
    ax.set_xticks(fractions, [f"{f:g}" for f in fractions])
    ax.minorticks_off()
    ax.set_xlabel("share of training labels (log scale)")
    ax.set_ylabel("weighted F1 (validation)")
    ax.set_title("Label efficiency")
    ax.legend()
    fig.tight_layout()
    return fig


def ablation_bars(cells):
    """Weighted F1 of PF per ablation cell, grouped by factor; the default setting dark, a
    dashed line at its mean, ± std over seeds."""
    factors = list(dict.fromkeys(c.labels["factor"] for c in cells))
    fig, axes = plt.subplots(1, len(factors), figsize=(3.0 * len(factors), 3.8), sharey=True, squeeze=False)
    for ax, factor in zip(axes[0], factors):
        block = [c for c in cells if c.labels["factor"] == factor]
        stats = [_mean_err(c.values()) for c in block]
        x = np.arange(len(block))
        colours = ["#d62728" if c.labels["default"] else "#f4a6a6" for c in block]
        errors = [e for _, e in stats]
        ax.bar(x, [m for m, _ in stats], yerr=errors if any(errors) else None, color=colours, capsize=3)
        ax.axhline(stats[0][0], color="black", ls="--", lw=1)
        ax.set_xticks(x, [c.labels["setting"] for c in block], rotation=30, ha="right")
        ax.set_title(factor)
    axes[0, 0].set_ylabel("PF weighted F1 (validation)")
    fig.suptitle("PF ablations (dark: default setting)")
    fig.tight_layout()
    return fig


def seed_spread(cells, title: str = "Weighted F1 over seeds"):
    """Each seed's weighted F1 (dots) and mean ± std (bar) per method, one group per split."""
    splits = list(dict.fromkeys(c.labels["split"] for c in cells))
    width = 0.8 / len(splits)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, split in enumerate(splits):
        offset = (k - (len(splits) - 1) / 2) * width
        for i, mode in enumerate(MODES):
            cell = next(c for c in cells if c.labels["split"] == split and c.labels["mode"] == mode)
            values = cell.values()
            mean, err = _mean_err(values)
            ax.errorbar(i + offset, mean, yerr=err, fmt="s", color=MODE_COLOURS[mode], capsize=4,
                        mfc="white" if k else MODE_COLOURS[mode])
            ax.scatter(np.full(len(values), i + offset + width / 4), values, s=12, color=MODE_COLOURS[mode], alpha=0.6)
    ax.set_xticks(range(len(MODES)), [MODE_TITLES[m] for m in MODES])
    ax.set_ylabel("weighted F1 (validation)")
    if len(splits) > 1:
        handles = [plt.Line2D([], [], marker="s", ls="", color="black", mfc="white" if k else "black", label=f"split: {s}")
                   for k, s in enumerate(splits)]
        ax.legend(handles=handles)
    ax.set_title(title)
    fig.tight_layout()
    return fig
