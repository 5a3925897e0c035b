"""Explanation metrics drawn from paper_results/explanations/ (paper, Conclusion:
Explanations; Similarity Retrieval): fidelity of salient against random occlusion,
contrastivity per class pair, retrieval scores, and one query's retrieved scenes."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from pathlib import Path

from sglib.core.config import MODE_TITLES, MODES
from sglib.data.video import frame_image
from sglib.report.figures import DOUBLE_COLUMN, MIN_FONT, MODE_COLOURS, short_name
from sglib.report.tables import ONE_SEED

SALIENT, RANDOM = "#d62728", "0.45"
MEASURE_LABELS = {
    "prob_drop": "drop in p(predicted class)",
    "f1_drop": "drop in weighted F1",
    "flip_rate": "prediction flip rate",
}


def _modes(report: dict) -> list[str]:
    """The report's modes in the paper's table order."""
    return [m for m in MODES if m in report["runs"]]


def _rows(report: dict, kind: str, mode: str, measure: str) -> list[dict]:
    return [r for r in report["fidelity"] if r["kind"] == kind and r["mode"] == mode and r["measure"] == measure]


def _value(v) -> float:
    return np.nan if v is None else v


def _error_bars(values: np.ndarray, ci: np.ndarray) -> np.ndarray:
    """(2, n) distances from the values to their interval ends, for ``yerr``."""
    return np.clip(np.stack([values - ci[:, 0], ci[:, 1] - values]), 0, None)


def fidelity_curves(report: dict, measures=("prob_drop", "f1_drop")):
    """Spatial fidelity: drop against k occluded agents per frame, salient (SAGPool top-k)
    against random, with 95% bootstrap bands; one column per method."""
    modes = _modes(report)
    fig, axes = plt.subplots(
        len(measures), len(modes), figsize=(DOUBLE_COLUMN, 1.9 * len(measures) + 0.5), squeeze=False, sharex=True
    )
    for i, measure in enumerate(measures):
        for j, mode in enumerate(modes):
            ax, rows = axes[i, j], _rows(report, "spatial", mode, measure)
            ks = [r["k"] for r in rows]
            for which, colour, label in (("salient", SALIENT, "salient (top-k score)"), ("random", RANDOM, "random")):
                values = [_value(r[which]) for r in rows]
                lo, hi = ([_value(r[f"{which}_ci"][n]) for r in rows] for n in (0, 1))
                ax.plot(ks, values, "o-", color=colour, label=label)
                ax.fill_between(ks, lo, hi, color=colour, alpha=0.18, lw=0)
            ax.axhline(0, color="0.8", lw=0.8, zorder=0)
            ax.set_xticks(ks)
            if i == 0:
                ax.set_title(MODE_TITLES[mode])
            if i == len(measures) - 1:
                ax.set_xlabel("agents occluded per frame (k)")
            if j == 0:
                ax.set_ylabel(MEASURE_LABELS[measure])
    axes[0, 0].legend(frameon=False)
    fig.suptitle(f"Spatial fidelity on the validation split (95% bootstrap bands over windows; {ONE_SEED})")
    fig.tight_layout()
    return fig


def temporal_fidelity(report: dict, measures=("prob_drop", "f1_drop")):
    """Temporal fidelity: masking the most attended frame against a random frame, per method."""
    modes = _modes(report)
    fig, axes = plt.subplots(1, len(measures), figsize=(DOUBLE_COLUMN, 2.6), squeeze=False)
    x = np.arange(len(modes))
    for ax, measure in zip(axes[0], measures):
        for offset, which, colour, label in (
            (-0.18, "salient", SALIENT, "most attended frame"),
            (0.18, "random", RANDOM, "random frame"),
        ):
            rows = [_rows(report, "temporal", m, measure)[0] for m in modes]
            values = np.array([_value(r[which]) for r in rows])
            ci = np.array([[_value(c) for c in r[f"{which}_ci"]] for r in rows])
            ax.bar(x + offset, values, 0.36, color=colour, label=label, yerr=_error_bars(values, ci), capsize=3)
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_xticks(x, [MODE_TITLES[m].replace(" (", "\n(") for m in modes])
        ax.set_ylabel(MEASURE_LABELS[measure])
    axes[0, 0].legend(frameon=False)
    fig.suptitle(
        f"Temporal fidelity: frame replaced by an ego-only graph (95% bootstrap intervals over windows; {ONE_SEED})"
    )
    fig.tight_layout()
    return fig


def contrastivity_heatmaps(report: dict, matrices: dict[str, np.ndarray], profile: str = "kept"):
    """Mean Jaccard distance of attention profiles per pair of predicted classes (diagonal:
    within a class), one panel per method; titles give between - within with its interval."""
    import seaborn as sns

    modes = _modes(report)
    names = [short_name(c) for c in report["classes"]]
    fig, axes = plt.subplots(2, 2, figsize=(DOUBLE_COLUMN, 7.0), squeeze=False)
    cbar_ax = fig.add_axes((0.92, 0.3, 0.015, 0.4))
    for ax in axes.flat[len(modes) :]:
        ax.set_axis_off()
    for ax, mode in zip(axes.flat, modes):
        matrix = np.asarray(matrices[mode], dtype=float)
        sns.heatmap(
            matrix,
            ax=ax,
            vmin=0,
            vmax=1,
            cmap="magma",
            mask=np.isnan(matrix),
            annot=True,
            fmt=".2f",
            square=True,
            cbar=True,
            cbar_ax=cbar_ax,
            cbar_kws={"label": "Jaccard distance"},
            xticklabels=names,
            yticklabels=names,
            annot_kws={"size": MIN_FONT},
        )
        row = next(r for r in report["contrastivity"] if r["mode"] == mode and r["profile"] == profile)
        if row["excess"] is None:
            summary = "one predicted class: no pairs"
        else:
            summary = f"between - within {row['excess']:.3f} [{row['excess_ci'][0]:.3f}, {row['excess_ci'][1]:.3f}]"
        ax.set_title(f"{MODE_TITLES[mode]}\n{summary}")
        ax.set_xlabel("predicted class")
        ax.set_ylabel("predicted class")
        ax.tick_params(axis="x", rotation=45)
        ax.tick_params(axis="y", rotation=0)
    fig.suptitle(
        f"Contrastivity of spatial attention\n({profile} agents by class x proximity; Jaccard distance; {ONE_SEED})"
    )
    fig.subplots_adjust(left=0.1, right=0.89, bottom=0.08, top=0.89, wspace=0.35, hspace=0.45)
    return fig


def retrieval_bars(rows: list[dict], ks=(1, 5, 10)):
    """Precision@k and mAP per method with 95% bootstrap intervals and the chance level,
    one panel per variant (val->train, val->val leave-one-out)."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    metrics = [*(f"p@{k}" for k in ks), "mAP"]
    fig, axes = plt.subplots(1, len(variants), figsize=(DOUBLE_COLUMN, 2.8), squeeze=False, sharey=True)
    width = 0.8 / len(modes)
    for ax, variant in zip(axes[0], variants):
        x = np.arange(len(metrics))
        for i, mode in enumerate(modes):
            row = next(r for r in rows if r["mode"] == mode and r["variant"] == variant)
            values = np.array([_value(row[m]) for m in metrics])
            ci = np.array([[_value(c) for c in (row.get(f"{m}_ci") or (None, None))] for m in metrics])
            ax.bar(
                x + (i - (len(modes) - 1) / 2) * width,
                values,
                width,
                color=MODE_COLOURS[mode],
                label=MODE_TITLES[mode],
                yerr=_error_bars(values, ci),
                capsize=2,
            )
        chance = _value(next(r for r in rows if r["variant"] == variant)["chance"])
        ax.axhline(chance, color="0.3", ls="--", lw=1, label="chance (class prevalence)")
        ax.set_xticks(x, [m.replace("p@", "P@") for m in metrics])
        ax.set_ylim(0, 1)
        ax.set_title(f"{variant} ({rows[0]['metric']} distance)")
    axes[0, 0].set_ylabel("score (same ego action = relevant)")
    # the legend sits below the panels, never over the bars
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False, bbox_to_anchor=(0.5, -0.01))
    fig.suptitle(f"Retrieval of scenes with the same next ego action ({ONE_SEED})")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def retrieval_examples(scenes: list, root: Path, run: str):
    """The last frame of a validation query (``scenes[0]``) and of its nearest training
    scenes (:func:`sglib.runs.reports.similar_scenes.retrieve`), with label, video, frame and cosine
    distance; frames are read from ``root`` (the run's ROAD folder), grey where absent."""

    fig, axes = plt.subplots(1, len(scenes), figsize=(DOUBLE_COLUMN, 1.9), squeeze=False)
    for i, (ax, scene) in enumerate(zip(axes[0], scenes)):
        image = frame_image(root, scene.video, scene.frames[-1])
        if image is None:
            ax.set_facecolor("0.85")
            ax.text(0.5, 0.5, "no image", ha="center", va="center", transform=ax.transAxes, color="0.4")
        else:
            ax.imshow(image)
        head = "query" if i == 0 else f"#{i}  d = {scene.distance:.3f}"
        ax.set_title(
            f"{head}\n{short_name(scene.label)} | {scene.video[:10]} f{scene.frames[-1]}",
            fontsize=MIN_FONT,
            color="black" if i == 0 or scene.label == scenes[0].label else SALIENT,
        )
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{run}: nearest training scenes in the embedding (red: different ego action)")
    fig.tight_layout()
    return fig


def save_retrieval_examples(store, run: str, query: int, k: int, path: Path) -> Path:
    """:func:`retrieval_examples` of validation sequence ``query`` and its ``k`` neighbours in
    run ``run`` of ``store``, saved to ``path`` (``sglib retrieve --figure``), the store's depth
    note in its title."""
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    from sglib.report.figures import save_as
    from sglib.runs.reports.similar_scenes import image_root, query_scene, retrieve

    fig = retrieval_examples(
        [query_scene(store, run, query), *retrieve(store, run, query, k)], image_root(store, run), run
    )
    try:
        return save_as(fig, path, store.depth_note)
    finally:
        plt.close(fig)
