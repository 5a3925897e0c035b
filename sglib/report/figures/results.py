"""Result figures read from paper_results/: the normalised confusion matrices (paper,
Fig. "Confusion matrices") and the six UMAP panels (paper, Fig. "UMAP plots")."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.runs.store.results import EMBEDDINGS, ResultsStore
from sglib.core.config import MODE_TITLES, MODES
from sglib.core.config import SHORT_CLASS_NAMES
from sglib.core.errors import InputError
from sglib.report.figures import DOUBLE_COLUMN, MIN_FONT


def row_labels(counts: np.ndarray, names=SHORT_CLASS_NAMES) -> list[str]:
    """Row tick labels with each true class's validation count: 'Stop (n=189)'."""
    return [f"{name} (n={int(n)})" for name, n in zip(names, counts)]


def confusion_matrices(store: ResultsStore, runs: dict[str, str]):
    """2x2 grid: No Aug., Aug., URL, PF; rows = true class with its count n, columns =
    predicted; rows without validation windows are hatched and marked, not shown as 0.00."""
    import seaborn as sns

    fig, axes = plt.subplots(2, 2, figsize=(DOUBLE_COLUMN, 6.4))
    for ax, mode in zip(axes.flat, MODES):
        metrics = store.load_metrics(runs[mode])
        matrix = np.asarray(metrics["confusion_normalised"], dtype=float)
        counts = np.asarray(metrics["confusion"]).sum(axis=1)
        empty = counts == 0
        shown = np.where(empty[:, None], np.nan, matrix)
        sns.heatmap(
            shown,
            ax=ax,
            vmin=0,
            vmax=1,
            cmap="Blues",
            annot=True,
            fmt=".2f",
            cbar=mode == MODES[-1],
            square=True,
            mask=np.isnan(shown),
            xticklabels=SHORT_CLASS_NAMES,
            yticklabels=row_labels(counts),
            annot_kws={"size": MIN_FONT},
            cbar_ax=fig.add_axes((0.93, 0.3, 0.015, 0.4)) if mode == MODES[-1] else None,
        )
        for r in np.flatnonzero(empty):
            ax.add_patch(plt.Rectangle((0, r), matrix.shape[1], 1, fill=False, hatch="////", ec="0.6", lw=0))
            ax.text(
                matrix.shape[1] / 2,
                r + 0.5,
                "no validation windows",
                ha="center",
                va="center",
                fontsize=MIN_FONT,
                color="0.3",
                bbox={"facecolor": "white", "lw": 0, "pad": 0.5},
            )
        ax.set_title(f"{MODE_TITLES[mode]} (weighted F1 {metrics['weighted_f1']:.3f})")
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.tick_params(axis="x", rotation=45)
        ax.tick_params(axis="y", rotation=0)
    fig.subplots_adjust(left=0.14, right=0.91, bottom=0.08, top=0.96, wspace=0.55, hspace=0.45)
    return fig


UMAP_PANELS = (
    ("baseline_no_aug", "train", "label", "No Aug. on train set"),
    ("baseline_aug", "train", "label", "Aug. on train set"),
    ("url", "train", "label", "URL on train set"),
    ("pf", "train", "label", "PF on train set"),
    ("pf", "val", "label", "PF on validation set"),
    ("pf", "val", "video", "PF on validation set, coloured by video"),
)


def umap_panels(store: ResultsStore, runs: dict[str, str], point_size: float = 1.5):
    """The paper's six UMAP panels of the 20-d embeddings (2-d maps cached with each of the
    paper's runs); panel (f) is coloured by video, with its own legend of the videos."""
    fig, axes = plt.subplots(2, 3, figsize=(DOUBLE_COLUMN, 5.4))
    palette = plt.get_cmap("tab10")
    for k, (ax, (mode, part, colour_by, title)) in enumerate(zip(axes.flat, UMAP_PANELS)):
        data = store.load_arrays(runs[mode], EMBEDDINGS)
        if f"{part}_umap" not in data:
            raise InputError(
                f"{store.run_dir(runs[mode]) / 'embeddings.npz'}: no UMAP map (only the paper's runs carry one)"
            )
        xy, key = data[f"{part}_umap"], data[f"{part}_{colour_by}"]
        if colour_by == "label":
            for c, name in enumerate(SHORT_CLASS_NAMES):
                mask = key == c
                ax.scatter(
                    xy[mask, 0], xy[mask, 1], s=point_size, color=palette(c), label=name, alpha=0.7, linewidths=0
                )
        else:
            videos = np.unique(key)
            video_palette = plt.get_cmap("tab20", max(len(videos), 1))
            handles = []
            for i, v in enumerate(videos):
                mask = key == v
                ax.scatter(xy[mask, 0], xy[mask, 1], s=point_size, color=video_palette(i), alpha=0.7, linewidths=0)
                handles.append(plt.Line2D([], [], marker="o", ls="", ms=3, color=video_palette(i), label=str(v)))
            ax.legend(
                handles=handles,
                title=f"video id\n({len(videos)} videos)",
                loc="upper left",
                bbox_to_anchor=(1.0, 1.02),
                ncol=1 + len(videos) // 10,
                frameon=False,
                handletextpad=0.1,
                columnspacing=0.4,
                labelspacing=0.2,
            )
        ax.set_title(f"({'abcdef'[k]}) {title}".replace(", coloured by video", "\ncoloured by video"))
        ax.set_xticks([])
        ax.set_yticks([])
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=7, markerscale=3, frameon=False, title="ego action (a-e)")
    fig.subplots_adjust(left=0.01, right=0.8, bottom=0.1, top=0.94, wspace=0.08, hspace=0.22)
    return fig
