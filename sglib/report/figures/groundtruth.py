"""Figures of notebook 15: explainers against mini-ROAD's ground-truth causes
(:func:`sglib.runs.reports.explanation_truth.explanation_truth`), drawn from its saved report."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from sglib.analysis.families import EXPLAINER_TITLES
from sglib.core.config import MODE_TITLES, MODES
from sglib.data.video import frame_image
from sglib.report.figures import DOUBLE_COLUMN, MODE_COLOURS, short_name
from sglib.report.explanation_tables import count_text, measure_interval
from sglib.runs.reports.explanation_truth import TARGETS
from sglib.runs.reports.seed_cells import SeedMeasure


def explainer_bars(report: dict, metrics=("auroc", "precision@1"), target: str = "true"):
    """Each metric (all windows with a cause of ``target``'s action) per explainer and method:
    the mean over seeds with its 95% t-interval over seeds, each seed a dot; the dashed line
    is chance (AUROC 0.5; precision@k: the share of causes among agents)."""
    rows = [r for r in report["groundtruth"] if r["class"] == "all" and r["target"] == target]
    explainers = list(dict.fromkeys(r["explainer"] for r in rows))
    modes = [m for m in MODES if any(r["mode"] == m for r in rows)]
    fig, axes = plt.subplots(1, len(metrics), figsize=(DOUBLE_COLUMN, 2.6), squeeze=False)
    width = 0.8 / len(modes)
    for ax, metric in zip(axes[0], metrics):
        for j, mode in enumerate(modes):
            got = {r["explainer"]: SeedMeasure.from_json(r, metric) for r in rows if r["mode"] == mode}
            values = np.array([got[e].mean if e in got and got[e].mean is not None else np.nan for e in explainers])
            ci = np.array([got[e].ci if e in got else [np.nan, np.nan] for e in explainers], dtype=float)
            err = np.abs(np.vstack([values - ci[:, 0], ci[:, 1] - values]))
            x = np.arange(len(explainers)) + (j - (len(modes) - 1) / 2) * width
            ax.bar(
                x,
                values,
                width,
                yerr=np.nan_to_num(err),
                color=MODE_COLOURS[mode],
                label=MODE_TITLES[mode],
                capsize=1.5,
                error_kw={"linewidth": 0.6},
            )
            for xi, e in zip(x, explainers):
                seeds = np.array(got[e].per_seed if e in got else [], dtype=float)
                ax.plot(np.full(len(seeds), xi), seeds, ".", color="0.15", markersize=2)
        chance = 0.5 if metric == "auroc" else np.nanmean([r["chance_precision"] for r in rows])
        ax.axhline(chance, color="0.3", linestyle="--", linewidth=0.8)
        ax.set_xticks(
            np.arange(len(explainers)), [EXPLAINER_TITLES.get(e, e) for e in explainers], rotation=30, ha="right"
        )
        ax.set_ylabel(metric)
        ax.set_ylim(0, 1)
    axes[0, 0].legend(loc="lower left", bbox_to_anchor=(0, 1.02), ncol=len(modes), frameon=False)
    fig.suptitle(
        f"Explainers against the causes of {TARGETS[target]} (mean over {report['seeds']} seeds, "
        "95% t-intervals over seeds, dots: seeds)",
        y=1.08,
    )
    fig.tight_layout()
    return fig


def example_windows(examples: list[dict], root: Path):
    """Each example window's most attended frame (rows), with the causes outlined in black
    and decoys dashed, agents coloured by each explainer's score (columns)."""

    explainers = [
        e for e in EXPLAINER_TITLES if examples and e in examples[0]["scores"]
    ]  # fixed order (saved JSON sorts keys)
    fig, axes = plt.subplots(
        max(len(examples), 1),
        max(len(explainers), 1),
        figsize=(DOUBLE_COLUMN, 2.4 * max(len(examples), 1)),
        squeeze=False,
    )
    for row, example in zip(axes, examples):
        t = int(np.argmax(example["temporal_weights"]))
        frame = np.asarray(example["frame"]) == t
        image = frame_image(root, example["video"], example["frames"][t])
        for ax, explainer in zip(row, explainers):
            if image is not None:
                ax.imshow(image)
                height, width = image.shape[:2]
            else:
                height, width = 240, 320
                ax.set_facecolor("0.85")
            score = np.asarray(example["scores"][explainer], dtype=float)[frame]
            shown = (score - score.min()) / (np.ptp(score) or 1.0) if len(score) else score
            for (x0, y0, x1, y1), value, cause, decoy, agent in zip(
                np.asarray(example["box"])[frame],
                shown,
                np.asarray(example["cause"])[frame],
                np.asarray(example["decoy"])[frame],
                np.asarray(example["agent"])[frame],
            ):
                colour = plt.cm.viridis(value)
                box = ((x0 * width, y0 * height), (x1 - x0) * width, (y1 - y0) * height)
                ax.add_patch(
                    plt.Rectangle(*box, fill=True, facecolor=(*colour[:3], 0.35), edgecolor=colour, linewidth=1.0)
                )
                if cause or decoy:
                    style = "-" if cause else "--"
                    ax.add_patch(plt.Rectangle(*box, fill=False, edgecolor="black", linewidth=1.8, linestyle=style))
            ax.set_xlim(0, width)
            ax.set_ylim(height, 0)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(
                f"{EXPLAINER_TITLES.get(explainer, explainer)}: {example['video'][:19]} f{example['frames'][t]}"
            )
    fig.suptitle("Agents coloured by score (yellow: highest); causes outlined, decoys dashed")
    fig.tight_layout()
    return fig


def per_class_table(report: dict, metric: str = "auroc", target: str = "true"):
    """(explainer x method) rows of ``metric`` per ego class (the class whose action's causes
    are scored), each cell the mean [95% t-interval over seeds] and, after ``n =``, the
    windows scored per seed; a DataFrame for the notebook."""
    import pandas as pd

    rows = [r for r in report["groundtruth"] if r["target"] == target]
    frame = pd.DataFrame(
        [
            {
                "method": r["method"],
                "explainer": EXPLAINER_TITLES.get(r["explainer"], r["explainer"]),
                "class": short_name(r["class"]) if r["class"] != "all" else "all",
                metric: f"{measure_interval(r, metric)} n = {count_text(r['windows_scored'])}",
            }
            for r in rows
        ]
    )
    return frame.pivot(index=["explainer", "method"], columns="class", values=metric)
