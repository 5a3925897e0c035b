"""Explanation figures (paper, Explainability Analysis): spatial attention (SAGPool node
scores) drawn on the frame, and a 5-frame sequence with its temporal attention weights.

Sequences are chosen by criteria (correct or wrong, true class, confidence) from the
saved predictions, never by hard-coded ids: :func:`choose_figure1` and :func:`choose_wrong_move`
are the paper's two cases, pure functions of the saved arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import cm, colors

from sglib.runs.store.results import ATTENTION, PREDICTIONS, ResultsStore
from sglib.data.dataset import dataset_location
from sglib.data.video import frame_image
from sglib.report.figures import DOUBLE_COLUMN, MIN_FONT, short_name


def frame_agent_classes(attention: dict, seq_len: int, position: int, t: int) -> np.ndarray:
    """Agent class ids of the nodes of frame ``t`` of sequence ``position`` (-1: ego)."""
    g = position * seq_len + t
    return attention["node_agent"][int(attention["node_ptr"][g]) : int(attention["node_ptr"][g + 1])]


def most_attended_frame(attention: dict, position: int) -> int:
    """The frame with the largest temporal attention weight (first on ties)."""
    return int(np.argmax(attention["temporal_weights"][position]))


def _ranked(predictions: dict, candidates: np.ndarray, preferred: np.ndarray) -> int:
    """The preferred candidate first, then the most confident (probability of the predicted class)."""
    if not len(candidates):
        raise LookupError("no candidate sequence")
    confidence = predictions["probs"][candidates, predictions["y_pred"][candidates]]
    order = np.lexsort((-confidence, ~preferred))
    return int(candidates[order[0]])


def choose_figure1(
    predictions: dict,
    attention: dict,
    class_names: list[str],
    *,
    true_class: str = "AV-Mov",
    min_agents: int = 4,
    prefer_agent: str = "LarVeh",
) -> tuple[int, int]:
    """The paper's Fig. 1: a correctly predicted ``true_class`` sequence whose most attended
    frame shows at least ``min_agents`` agents; sequences with a hazard-lit agent in that frame
    first (the paper's parked hazard-lit LarVeh; runs saved before ``node_hazard`` existed:
    any ``prefer_agent``), then by confidence. Returns (position, frame)."""
    seq_len = attention["temporal_weights"].shape[1]
    agent_names = [str(n) for n in attention["agent_names"]]
    preferred_id = agent_names.index(prefer_agent) if prefer_agent in agent_names else -2
    label = class_names.index(true_class)
    correct = np.flatnonzero((predictions["y_true"] == label) & (predictions["y_pred"] == label))
    frames = {int(i): most_attended_frame(attention, int(i)) for i in correct}
    shown = {i: frame_agent_classes(attention, seq_len, i, t) for i, t in frames.items()}
    candidates = np.array([i for i in shown if (shown[i] >= 0).sum() >= min_agents], dtype=np.int64)
    if not len(candidates):
        raise LookupError(f"no correct {true_class} sequence with {min_agents} agents in its most attended frame")
    if "node_hazard" in attention:
        ptr, hazard = attention["node_ptr"], attention["node_hazard"]
        preferred = np.array(
            [hazard[ptr[i * seq_len + frames[i]] : ptr[i * seq_len + frames[i] + 1]].any() for i in candidates],
            dtype=bool,
        )
    else:
        preferred = np.array([(shown[i] == preferred_id).any() for i in candidates], dtype=bool)
    position = _ranked(predictions, candidates, preferred)
    return position, frames[position]


def choose_wrong_move(
    predictions: dict,
    attention: dict,
    class_names: list[str],
    *,
    true_class: str = "AV-Mov",
    predicted: str = "AV-Stop",
    prefer_agent: str = "TL",
) -> int:
    """The paper's wrong case: true ``true_class`` predicted ``predicted``, sequences with a
    ``prefer_agent`` (a traffic light) in any frame first, then the most confident. Falls back
    to any wrong ``true_class`` prediction, then to any wrong one."""
    seq_len = attention["temporal_weights"].shape[1]
    agent_names = [str(n) for n in attention["agent_names"]]
    preferred_id = agent_names.index(prefer_agent) if prefer_agent in agent_names else -2
    y_true, y_pred = predictions["y_true"], predictions["y_pred"]
    wrong = y_true != y_pred
    for mask in (
        wrong & (y_true == class_names.index(true_class)) & (y_pred == class_names.index(predicted)),
        wrong & (y_true == class_names.index(true_class)),
        wrong,
    ):
        candidates = np.flatnonzero(mask)
        if len(candidates):
            preferred = np.array(
                [
                    any(
                        (frame_agent_classes(attention, seq_len, int(i), t) == preferred_id).any()
                        for t in range(seq_len)
                    )
                    for i in candidates
                ],
                dtype=bool,
            )
            return _ranked(predictions, candidates, preferred)
    raise LookupError("no wrong prediction in the validation split")


@dataclass
class SavedAttention:
    """The validation predictions and attention of one run, as saved by the producers."""

    predictions: dict[str, np.ndarray]
    attention: dict[str, np.ndarray]
    class_names: list[str]
    image_root: Path | None

    @classmethod
    def load(cls, store: ResultsStore, run: str, *, with_images: bool = True) -> "SavedAttention":
        root = dataset_location(store.load_data_config(run), store.cache) if with_images else None
        return cls(
            predictions=store.load_arrays(run, PREDICTIONS),
            attention=store.load_arrays(run, ATTENTION),
            class_names=store.load_metrics(run)["classes"],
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
            raise LookupError(
                f"no validation sequence is {'correct' if correct else 'wrong'} with true class {true_class}"
            )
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
        image = None if self.image_root is None else frame_image(self.image_root, video, number)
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


def _draw_frame(ax, frame: dict, norm, cmap, numbers: bool = False, lw: float = 1.4) -> list[int]:
    """Boxes coloured by node score (dashed: dropped by SAGPool); with ``numbers``, each agent
    gets a number (its row in the legend table). Returns the drawn node indices."""
    image = frame["image"]
    height, width = image.shape[:2] if image is not None else (240, 320)
    if image is not None:
        ax.imshow(image)
    else:
        ax.set_facecolor("0.85")
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
    drawn = [i for i in _by_score(frame) if not frame["is_ego"][i]]
    boxes = [frame["boxes"][i] * np.array([width, height, width, height]) for i in drawn]
    for i, (x0, y0, x1, y1) in zip(drawn, boxes):
        colour = cmap(norm(frame["scores"][i]))
        ax.add_patch(
            plt.Rectangle(
                (x0, y0), x1 - x0, y1 - y0, fill=False, lw=lw, ec=colour, ls="-" if frame["kept"][i] else "--"
            )
        )
    if numbers:
        spots = label_positions([(b[0], b[1]) for b in boxes], (0.045 * width, 0.075 * height))
        for number, (i, box, (lx, ly)) in enumerate(zip(drawn, boxes, spots), 1):
            if abs(ly - box[1]) > 1e-6 or abs(lx - box[0]) > 1e-6:
                ax.plot([box[0], lx], [box[1], ly], color="white", lw=0.6)
            ax.text(
                lx,
                ly,
                str(number),
                color="black",
                fontsize=MIN_FONT,
                va="bottom",
                ha="left",
                bbox={"facecolor": cmap(norm(frame["scores"][i])), "alpha": 0.9, "pad": 0.6, "lw": 0},
            )
    ax.set_xticks([])
    ax.set_yticks([])
    return drawn


def label_positions(anchors: list[tuple[float, float]], size: tuple[float, float]) -> list[tuple[float, float]]:
    """Label spots (image coordinates, y down) for labels of ``size`` = (w, h) placed above each
    anchor: a label that would overlap an earlier one is lifted by one label height until free."""
    w, h = size
    placed: list[tuple[float, float]] = []
    for x, y in anchors:
        spot_y = y
        while any(abs(x - px) < w and abs(spot_y - py) < h for px, py in placed):
            spot_y -= h
        placed.append((x, spot_y))
    return placed


def _by_score(frame: dict) -> list[int]:
    """Node indices, highest score first (legend numbers follow attention)."""
    return [int(i) for i in np.argsort(-frame["scores"], kind="stable")]


def _norm(scores: np.ndarray):
    """Colour scale over the scores of the nodes drawn."""
    lo = float(scores.min()) if len(scores) else 0.0
    hi = float(scores.max()) if len(scores) else 1.0
    return colors.Normalize(vmin=lo, vmax=max(hi, lo + 1e-6))


def _sequence_scores(saved: SavedAttention, position: int) -> np.ndarray:
    """Scores of the agent (non-ego) nodes over the sequence's frames."""
    a = saved.attention
    nodes = slice(int(a["node_ptr"][position * saved.seq_len]), int(a["node_ptr"][(position + 1) * saved.seq_len]))
    return a["node_scores"][nodes][a["node_agent"][nodes] >= 0]


