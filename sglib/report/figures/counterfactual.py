"""Notebook 17's figures: a window beside its counterfactual twin, and the models' sensitivity and specificity."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.core.config import MODE_TITLES, MODES
from sglib.report.figures import DOUBLE_COLUMN, MODE_COLOURS
from sglib.runs.reports.seed_cells import SeedMeasure


def _frame(ax, image: np.ndarray, title: str) -> None:
    ax.imshow(image)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title)


def counterfactual_pair(example: dict, frames: dict[str, np.ndarray]):
    """The example's last input frame as the camera saw it and without the removed agents (``frames``:
    the report's saved ``factual`` and ``counterfactual`` images), and the model's class probabilities on
    both (PF, first seed)."""
    fig, axes = plt.subplots(1, 3, figsize=(DOUBLE_COLUMN, 2.2), gridspec_kw={"width_ratios": (1, 1, 1.1)})
    last = example["frames"][-1]
    _frame(axes[0], frames["factual"], f"factual, frame {last}")
    _frame(axes[1], frames["counterfactual"], f"without the {len(example['removed'])} removed agent(s)")
    x = np.arange(len(example["classes"]))
    axes[2].bar(x - 0.2, example["p"], 0.4, label="factual", color="0.4")
    axes[2].bar(x + 0.2, example["q"], 0.4, label="counterfactual", color=MODE_COLOURS["pf"])
    axes[2].set_xticks(x, [c.removeprefix("AV-") for c in example["classes"]], rotation=45)
    axes[2].set_ylim(0, 1)
    axes[2].set_ylabel("PF's probability")
    axes[2].legend(frameon=False)
    axes[2].set_title(f"world: {example['factual']} -> {example['action']}")
    fig.tight_layout()
    return fig


def model_bars(report: dict):
    """Sensitivity (cause removals that change the world's action) and specificity (per kind of removal
    that changes nothing) per method: mean over seeds with its 95 % t-interval, seeds as dots."""
    cells = [
        ("causes", "sensitivity"),
        ("causes", "specificity"),
        ("decoys", "specificity"),
        ("background", "specificity"),
    ]
    rows = {(r["mode"], r["kind"]): r for r in report["models"] if r["scope_type"] == "all"}
    fig, axes = plt.subplots(1, len(cells), figsize=(DOUBLE_COLUMN, 2.0), sharey=True)
    for ax, (kind, measure) in zip(axes, cells):
        for i, mode in enumerate(m for m in MODES if (m, kind) in rows):
            m = SeedMeasure.from_json(rows[(mode, kind)], measure)
            (lo, hi), mean = m.ci, m.mean
            ax.bar(i, mean, color=MODE_COLOURS[mode], label=MODE_TITLES[mode])
            if lo == lo and hi == hi:
                ax.errorbar(i, mean, yerr=[[mean - lo], [hi - mean]], color="black", capsize=2, linewidth=0.8)
            ax.scatter(np.full(len(m.per_seed), i), m.per_seed, s=5, color="black")
        ax.set_xticks([])
        ax.set_ylim(0, 1)
        ax.set_title(f"{measure}\n({kind} removed)")
    axes[0].legend(frameon=False, fontsize=6, loc="lower left")
    fig.tight_layout()
    return fig
