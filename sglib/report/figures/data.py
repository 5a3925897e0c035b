"""Data figures (paper, Dataset and Data Preprocessing): the ego-action count plot on a log
scale, frames with their depth maps and boxes coloured by proximity, and a scene graph
drawn beside its frame."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sglib.core.proximity import PROXIMITY_CLASSES, RID_TABLE
from sglib.report.figures import DOUBLE_COLUMN, MIN_FONT, PROXIMITY_COLOURS, short_name


def class_counts(frame_counts: dict[str, int], sample_counts: dict[str, int]):
    """Counts of every ego action over annotated frames and over sample labels, log scale,
    beside the paper's RID -> proximity table (paper, combined count-plot figure)."""
    names = list(sample_counts)
    x = np.arange(len(names))
    fig, (ax, ax_table) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.3), gridspec_kw={"width_ratios": (1.5, 1)})
    ax.bar(x - 0.2, [frame_counts.get(n, 0) for n in names], 0.4, label="annotated frames", color="#9ecae1")
    ax.bar(x + 0.2, [sample_counts[n] for n in names], 0.4, label="samples (next-frame label)", color="#3182bd")
    ax.set_yscale("log")
    ax.set_xticks(x, [short_name(n) for n in names])
    ax.set_ylabel("count (log scale)")
    ax.set_title("(a) ego-vehicle actions: strong class imbalance")
    ax.legend(frameon=False, loc="upper right")
    ax.set_ylim(top=ax.get_ylim()[1] * 8)  # room for the legend above the bars
    ax_table.set_axis_off()
    table = ax_table.table(
        cellText=[list(r) for r in RID_TABLE],
        colLabels=["RID", "depth [m]", "proximity"],
        loc="center",
        cellLoc="center",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(MIN_FONT + 1)
    table.scale(1, 1.6)
    for k, (_, _, name) in enumerate(RID_TABLE, 1):
        table[k, 2].set_facecolor(PROXIMITY_COLOURS[name])
        table[k, 2].set_alpha(0.35)
    ax_table.set_title("(b) RID -> proximity (sglib.core.proximity)")
    fig.tight_layout()
    return fig


def _draw_boxes(ax, boxes, proximity, names, width, height, fontsize=MIN_FONT, char_width=0.025):
    """Boxes coloured by proximity, labelled by agent; colliding labels are stacked upwards
    (:func:`sglib.report.figures.attention.label_positions`) with a leader line."""
    from sglib.report.figures.attention import label_positions

    pixels = [box * np.array([width, height, width, height]) for box in boxes]
    spots = label_positions([(b[0], b[1]) for b in pixels], (char_width * width * 6, 0.08 * height))
    for (x0, y0, x1, y1), p, name, (lx, ly) in zip(pixels, proximity, names, spots):
        colour = PROXIMITY_COLOURS[PROXIMITY_CLASSES[p]]
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.2, ec=colour))
        if ly != y0:
            ax.plot([x0, lx], [y0, ly], color=colour, lw=0.6)
        ax.text(
            lx,
            ly - 1,
            name,
            color="white",
            fontsize=fontsize,
            va="bottom",
            bbox={"facecolor": colour, "alpha": 0.85, "pad": 0.8, "lw": 0},
        )


