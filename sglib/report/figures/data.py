"""Data figures (paper, Dataset and Data Preprocessing): the ego-action count plot on a log
scale, frames with their depth maps and boxes coloured by proximity, and a scene graph
drawn beside its frame."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.core.proximity import PROXIMITY_CLASSES
from sglib.report.figures import PROXIMITY_COLOURS, short_name


def class_counts(frame_counts: dict[str, int], sample_counts: dict[str, int]):
    """Counts of every ego action over annotated frames and over sample labels, log scale."""
    names = list(sample_counts)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(x - 0.2, [frame_counts.get(n, 0) for n in names], 0.4, label="annotated frames", color="#9ecae1")
    ax.bar(x + 0.2, [sample_counts[n] for n in names], 0.4, label="samples (next-frame label)", color="#3182bd")
    ax.set_yscale("log")
    ax.set_xticks(x, [short_name(n) for n in names])
    ax.set_ylabel("count (log scale)")
    ax.set_title("Ego-vehicle actions: strong class imbalance")
    ax.legend()
    fig.tight_layout()
    return fig


def _draw_boxes(ax, boxes, proximity, names, width, height, fontsize=6):
    for box, p, name in zip(boxes, proximity, names):
        x0, y0, x1, y1 = box * np.array([width, height, width, height])
        colour = PROXIMITY_COLOURS[PROXIMITY_CLASSES[p]]
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.8, ec=colour))
        ax.text(x0, y0 - 1, name, color="white", fontsize=fontsize, va="bottom",
                bbox={"facecolor": colour, "alpha": 0.8, "pad": 1, "lw": 0})


def frame_boxes(ann, row: int, proximity: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Boxes, proximity classes and agent names of FrameTable ``row``."""
    ptr = ann.frames.box_ptr
    boxes = ann.boxes.box[ptr[row] : ptr[row + 1]]
    agent = ann.boxes.agent[ptr[row] : ptr[row + 1]]
    names = [ann.labels["agent"][int(a.argmax())] if a.any() else "?" for a in agent]
    return boxes, proximity[ptr[row] : ptr[row + 1]], names


def depth_examples(ann, rows: list[int], images: list[np.ndarray], rid_maps: list[np.ndarray], proximity: np.ndarray):
    """Each frame with boxes coloured by proximity, beside its RID map."""
    fig, axes = plt.subplots(len(rows), 2, figsize=(10, 3.8 * len(rows)), squeeze=False)
    for (ax_img, ax_depth), row, image, rid in zip(axes, rows, images, rid_maps):
        height, width = image.shape[:2]
        ax_img.imshow(image)
        boxes, prox, names = frame_boxes(ann, row, proximity)
        _draw_boxes(ax_img, boxes, prox, names, width, height)
        ax_img.set_title(f"{ann.videos[ann.frames.video[row]]} frame {ann.frames.frame[row]}", fontsize=8)
        shown = ax_depth.imshow(rid, cmap="magma", vmin=0, vmax=1)
        fig.colorbar(shown, ax=ax_depth, fraction=0.035, label="RID")
        ax_depth.set_title("relative inverse depth", fontsize=8)
        for ax in (ax_img, ax_depth):
            ax.set_xticks([])
            ax.set_yticks([])
    handles = [plt.Line2D([], [], color=c, lw=3, label=n) for n, c in PROXIMITY_COLOURS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def scene_graph(ann, row: int, image: np.ndarray, proximity: np.ndarray, graph_edges: np.ndarray, graph_types: np.ndarray):
    """The frame (boxes coloured by proximity) beside its scene graph, drawn ego-centric:
    each agent sits at the bearing of its box centre, nearer rings for nearer proximity;
    edges are coloured by relation (dotted: agent-agent relations)."""
    height, width = image.shape[:2]
    boxes, prox, names = frame_boxes(ann, row, proximity)
    fig, (ax_img, ax_graph) = plt.subplots(1, 2, figsize=(12, 4.6))
    ax_img.imshow(image)
    _draw_boxes(ax_img, boxes, prox, names, width, height, fontsize=7)
    ax_img.set_title(f"{ann.videos[ann.frames.video[row]]} frame {ann.frames.frame[row]}", fontsize=9)
    ax_img.set_xticks([])
    ax_img.set_yticks([])
    bearing = np.pi * (1.0 - (boxes[:, 0] + boxes[:, 2]) / 2)
    ring = np.array([1.0, 0.62, 0.32])[np.clip(prox, 0, 2)] + 0.07 * (np.arange(len(boxes)) % 3)
    centres = np.vstack([[0.0, 0.0], np.c_[ring * np.cos(bearing), ring * np.sin(bearing)]])
    relation_colours = [PROXIMITY_COLOURS[n] for n in PROXIMITY_CLASSES]
    for (src, dst), rel in zip(graph_edges.T, graph_types):
        if src < dst:  # each pair is stored in both directions: draw it once
            proximity_edge = rel < len(PROXIMITY_CLASSES)
            ax_graph.plot(*centres[[src, dst]].T, color=relation_colours[rel] if proximity_edge else "#7f7f7f",
                          lw=1.5, zorder=1, ls="-" if proximity_edge else ":")
    for radius in (0.32, 0.62, 1.0):
        ax_graph.add_patch(plt.Circle((0, 0), radius, fill=False, color="0.85", lw=0.8, zorder=0))
    ax_graph.scatter(*centres[1:].T, s=300, color="#c6dbef", ec="k", zorder=2)
    ax_graph.scatter(*centres[:1].T, s=480, color="#fdae6b", ec="k", zorder=2)
    for (cx, cy), name in zip(centres, ["ego"] + names):
        ax_graph.text(cx, cy, name, ha="center", va="center", fontsize=7, zorder=3)
    ax_graph.set_xlim(-1.3, 1.3)
    ax_graph.set_ylim(-0.15, 1.3)
    ax_graph.set_aspect("equal")
    ax_graph.set_axis_off()
    ax_graph.set_title("scene graph: agents at their bearing, rings by proximity", fontsize=9)
    handles = [plt.Line2D([], [], color=c, lw=2, label=n) for n, c in PROXIMITY_COLOURS.items()]
    ax_graph.legend(handles=handles, loc="upper right", fontsize=7, frameon=False)
    fig.tight_layout()
    return fig
