"""Box medians of a batch of RID maps in torch, on the maps' device (DPT's post-processing,
docs/distributed.md, depth section).

The same medians as :func:`sglib.data.rids.median_in_boxes`, bit for bit: a box's pixels are
those of :func:`sglib.data.rids.box_pixels`, and its median np.median's (the middle value
of an odd count, the mean of the two middle values of an even one, NaN where the box holds
a NaN). ``torch.median`` takes the lower middle value, so on a GPU the medians of a batch
come from one segmented sort of every box's pixels (:func:`sorted_medians`); on the CPU,
numpy's partition (linear time) beats a sort: the maps go to
:func:`~sglib.data.rids.median_in_boxes` (paper, Data Preprocessing).
"""

from __future__ import annotations

import numpy as np

from sglib.data.rids import box_pixels, median_in_boxes


def medians_in_boxes(maps: list, boxes: list[np.ndarray]) -> list[np.ndarray]:
    """The median of ``maps[i]`` (a 2-d tensor; all on one device, of one dtype, any sizes) in
    each normalised box of ``boxes[i]`` (M_i, 4), for every frame ``i`` -> float32 arrays
    (M_i,), on the CPU: :func:`sorted_medians` on a GPU, numpy's on the CPU."""
    if not maps or maps[0].device.type == "cpu":
        return [median_in_boxes(m.numpy(), b) for m, b in zip(maps, boxes)]
    return sorted_medians(maps, boxes)


def sorted_medians(maps: list, boxes: list[np.ndarray]) -> list[np.ndarray]:
    """:func:`medians_in_boxes` in torch on the maps' device, from one segmented sort."""
    import torch

    counts = [len(b) for b in boxes]
    if not sum(counts):
        return [np.empty(0, dtype=np.float32) for _ in boxes]
    device = maps[0].device
    starts = np.cumsum([0] + [m.numel() for m in maps])
    pixels = [box_pixels(np.asarray(b, np.float64).reshape(-1, 4), *m.shape) for m, b in zip(maps, boxes)]
    x0, y0, x1, y1 = (np.concatenate(bounds) for bounds in zip(*pixels))
    row = np.repeat([m.shape[1] for m in maps], counts)  # each box's frame width: its row stride
    first = np.repeat(starts[:-1], counts) + y0 * row + x0
    cols, size = x1 - x0, (y1 - y0) * (x1 - x0)
    offset = np.cumsum(size) - size

    def on_device(values: np.ndarray):
        return torch.as_tensor(values, dtype=torch.int64, device=device)

    box = torch.repeat_interleave(on_device(np.arange(len(size))), on_device(size), output_size=int(size.sum()))
    local = torch.arange(len(box), device=device) - on_device(offset)[box]
    width, stride = on_device(cols)[box], on_device(row)[box]
    values = torch.cat([m.reshape(-1) for m in maps])[on_device(first)[box] + (local // width) * stride + local % width]
    by_value = values.sort().indices  # NaN last, as in np.partition
    ordered = values[by_value[box[by_value].sort(stable=True).indices]]  # box by box, each ascending
    start, size = on_device(offset), on_device(size)
    lower, upper, last = ordered[start + (size - 1) // 2], ordered[start + size // 2], ordered[start + size - 1]
    median = torch.where(size % 2 == 1, lower + 0.0, (lower + 0.0 + upper) / 2)  # np.mean's sum: 0 + ...
    median = torch.where(last.isnan(), last, median)
    return np.split(median.cpu().numpy().astype(np.float32), np.cumsum(counts)[:-1])
