"""sglib.data.device_median and DPT's post-processing in torch: the batched box medians equal
np.median's (sglib.data.rids.median_in_boxes) bit for bit, and the serial path's RIDs are
those of its maps (docs/distributed.md, depth section)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sglib.core.errors import InputError
from sglib.data.depth import DptDepth, normalise_rid
from sglib.data.device_median import medians_in_boxes, sorted_medians
from sglib.data.rids import median_in_boxes
from test_depth import offline, tiny_dpt  # noqa: F401 (fixtures)


def random_boxes(rng, count: int, height: int, width: int) -> np.ndarray:
    """Boxes with edges anywhere, on pixel boundaries (float32 k / size) and on the borders."""
    x = np.sort(rng.uniform(0, 1, (count, 2)), axis=1)
    y = np.sort(rng.uniform(0, 1, (count, 2)), axis=1)
    boxes = np.stack([x[:, 0], y[:, 0], x[:, 1], y[:, 1]], axis=1)
    on_edges = rng.random(boxes.shape) < 0.5
    snapped = np.round(boxes * [width, height, width, height]) / [width, height, width, height]
    return np.where(on_edges, snapped, boxes).astype(np.float32)


def test_pixel_counts_odd_and_even_and_edges_match_np_median():
    rng = np.random.default_rng(0)
    height, width = 12, 20
    maps = [rng.random((height, width)).astype(np.float32) for _ in range(3)]
    px = [(4, 3, 5, 4), (4, 3, 6, 4), (4, 3, 7, 4), (4, 3, 8, 5), (0, 0, 20, 12), (6.9, 5.95, 7.1, 6.05)]
    boxes = np.array([[x0 / width, y0 / height, x1 / width, y1 / height] for x0, y0, x1, y1 in px], np.float32)
    got = sorted_medians([torch.from_numpy(m) for m in maps], [boxes, boxes[:2], boxes[3:]])
    for m, b, values in zip(maps, [boxes, boxes[:2], boxes[3:]], got):
        assert values.dtype == np.float32
        np.testing.assert_array_equal(values, median_in_boxes(m, b))
    even = maps[0][3:4, 4:6].ravel()  # 2 pixels: the mean of both, not torch.median's lower one
    assert got[0][1] == np.float32((0.0 + even.min() + even.max()) / 2) != torch.from_numpy(even).median()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_random_maps_and_boxes_match_median_in_boxes_bit_for_bit(dtype):
    rng = np.random.default_rng(1)
    shapes = [(24, 40), (50, 18), (24, 40), (7, 9)]
    maps = [rng.random(shape).astype(dtype) for shape in shapes]
    maps[1][10:20, :] = 0.5  # ties
    boxes = [random_boxes(rng, n, *shape) for n, shape in zip((30, 1, 0, 12), shapes)]
    got = sorted_medians([torch.from_numpy(m) for m in maps], boxes)
    assert [len(v) for v in got] == [30, 1, 0, 12]
    on_cpu = medians_in_boxes([torch.from_numpy(m) for m in maps], boxes)  # numpy's partition
    for m, b, values, numpy_values in zip(maps, boxes, got, on_cpu):
        assert values.dtype == np.float32
        np.testing.assert_array_equal(values, median_in_boxes(m, b))
        np.testing.assert_array_equal(numpy_values, values)


def test_a_nan_in_a_box_gives_nan_as_np_median_does():
    rid_map = np.random.default_rng(2).random((8, 8)).astype(np.float32)
    rid_map[2, 3] = np.nan
    boxes = np.array([[0, 0, 0.5, 0.5], [0.5, 0.5, 1, 1]], np.float32)
    (got,) = sorted_medians([torch.from_numpy(rid_map)], [boxes])
    assert np.isnan(got[0]) and got[1] == np.median(rid_map[4:, 4:])
    np.testing.assert_array_equal(got, median_in_boxes(rid_map, boxes))


def test_no_boxes_at_all_and_maps_that_are_views():
    for medians in (sorted_medians, medians_in_boxes):
        assert [v.shape for v in medians([torch.zeros(4, 4)] * 2, [np.zeros((0, 4))] * 2)] == [(0,), (0,)]
    rid_map = np.random.default_rng(3).random((40, 30)).astype(np.float32)
    boxes = random_boxes(np.random.default_rng(3), 20, 30, 40)
    (got,) = sorted_medians([torch.from_numpy(rid_map).T], [boxes])  # not contiguous
    np.testing.assert_array_equal(got, median_in_boxes(rid_map.T, boxes))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_medians_on_a_gpu_are_those_on_the_cpu():
    rid_map = torch.rand(30, 40, device="cuda")
    boxes = random_boxes(np.random.default_rng(3), 20, 30, 40)
    np.testing.assert_array_equal(
        medians_in_boxes([rid_map], [boxes])[0], median_in_boxes(rid_map.cpu().numpy(), boxes)
    )


def test_normalise_rid_of_a_tensor_is_that_of_its_array():
    raw = np.random.default_rng(4).normal(5.0, 3.0, (16, 24)).astype(np.float32)
    got = normalise_rid(torch.from_numpy(raw))
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float32
    np.testing.assert_array_equal(got.numpy(), normalise_rid(raw))
    with pytest.raises(InputError, match="^frame 3: constant"):
        normalise_rid(torch.ones(4, 4), where="frame 3")


def test_dpt_box_rids_are_the_medians_of_its_maps(tiny_dpt, offline):
    rng = np.random.default_rng(5)
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for shape in ((24, 40, 3), (50, 18, 3), (24, 40, 3))]
    backend = DptDepth(tiny_dpt)
    boxes = [random_boxes(rng, n, *image.shape[:2]) for n, image in zip((5, 8, 3), images)]
    predicted = backend.predict(backend.preprocess(images))
    got = backend.box_rids(predicted, [image.shape[:2] for image in images], boxes)
    for rid_map, b, values in zip(backend.rid_maps(images), boxes, got):
        np.testing.assert_array_equal(values, median_in_boxes(rid_map, b))