def frame_boxes(ann, row: int, proximity: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Boxes, proximity classes and agent names of FrameTable ``row``."""
    ptr = ann.frames.box_ptr
    boxes = ann.boxes.box[ptr[row] : ptr[row + 1]]
    agent = ann.boxes.agent[ptr[row] : ptr[row + 1]]
    names = [ann.labels["agent"][int(a.argmax())] if a.any() else "?" for a in agent]
    return boxes, proximity[ptr[row] : ptr[row + 1]], names


def depth_examples(ann, rows: list[int], images: list[np.ndarray], rid_maps: list[np.ndarray], proximity: np.ndarray):
    """Each frame with boxes coloured by proximity, beside its RID map."""
    fig, axes = plt.subplots(len(rows), 2, figsize=(DOUBLE_COLUMN, 2.75 * len(rows)), squeeze=False)
    for (ax_img, ax_depth), row, image, rid in zip(axes, rows, images, rid_maps):
        height, width = image.shape[:2]
        ax_img.imshow(image)
        boxes, prox, names = frame_boxes(ann, row, proximity)
        _draw_boxes(ax_img, boxes, prox, names, width, height)
        ax_img.set_title(f"{ann.videos[ann.frames.video[row]]} frame {ann.frames.frame[row]}")
        shown = ax_depth.imshow(rid, cmap="magma", vmin=0, vmax=1)
        fig.colorbar(shown, ax=ax_depth, fraction=0.035, label="RID")
        ax_depth.set_title("relative inverse depth")
        for ax in (ax_img, ax_depth):
            ax.set_xticks([])
            ax.set_yticks([])
    handles = [plt.Line2D([], [], color=c, lw=3, label=n) for n, c in PROXIMITY_COLOURS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def scene_graph(
    ann, row: int, image: np.ndarray, proximity: np.ndarray, graph_edges: np.ndarray, graph_types: np.ndarray
):
    """The frame (boxes coloured by proximity) beside its scene graph, drawn ego-centric:
    each agent sits at the bearing of its box centre, nearer rings for nearer proximity;
    edges are coloured by relation (dotted: agent-agent relations)."""
    height, width = image.shape[:2]
    boxes, prox, names = frame_boxes(ann, row, proximity)
    fig, (ax_img, ax_graph) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.9))
    ax_img.imshow(image)
    _draw_boxes(ax_img, boxes, prox, names, width, height)
    ax_img.set_title(f"{ann.videos[ann.frames.video[row]]} frame {ann.frames.frame[row]}")
    ax_img.set_xticks([])
    ax_img.set_yticks([])
    bearing = np.pi * (1.0 - (boxes[:, 0] + boxes[:, 2]) / 2)
    ring = np.array([1.0, 0.62, 0.32])[np.clip(prox, 0, 2)] + 0.07 * (np.arange(len(boxes)) % 3)
    centres = np.vstack([[0.0, 0.0], np.c_[ring * np.cos(bearing), ring * np.sin(bearing)]])
    relation_colours = [PROXIMITY_COLOURS[n] for n in PROXIMITY_CLASSES]
    for (src, dst), rel in zip(graph_edges.T, graph_types):
        if src < dst:  # each pair is stored in both directions: draw it once
            proximity_edge = rel < len(PROXIMITY_CLASSES)
            ax_graph.plot(
                *centres[[src, dst]].T,
                color=relation_colours[rel] if proximity_edge else "#7f7f7f",
                lw=1.5,
                zorder=1,
                ls="-" if proximity_edge else ":",
            )
    for radius in (0.32, 0.62, 1.0):
        ax_graph.add_patch(plt.Circle((0, 0), radius, fill=False, color="0.85", lw=0.8, zorder=0))
    ax_graph.scatter(*centres[1:].T, s=260, color="#c6dbef", ec="k", zorder=2)
    ax_graph.scatter(*centres[:1].T, s=480, color="#fdae6b", ec="k", zorder=2)
    for (cx, cy), name in zip(centres, ["ego"] + names):
        ax_graph.text(cx, cy, name, ha="center", va="center", fontsize=7, zorder=3)
    ax_graph.set_xlim(-1.3, 1.3)
    ax_graph.set_ylim(-0.15, 1.3)
    ax_graph.set_aspect("equal")
    ax_graph.set_axis_off()
    ax_graph.set_title("scene graph: agents at their bearing, rings by proximity")
    handles = [plt.Line2D([], [], color=c, lw=2, label=n) for n, c in PROXIMITY_COLOURS.items()]
    ax_graph.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, -0.05), frameon=False)
    fig.tight_layout()
    return fig