def _title(saved: SavedAttention, position: int) -> str:
    p = saved.predictions
    true, pred = saved.class_names[p["y_true"][position]], saved.class_names[p["y_pred"][position]]
    prob = p["probs"][position, p["y_pred"][position]]
    return f"true {short_name(true)}, predicted {short_name(pred)} (p = {prob:.2f})"


def spatial_attention(saved: SavedAttention, position: int, t: int | None = None, cmap_name: str = "viridis"):
    """One frame (default: the most attended) with each agent box coloured by its SAGPool node
    score, numbered by attention, and a table of the numbered agents (paper, first figure).
    The colour bar spans the scores of the agents drawn."""
    t = most_attended_frame(saved.attention, position) if t is None else t
    frame = saved.frame(position, t)
    agents = ~frame["is_ego"]
    norm, cmap = _norm(frame["scores"][agents]), plt.get_cmap(cmap_name)
    fig = plt.figure(figsize=(DOUBLE_COLUMN, 3.25))
    grid = fig.add_gridspec(1, 4, width_ratios=(4.1, 0.1, 0.75, 1.9), wspace=0.05)
    ax = fig.add_subplot(grid[0, 0])
    drawn = _draw_frame(ax, frame, norm, cmap, numbers=True)
    fig.colorbar(
        cm.ScalarMappable(norm=norm, cmap=cmap), cax=fig.add_subplot(grid[0, 1]), label="node attention (SAGPool score)"
    )
    weight = saved.attention["temporal_weights"][position, t]
    which = "most attended frame" if t == most_attended_frame(saved.attention, position) else "frame"
    fig.suptitle(
        f"{_title(saved, position)}\n{frame['video'][:19]}, {which} {frame['frame']} "
        f"(temporal weight {weight:.2f}); dashed: dropped by SAGPool",
        fontsize=MIN_FONT,
        y=1.0,
    )
    table = fig.add_subplot(grid[0, 3])
    table.set_axis_off()
    rows = [
        [str(k), frame["names"][i], f"{frame['scores'][i]:.2f}", "yes" if frame["kept"][i] else "no"]
        for k, i in enumerate(drawn, 1)
    ]
    shown = table.table(
        cellText=rows[:18] or [["-", "no agents", "", ""]],
        colLabels=["#", "agent", "score", "kept"],
        loc="upper center",
        cellLoc="center",
        edges="horizontal",
    )
    shown.auto_set_font_size(False)
    shown.set_fontsize(MIN_FONT)
    shown.scale(1, 1.05)
    for k, i in enumerate(drawn[:18], 1):
        shown[k, 0].set_facecolor(cmap(norm(frame["scores"][i])))
    return fig


