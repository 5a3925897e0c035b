"""Training curves from each run's per-epoch history (notebooks 04-05)."""

from __future__ import annotations

import matplotlib.pyplot as plt

from sglib.runs.store.results import ResultsStore


def loss_curves(store: ResultsStore, runs: dict[str, str], title: str):
    """Train and validation loss per epoch of each run, one panel per run."""
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.4), squeeze=False)
    for ax, (label, run) in zip(axes[0], runs.items()):
        history = store.load_metrics(run)["history"]
        for key, style in (("train_loss", "-"), ("val_loss", "--")):
            points = [(h["epoch"], h[key]) for h in history if key in h]
            if points:
                ax.plot(*zip(*points), style, label=key.replace("_", " "))
        ax.set_title(label)
        ax.set_xlabel("epoch")
        ax.set_ylabel("loss")
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def sweep_progress(history):
    """Validation loss of every sweep trial (pruned ones marked) and the best so far."""
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    done = history[history["value"].notna()]
    for state, marker in (("COMPLETE", "o"), ("PRUNED", "x")):
        rows = done[done["state"] == state]
        ax.scatter(rows["number"], rows["value"], marker=marker, label=state.lower())
    complete = done[done["state"] == "COMPLETE"]
    if len(complete):
        ax.step(complete["number"], complete["value"].cummin(), where="post", color="k", lw=1, label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("validation InfoNCE")
    ax.set_title("Pretraining sweep (TPE, median pruning)")
    ax.legend()
    fig.tight_layout()
    return fig
