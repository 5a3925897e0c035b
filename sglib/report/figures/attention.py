"""Explanation figures (paper, Explainability Analysis): spatial attention (SAGPool node
scores) drawn on the frame, and a 5-frame sequence with its temporal attention weights.

Sequences are chosen by criteria (correct or wrong, true class, confidence) from the
saved predictions, never by hard-coded ids.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import cm, colors

from sglib.runs import results
from sglib.core.config import DataConfig
from sglib.report.figures import short_name


@dataclass
class SavedAttention:
    """The validation predictions and attention of one run, as saved by the producers."""

    predictions: dict[str, np.ndarray]
    attention: dict[str, np.ndarray]
    class_names: list[str]
    image_root: Path | None

    @classmethod
    def load(cls, run: str, *, with_images: bool = True) -> "SavedAttention":
        config = results.load_config(run)
        root = None
        if with_images:
            from sglib.data.dataset import dataset_root

            root = dataset_root(DataConfig(**{**config["data"], "stride": config["data"].get("stride")}))
        return cls(
            predictions=results.load_arrays(run, "predictions.npz"),
            attention=results.load_arrays(run, "attention.npz"),
            class_names=results.load_metrics(run)["classes"],
            image_root=root,
        )

    @property
    def seq_len(self) -> int:
        return int(self.attention["temporal_weights"].shape[1])

    def choose(self, *, correct: bool, true_class: str | None = None, most_confident: bool = True) -> int:
        """Position of the validation sequence meeting the criteria, ranked by the
        probability of the predicted class (highest first unless ``most_confident=False``)."""
        p = self.predictions
        mask = (p["y_true"] == p["y_pred"]) == correct
        if true_class is not None:
            mask &= p["y_true"] == self.class_names.index(true_class)
        candidates = np.flatnonzero(mask)
        if not len(candidates):
            raise LookupError(f"no validation sequence is {'correct' if correct else 'wrong'} with true class {true_class}")
        confidence = p["probs"][candidates, p["y_pred"][candidates]]
        order = np.argsort(-confidence if most_confident else confidence, kind="stable")
        return int(candidates[order[0]])

    def choose_first(self, criteria: list[dict]) -> int:
        """:meth:`choose` with the first criteria that some validation sequence meets."""
        for criterion in criteria:
            try:
                return self.choose(**criterion)
            except LookupError:
                continue
        raise LookupError(f"no validation sequence meets any of {criteria}")

    def frame(self, position: int, t: int) -> dict:
        """Nodes of frame ``t`` of sequence ``position``: boxes, agent names, scores, kept flags."""
        a = self.attention
        g = position * self.seq_len + t
        nodes = slice(int(a["node_ptr"][g]), int(a["node_ptr"][g + 1]))
        agent = a["node_agent"][nodes]
        video = str(a["video_names"][a["frame_video"][position, t]])
        number = int(a["frame_number"][position, t])
        image = None
        if self.image_root is not None:
            import cv2

            loaded = cv2.imread(str(self.image_root / "rgb-images" / video / f"{number:05d}.jpg"), cv2.IMREAD_COLOR)
            image = None if loaded is None else cv2.cvtColor(loaded, cv2.COLOR_BGR2RGB)
        return {
            "boxes": a["node_box"][nodes],
            "names": [str(a["agent_names"][k]) if k >= 0 else "ego" for k in agent],
            "scores": a["node_scores"][nodes],
            "kept": a["kept"][nodes],
            "is_ego": agent < 0,
            "video": video,
            "frame": number,
            "image": image,
        }


def _draw_frame(ax, frame: dict, norm, cmap, label_agents: bool = True) -> None:
    image = frame["image"]
    height, width = (image.shape[:2] if image is not None else (240, 320))
    if image is not None:
        ax.imshow(image)
    else:
        ax.set_facecolor("0.85")
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
    for box, name, score, is_ego, kept in zip(frame["boxes"], frame["names"], frame["scores"], frame["is_ego"], frame["kept"]):
        if is_ego:
            continue
        x0, y0, x1, y1 = box * np.array([width, height, width, height])
        colour = cmap(norm(score))
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=2.2, ec=colour, ls="-" if kept else "--"))
        if label_agents:
            ax.text(x0, y0 - 2, f"{name} {score:.2f}", color="white", fontsize=6, va="bottom",
                    bbox={"facecolor": colour, "alpha": 0.8, "pad": 1, "lw": 0})
    ax.set_xticks([])
    ax.set_yticks([])


def _norm(saved: SavedAttention, position: int):
    a = saved.attention
    g0, g1 = position * saved.seq_len, (position + 1) * saved.seq_len
    scores = a["node_scores"][int(a["node_ptr"][g0]) : int(a["node_ptr"][g1])]
    return colors.Normalize(vmin=float(scores.min()), vmax=float(max(scores.max(), scores.min() + 1e-6)))


def _title(saved: SavedAttention, position: int) -> str:
    p = saved.predictions
    true, pred = saved.class_names[p["y_true"][position]], saved.class_names[p["y_pred"][position]]
    prob = p["probs"][position, p["y_pred"][position]]
    return f"true {short_name(true)}, predicted {short_name(pred)} (p = {prob:.2f})"


def spatial_attention(saved: SavedAttention, position: int, t: int | None = None, cmap_name: str = "viridis"):
    """One frame with each box coloured by its SAGPool node score (paper, first figure)."""
    t = saved.seq_len - 1 if t is None else t
    frame = saved.frame(position, t)
    norm, cmap = _norm(saved, position), plt.get_cmap(cmap_name)
    fig, ax = plt.subplots(figsize=(8, 6.4))
    _draw_frame(ax, frame, norm, cmap)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.035, label="node attention (SAGPool score)")
    ax.set_title(f"{frame['video']} frame {frame['frame']}: {_title(saved, position)}\n(dashed: dropped by SAGPool)", fontsize=9)
    return fig


def temporal_attention(saved: SavedAttention, position: int, cmap_name: str = "viridis"):
    """The sequence's frames with node attention, and its temporal weights as bars (paper,
    Fig. "Spatial and temporal attention scores")."""
    n = saved.seq_len
    norm, cmap = _norm(saved, position), plt.get_cmap(cmap_name)
    fig = plt.figure(figsize=(3.2 * n, 4.6))
    grid = fig.add_gridspec(2, n, height_ratios=(3, 1.1), hspace=0.12, wspace=0.04)
    weights = saved.attention["temporal_weights"][position]
    for t in range(n):
        ax = fig.add_subplot(grid[0, t])
        frame = saved.frame(position, t)
        _draw_frame(ax, frame, norm, cmap, label_agents=True)
        ax.set_title(f"frame {frame['frame']}", fontsize=8)
    bars = fig.add_subplot(grid[1, :])
    bars.bar(np.arange(n), weights, color=plt.get_cmap("Oranges")(0.3 + 0.7 * weights / max(weights.max(), 1e-9)))
    bars.set_xticks(np.arange(n), [f"t-{n - 1 - t}" if t < n - 1 else "t" for t in range(n)])
    bars.set_ylim(0, 1)
    bars.set_ylabel("temporal\nattention")
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=fig.axes[:n], fraction=0.015, pad=0.01, label="node attention")
    fig.suptitle(_title(saved, position), fontsize=10)
    return fig