def temporal_attention(saved: SavedAttention, position: int, cmap_name: str = "viridis"):
    """The sequence's frames with node attention, and its temporal weights as bars (paper,
    Fig. "Spatial and temporal attention scores"); boxes unlabelled, the colour bar spans
    the agents' scores over the sequence."""
    n = saved.seq_len
    norm, cmap = _norm(_sequence_scores(saved, position)), plt.get_cmap(cmap_name)
    fig = plt.figure(figsize=(DOUBLE_COLUMN, 2.45))
    grid = fig.add_gridspec(2, n + 1, height_ratios=(2.2, 1), width_ratios=(*([1] * n), 0.05), hspace=0.3, wspace=0.05)
    weights = saved.attention["temporal_weights"][position]
    for t in range(n):
        ax = fig.add_subplot(grid[0, t])
        frame = saved.frame(position, t)
        _draw_frame(ax, frame, norm, cmap, lw=1.0)
        ax.set_title(f"frame {frame['frame']}", fontsize=MIN_FONT, pad=2)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), cax=fig.add_subplot(grid[0, n]), label="node\nattention")
    bars = fig.add_subplot(grid[1, :n])
    bars.bar(np.arange(n), weights, 0.6, color=plt.get_cmap("Oranges")(0.3 + 0.7 * weights / max(weights.max(), 1e-9)))
    for t, w in enumerate(weights):
        bars.text(t, w + 0.03, f"{w:.2f}", ha="center", va="bottom", fontsize=MIN_FONT)
    bars.set_xticks(np.arange(n), [f"t-{n - 1 - t}" if t < n - 1 else "t" for t in range(n)])
    bars.set_xlim(-0.5, n - 0.5)
    bars.set_ylim(0, 1.15)
    bars.set_yticks([0, 0.5, 1])
    bars.set_ylabel("temporal\nattention")
    fig.suptitle(
        f"{_title(saved, position)}; {saved.frame(position, 0)['video'][:19]} (dashed: dropped by SAGPool)",
        fontsize=8,
        y=1.0,
    )
    return fig
