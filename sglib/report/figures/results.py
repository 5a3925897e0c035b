"""Result figures read from paper_results/: the normalised confusion matrices (paper,
Fig. "Confusion matrices") and the six UMAP panels (paper, Fig. "UMAP plots")."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.runs import results
from sglib.core.config import MODE_TITLES, MODES
from sglib.report.figures import SHORT_CLASS_NAMES


def confusion_matrices(runs: dict[str, str]):
    """2x2 grid: No Aug., Aug., URL, PF; rows = true class, columns = predicted."""
    import seaborn as sns

    fig, axes = plt.subplots(2, 2, figsize=(11, 9.5))
    for ax, mode in zip(axes.flat, MODES):
        metrics = results.load_metrics(runs[mode])
        matrix = np.asarray(metrics["confusion_normalised"])
        sns.heatmap(
            matrix, ax=ax, vmin=0, vmax=1, cmap="Blues", annot=True, fmt=".2f", cbar=True, square=True,
            xticklabels=SHORT_CLASS_NAMES, yticklabels=SHORT_CLASS_NAMES, annot_kws={"size": 7},
        )
        ax.set_title(f"{MODE_TITLES[mode]} (weighted F1 {metrics['weighted_f1']:.3f})")
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
    fig.tight_layout()
    return fig


UMAP_PANELS = (
    ("baseline_no_aug", "train", "label", "No Aug. on train set"),
    ("baseline_aug", "train", "label", "Aug. on train set"),
    ("url", "train", "label", "URL on train set"),
    ("pf", "train", "label", "PF on train set"),
    ("pf", "val", "label", "PF on validation set"),
    ("pf", "val", "video", "PF on validation set, coloured by video"),
)


def umap_panels(runs: dict[str, str], point_size: float = 4.0):
    """The paper's six UMAP panels of the 20-d embeddings (2-d maps cached with each run)."""
    fig, axes = plt.subplots(2, 3, figsize=(15, 9.5))
    palette = plt.get_cmap("tab10")
    for ax, (mode, part, colour_by, title) in zip(axes.flat, UMAP_PANELS):
        data = results.load_arrays(runs[mode], "embeddings.npz")
        xy, key = data[f"{part}_umap"], data[f"{part}_{colour_by}"]
        if colour_by == "label":
            for c, name in enumerate(SHORT_CLASS_NAMES):
                mask = key == c
                ax.scatter(xy[mask, 0], xy[mask, 1], s=point_size, color=palette(c), label=name, alpha=0.7, linewidths=0)
        else:
            videos = np.unique(key)
            video_palette = plt.get_cmap("tab20", max(len(videos), 1))
            for i, v in enumerate(videos):
                mask = key == v
                ax.scatter(xy[mask, 0], xy[mask, 1], s=point_size, color=video_palette(i), alpha=0.7, linewidths=0)
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=7, markerscale=3, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig
