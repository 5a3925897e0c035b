"""Figures of the studies beyond the paper (sglib.runs.studies.designs), drawn from the runs' saved metrics:
weighted F1 against the share of labels, the ablation bars, and the spread over seeds."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.runs.store.results import ResultsStore
from sglib.core.config import MODE_TITLES, MODES
from sglib.report.figures import DOUBLE_COLUMN, MODE_COLOURS, SINGLE_COLUMN
from sglib.report.tables import ONE_SEED


def _mean_err(values: np.ndarray) -> tuple[float, float]:
    """Mean and sample std (0 for one seed, so no error bar is drawn)."""
    return float(values.mean()), float(values.std(ddof=1)) if len(values) > 1 else 0.0


def _seeds_note(title: str, cells) -> str:
    """``title``, marked when every cell has one seed (docs/statistics.md: not evidence)."""
    return f"{title}\n({ONE_SEED})" if all(len(c.runs) == 1 for c in cells) else title


def label_efficiency(store: ResultsStore, cells):
    """Weighted F1 vs label fraction (log x), one line per method, ± std over seeds; the
    majority-class predictor of the full training set as the floor."""
    fig, ax = plt.subplots(figsize=(SINGLE_COLUMN, 2.6))
    fractions = sorted({c.labels["fraction"] for c in cells})
    for mode in dict.fromkeys(c.labels["mode"] for c in cells):
        by_fraction = {c.labels["fraction"]: _mean_err(c.values(store)) for c in cells if c.labels["mode"] == mode}
        mean, err = np.array([by_fraction[f] for f in fractions]).T
        # error bars only where a point has several seeds (_mean_err gives 0 for one)
        ax.errorbar(
            fractions,
            mean,
            yerr=err if err.any() else None,
            marker="o",
            ms=3,
            capsize=2,
            color=MODE_COLOURS[mode],
            label=MODE_TITLES[mode],
        )
    full = next(c for c in cells if c.labels["fraction"] == max(fractions))
    ax.axhline(
        store.load_metrics(full.runs[0])["majority_baseline_weighted_f1"],
        color="black",
        ls=":",
        lw=1,
        label="majority class",
    )
    ax.set_xscale("log")
    ax.set_xticks(fractions, [f"{f:g}" for f in fractions])
    ax.minorticks_off()
    ax.set_xlabel("share of training labels (log scale)")
    ax.set_ylabel("weighted F1 (validation)")
    ax.set_title(_seeds_note("Label efficiency", cells))
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def seed_std(store: ResultsStore, runs) -> float:
    """Std over seeds of the weighted F1 of those ``runs`` that have saved metrics (0 below two)."""
    values = []
    for run in runs:
        try:
            values.append(store.load_metrics(run)["weighted_f1"])
        except FileNotFoundError:
            continue
    return _mean_err(np.asarray(values, dtype=float))[1] if values else 0.0


def ablation_differences(store: ResultsStore, cells, spread: float | None = None) -> dict:
    """Per factor: each setting's mean weighted F1 minus the default's, the settings' seed
    std, and the seed spread of the default (``spread``, else the std over its own seeds)."""
    out = {}
    for factor in dict.fromkeys(c.labels["factor"] for c in cells):
        block = [c for c in cells if c.labels["factor"] == factor]
        default = next((c for c in block if c.labels["default"]), block[0])
        base, own = _mean_err(default.values(store))
        out[factor] = {
            "settings": [c.labels["setting"] for c in block],
            "default": [c is default for c in block],
            "delta": [_mean_err(c.values(store))[0] - base for c in block],
            "err": [_mean_err(c.values(store))[1] for c in block],
            "base": base,
            "spread": own if spread is None else spread,
        }
    return out


def ablation_bars(store: ResultsStore, cells, pf_seed_runs=()):
    """Difference of each ablation cell's PF weighted F1 from the default setting, grouped
    by factor; the grey band is PF's ± std over seeds (of ``pf_seed_runs`` when two or more
    have results, else of the default cell's seeds); error bars only where a cell has
    several seeds."""
    spread = seed_std(store, pf_seed_runs) if len(pf_seed_runs) > 1 else None
    diffs = ablation_differences(store, cells, spread or None)
    fig, axes = plt.subplots(1, len(diffs), figsize=(DOUBLE_COLUMN, 2.4), sharey=True, squeeze=False)
    for ax, (factor, d) in zip(axes[0], diffs.items()):
        x = np.arange(len(d["settings"]))
        colours = ["#D55E00" if default else "#F2B38C" for default in d["default"]]
        errors = d["err"] if any(d["err"]) else None
        ax.axhspan(-d["spread"], d["spread"], color="0.85", lw=0, zorder=0)
        ax.bar(x, d["delta"], color=colours, yerr=errors, capsize=2, zorder=2)
        ax.axhline(0, color="black", lw=0.8, zorder=1)
        ax.set_xticks(x, d["settings"], rotation=30, ha="right")
        ax.set_title(f"{factor}\n(default F1 {d['base']:.3f})")
    axes[0, 0].set_ylabel("Δ weighted F1 vs default")
    fig.suptitle(_seeds_note("PF ablations: difference from the default (grey: default ± seed std)", cells))
    fig.tight_layout()
    return fig


def seed_spread(store: ResultsStore, cells, title: str = "Weighted F1 over seeds"):
    """Each seed's weighted F1 (dots) and mean ± std (bar) per method, one group per split."""
    splits = list(dict.fromkeys(c.labels["split"] for c in cells))
    width = 0.8 / len(splits)
    fig, ax = plt.subplots(figsize=(SINGLE_COLUMN, 2.6))
    for k, split in enumerate(splits):
        offset = (k - (len(splits) - 1) / 2) * width
        for i, mode in enumerate(MODES):
            cell = next(c for c in cells if c.labels["split"] == split and c.labels["mode"] == mode)
            values = cell.values(store)
            mean, err = _mean_err(values)
            ax.errorbar(
                i + offset,
                mean,
                yerr=err if len(values) > 1 else None,
                fmt="s",
                ms=4,
                color=MODE_COLOURS[mode],
                capsize=3,
                mfc="white" if k else MODE_COLOURS[mode],
            )
            ax.scatter(np.full(len(values), i + offset + width / 4), values, s=12, color=MODE_COLOURS[mode], alpha=0.6)
    ax.set_xticks(range(len(MODES)), [MODE_TITLES[m].replace(" (", "\n(") for m in MODES])
    ax.set_ylabel("weighted F1 (validation)")
    if len(splits) > 1:
        handles = [
            plt.Line2D([], [], marker="s", ls="", color="black", mfc="white" if k else "black", label=f"split: {s}")
            for k, s in enumerate(splits)
        ]
        ax.legend(handles=handles, frameon=False)
    ax.set_title(_seeds_note(title, cells))
    fig.tight_layout()
    return fig
