"""sglib.core.proximity, sglib.data.depth and sglib.data.estimate: thresholds, box medians, the
backends, the shared normalisation rule, the estimated backend's calibrated error model, the
sharded RID cache and its provenance."""

from __future__ import annotations

import shutil
import socket
from fractions import Fraction

import cv2
import numpy as np
import pytest

from sglib.data import depth, estimate as error_model, rids
from sglib.data.depth import (
    DptDepth,
    EstimatedDepth,
    FileDepth,
    GroundDepth,
    make_backend,
    normalise_rid,
)
from sglib.data.rids import box_rids, median_in_boxes
from sglib.core.errors import InputError
from sglib.core.proximity import NEAR, NEAR_COLLISION, VISIBLE, proximity_from_rid
from sglib.data.road import load_annotations

A, B = 0, 1  # video indices of road_mini's videos A and B (its README; names sort in that order)


def row_of(ann, video: int, frame: int) -> int:
    rows = np.flatnonzero((ann.frames.video == video) & (ann.frames.frame == frame))
    assert len(rows) == 1, (video, frame)
    return int(rows[0])


def boxes_of(ann, row: int) -> np.ndarray:
    ptr = ann.frames.box_ptr
    return ann.boxes.box[ptr[row] : ptr[row + 1]]


def box_rows_with_boxes(ann) -> np.ndarray:
    return np.flatnonzero(np.diff(ann.frames.box_ptr) > 0)


def reference_median(rid_map: np.ndarray, box_px) -> float:
    """Median over the pixels a box overlaps with positive area; box in exact pixel units."""
    height, width = rid_map.shape
    x0, y0, x1, y1 = (Fraction(float(v)) for v in box_px)
    cols = [c for c in range(width) if c < x1 and c + 1 > x0]
    rows = [r for r in range(height) if r < y1 and r + 1 > y0]
    return float(np.median([rid_map[r, c] for r in rows for c in cols]))


def normalised(box_px, height: int, width: int) -> list[float]:
    x0, y0, x1, y1 = (Fraction(float(v)) for v in box_px)
    return [float(x0 / width), float(y0 / height), float(x1 / width), float(y1 / height)]


def write_png(path, rid_map: np.ndarray) -> np.ndarray:
    """Store a RID map as uint16 = RID * 65535; return the RID map as read back."""
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = np.round(np.clip(rid_map, 0, 1) * 65535).astype(np.uint16)
    assert cv2.imwrite(str(path), stored)
    return stored.astype(np.float32) / 65535.0


def write_jpg(path, height: int, width: int, seed: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    assert cv2.imwrite(str(path), image)


# --- proximity thresholds -------------------------------------------------------------------


@pytest.mark.parametrize(
    "rid, expected",
    [
        (0.0, VISIBLE),
        (0.1, VISIBLE),
        (0.15, VISIBLE),
        (0.150001, NEAR),
        (0.2, NEAR),
        (0.30, NEAR),
        (0.300001, NEAR_COLLISION),
        (0.31, NEAR_COLLISION),
        (0.5, NEAR_COLLISION),
        (1.0, NEAR_COLLISION),
    ],
)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_proximity_at_and_around_the_paper_thresholds(rid, expected, dtype):
    assert proximity_from_rid(np.array([rid], dtype=dtype)).tolist() == [expected]


def test_proximity_of_integers_scalars_and_arrays():
    assert proximity_from_rid(np.array([0, 1])).tolist() == [VISIBLE, NEAR_COLLISION]
    assert int(proximity_from_rid(0.15)) == VISIBLE
    out = proximity_from_rid(np.float32([[0.15, 0.16], [0.30, 0.31]]))
    assert out.dtype == np.int64 and out.tolist() == [[VISIBLE, NEAR], [NEAR, NEAR_COLLISION]]


# --- median in boxes -----------------------------------------------------------------------

BOXES_PX = [
    (0, 0, 20, 12),  # the whole map
    (0, 0, 5, 4),  # touching the top-left border
    (15, 8, 20, 12),  # touching the bottom-right border
    (3.5, 2.25, 9.5, 7.75),  # edges inside pixels
    (4, 3, 5, 4),  # exactly one pixel
    (6.2, 5.3, 6.4, 5.6),  # smaller than a pixel, inside one
    (6.9, 5.95, 7.1, 6.05),  # smaller than a pixel, across a corner: 4 pixels
    (19.7, 11.8, 20, 12),  # smaller than a pixel, in the bottom-right corner
    (0, 11.5, 0.25, 12),  # smaller than a pixel, in the bottom-left corner
    (2, 0, 18, 1),  # one row on the top border
]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_median_in_boxes_matches_np_median(dtype):
    height, width = 12, 20
    rid_map = np.random.default_rng(0).random((height, width)).astype(np.float32)
    boxes = np.array([normalised(b, height, width) for b in BOXES_PX], dtype=dtype)
    expected = [reference_median(rid_map, b) for b in BOXES_PX]
    got = median_in_boxes(rid_map, boxes)
    assert got.dtype == np.float32 and got.shape == (len(BOXES_PX),)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7)


def test_median_of_a_single_pixel_is_that_pixel():
    rid_map = np.arange(12 * 20, dtype=np.float32).reshape(12, 20)
    assert median_in_boxes(rid_map, np.array([normalised((4, 3, 5, 4), 12, 20)]))[0] == rid_map[3, 4]
    # a box smaller than a pixel on a pixel corner takes the 4 pixels around it
    got = median_in_boxes(rid_map, np.array([normalised((6.9, 5.95, 7.1, 6.05), 12, 20)]))[0]
    assert got == np.median(rid_map[5:7, 6:8])


def test_float32_box_edges_on_pixel_boundaries_take_no_extra_pixel():
    """ROAD-sized images: float32 k/960 * 960 is not always k (e.g. 0.7 * 100 = 69.99999881)."""
    height, width = 960, 100
    rid_map = np.arange(height * width, dtype=np.float32).reshape(height, width)
    r = np.arange(height)
    c = r % width
    boxes = np.stack([c / width, r / height, (c + 1) / width, (r + 1) / height], axis=1).astype(np.float32)
    np.testing.assert_array_equal(median_in_boxes(rid_map, boxes), rid_map[r, c])


def test_median_of_no_boxes_is_empty():
    out = median_in_boxes(np.zeros((4, 4), np.float32), np.zeros((0, 4), np.float32))
    assert out.shape == (0,)


# --- normalise -----------------------------------------------------------------------------


def test_normalise_rid_maps_to_unit_range():
    raw = np.random.default_rng(1).normal(5.0, 3.0, (16, 24))
    out = normalise_rid(raw)
    assert out.dtype == np.float32 and out.shape == raw.shape
    assert out.min() == 0.0 and out.max() == 1.0
    np.testing.assert_allclose(out, (raw - raw.min()) / (raw.max() - raw.min()), atol=1e-6)
    assert out.flat[raw.argmin()] == 0.0 and out.flat[raw.argmax()] == 1.0


@pytest.mark.parametrize("values", [np.full((5, 7), 3.25), np.array([[1e-300, 2e-300]]), np.array([[0.0, np.nan]])])
def test_a_constant_or_underflowing_map_is_an_error_naming_it(values):
    with pytest.raises(InputError, match=r"^frame 7 of v: constant or underflowing inverse depth"):
        normalise_rid(values, where="frame 7 of v")


# --- FileDepth -----------------------------------------------------------------------------


def depth_png(ann, video: int, frame: int):
    return ann.root / "depth" / ann.videos[video] / f"{frame:05d}.png"


def test_file_depth_box_rids(road_copy):
    ann = load_annotations(road_copy)
    height, width = 24, 32
    rows = box_rows_with_boxes(ann)
    rng = np.random.default_rng(2)
    maps = {}
    for r in rows:
        video, frame = int(ann.frames.video[r]), int(ann.frames.frame[r])
        maps[r] = write_png(depth_png(ann, video, frame), rng.random((height, width)))
    maps = {r: normalise_rid(m) for r, m in maps.items()}  # the one rule: per-frame min-max
    backend = FileDepth()
    assert backend.depth_path(ann, rows[0]) == depth_png(ann, A, 1)
    r0 = rows[0]
    np.testing.assert_array_equal(backend.rid_map(ann, r0), maps[r0])
    assert backend.rid_map(ann, r0).dtype == np.float32
    got = backend.frame_rids(ann, rows)
    assert len(got) == len(rows)
    for r, values in zip(rows, got):
        boxes = boxes_of(ann, r)
        expected = [
            reference_median(maps[r], (b[0] * width, b[1] * height, b[2] * width, b[3] * height)) for b in boxes
        ]
        np.testing.assert_allclose(values, expected, atol=1e-6)
    rid = box_rids(ann, rows, backend)
    assert not np.isnan(rid).any()  # every box sits on a frame with boxes
    np.testing.assert_array_equal(rid, np.concatenate(got))


def test_file_depth_on_a_constant_map_is_an_error_naming_the_file_and_frame(road_copy):
    """A constant map has no range, so no relative depth: one line naming the PNG and its frame."""
    ann = load_annotations(road_copy)
    row = row_of(ann, A, 6)
    path = depth_png(ann, A, 6)
    write_png(path, np.full((10, 10), 0.25))
    with pytest.raises(InputError, match="constant or underflowing") as caught:
        FileDepth().frame_rids(ann, [row])
    message = str(caught.value)
    assert message.startswith(f"{path} (video {ann.videos[A]} frame 6)") and "\n" not in message


def test_dpt_constant_output_is_an_error_naming_the_frame(road_copy, tiny_dpt, offline, monkeypatch):
    import torch

    ann = load_annotations(road_copy)
    row = row_of(ann, A, 6)
    write_jpg(ann.image_path(row), 24, 40, seed=0)
    backend = DptDepth(tiny_dpt)
    monkeypatch.setattr(backend, "predict", lambda pixel_values: torch.zeros(len(pixel_values), 8, 8))
    with pytest.raises(InputError, match=f"^{ann.image_path(row)} \\(video {ann.videos[A]} frame 6\\): constant"):
        backend.frame_rids(ann, np.array([row]))


def test_file_depth_normalises_min_max(road_copy):
    """A stored map from 0.2 to 0.6 reads as 0 to 1; mini-ROAD's maps (sky 0, max 1) read unchanged."""
    ann = load_annotations(road_copy)
    row = row_of(ann, A, 1)
    ramp = np.linspace(0.2, 0.6, 12 * 16).reshape(12, 16)
    stored = write_png(depth_png(ann, A, 1), ramp)
    got = FileDepth().rid_map(ann, row)
    assert got.min() == 0.0 and got.max() == 1.0
    np.testing.assert_allclose(got, (stored - stored.min()) / (stored.max() - stored.min()), atol=1e-6)
    exact = write_png(
        depth_png(ann, A, 1), np.concatenate([np.zeros((4, 16)), np.linspace(0.1, 1, 8 * 16).reshape(8, 16)])
    )
    np.testing.assert_allclose(FileDepth().rid_map(ann, row), exact, atol=1e-7)


def test_file_depth_frame_without_boxes_needs_no_png(road_copy):
    ann = load_annotations(road_copy)
    (values,) = FileDepth().frame_rids(ann, [row_of(ann, A, 16)])
    assert values.shape == (0,)


def test_file_depth_missing_png_names_file_video_and_frame(road_copy):
    ann = load_annotations(road_copy)
    (road_copy / "depth" / ann.videos[A]).mkdir(parents=True)
    with pytest.raises(InputError) as error:
        FileDepth().frame_rids(ann, [row_of(ann, A, 6)])
    message = str(error.value)
    assert str(depth_png(ann, A, 6)) in message
    assert f"video {ann.videos[A]} frame 6" in message


def test_file_depth_rejects_an_8_bit_png(road_copy):
    ann = load_annotations(road_copy)
    path = depth_png(ann, A, 6)
    path.parent.mkdir(parents=True)
    cv2.imwrite(str(path), np.full((8, 8), 200, dtype=np.uint8))
    with pytest.raises(InputError, match="uint16") as error:
        FileDepth().rid_map(ann, row_of(ann, A, 6))
    assert str(path) in str(error.value)


# --- GroundDepth ---------------------------------------------------------------------------


def test_ground_depth_from_box_bottom_edges(road_ann):
    rows = box_rows_with_boxes(road_ann)
    got = dict(zip(rows, GroundDepth().frame_rids(road_ann, rows)))
    # A01b1 ymax 0.6, A06b1 0.61 / A06b2 0.7, A11b1 1.0, A21b1 0.6 / A21b2 0.12 (above the horizon)
    np.testing.assert_allclose(got[row_of(road_ann, A, 1)], [0.2], atol=1e-6)
    np.testing.assert_allclose(got[row_of(road_ann, A, 6)], [0.22, 0.4], atol=1e-6)
    np.testing.assert_allclose(got[row_of(road_ann, A, 11)], [1.0], atol=1e-6)
    np.testing.assert_allclose(got[row_of(road_ann, A, 21)], [0.2, 0.0], atol=1e-6)
    for r, values in got.items():
        ymax = boxes_of(road_ann, r)[:, 3]
        np.testing.assert_allclose(values, np.clip((ymax - 0.5) / 0.5, 0, 1), atol=1e-6)
    low = GroundDepth(horizon=0.1).frame_rids(road_ann, [row_of(road_ann, A, 21)])[0]
    np.testing.assert_allclose(low, [(0.6 - 0.1) / 0.9, (0.12 - 0.1) / 0.9], atol=1e-6)


def test_ground_rid_map_needs_an_image(road_copy):
    ann = load_annotations(road_copy)
    height, width = 30, 40
    row = row_of(ann, A, 1)
    write_jpg(ann.image_path(row), height, width, seed=0)
    rid_map = GroundDepth().rid_map(ann, row)
    assert rid_map.shape == (height, width)
    assert not rid_map[: height // 2].any()  # zero above the horizon
    assert rid_map[-1].tolist() == [1.0] * width  # one at the bottom
    assert (np.diff(rid_map[:, 0]) >= 0).all() and (rid_map == rid_map[:, :1]).all()
    # a box whose bottom edge is on a row boundary reads the map on its bottom row
    (box,) = boxes_of(ann, row)  # ymax 0.6 = 18 / 30
    assert rid_map[17, 0] == pytest.approx(GroundDepth().frame_rids(ann, [row])[0][0], abs=1e-6)


def test_ground_rid_map_missing_image_names_the_file(road_copy):
    ann = load_annotations(road_copy)
    row = row_of(ann, A, 6)
    with pytest.raises(InputError) as error:
        GroundDepth().rid_map(ann, row)
    assert str(ann.image_path(row)) in str(error.value)
    assert f"video {ann.videos[A]} frame 6" in str(error.value)


# --- DptDepth with a tiny random model -----------------------------------------------------


def save_tiny_dpt(folder, seed: int = 0):
    """A randomly initialised, tiny DPT saved like a downloaded checkpoint (never downloaded)."""
    import torch
    from transformers import DPTConfig, DPTForDepthEstimation, DPTImageProcessor

    config = DPTConfig(
        hidden_size=32,
        num_hidden_layers=4,
        num_attention_heads=2,
        intermediate_size=37,
        image_size=32,
        patch_size=8,
        backbone_out_indices=[0, 1, 2, 3],
        neck_hidden_sizes=[8, 8, 16, 16],
        reassemble_factors=[4, 2, 1, 0.5],
        fusion_hidden_size=16,
    )
    with torch.random.fork_rng():  # seeded, without touching the other tests' RNG state
        torch.manual_seed(seed)
        DPTForDepthEstimation(config).save_pretrained(folder)
    DPTImageProcessor(size={"height": 32, "width": 32}).save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def tiny_dpt(tmp_path_factory):
    return save_tiny_dpt(tmp_path_factory.mktemp("tiny-dpt"))


@pytest.fixture
def offline(monkeypatch):
    """No network: HF offline mode, and any internet socket connection fails the test (local
    sockets, e.g. of DataLoader workers, stay allowed)."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TRANSFORMERS_OFFLINE", "1")
    connect, connect_ex = socket.socket.connect, socket.socket.connect_ex

    def refusing(local):
        def guarded(self, *args, **kwargs):
            if self.family in (socket.AF_INET, socket.AF_INET6):
                raise AssertionError(f"network access attempted: {args}")
            return local(self, *args, **kwargs)

        return guarded

    monkeypatch.setattr(socket.socket, "connect", refusing(connect))
    monkeypatch.setattr(socket.socket, "connect_ex", refusing(connect_ex))


def test_dpt_depth_with_a_tiny_random_model(tiny_dpt, offline, road_copy):
    ann = load_annotations(road_copy)
    height, width = 24, 40
    frames = (1, 6, 11, 16)  # 16 has no boxes
    rows = [row_of(ann, A, f) for f in frames]
    for seed, r in enumerate(rows):
        write_jpg(ann.image_path(r), height, width, seed)
    backend = DptDepth(tiny_dpt, batch_size=2)
    assert backend.name == "dpt"

    maps = [backend.rid_map(ann, r) for r in rows]
    for rid_map in maps:
        assert rid_map.shape == (height, width) and rid_map.dtype == np.float32
        assert rid_map.min() == 0.0 and rid_map.max() == 1.0
    assert not np.array_equal(maps[0], maps[1])  # the map depends on the image

    got = backend.frame_rids(ann, np.array(rows))
    assert [len(v) for v in got] == [1, 2, 1, 0]
    for r, rid_map, values in zip(rows, maps, got):
        np.testing.assert_allclose(values, median_in_boxes(rid_map, boxes_of(ann, r)), atol=1e-5)
        assert ((values >= 0) & (values <= 1)).all()

    again = backend.frame_rids(ann, np.array(rows))
    for first, second in zip(got, again):
        np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(backend.rid_map(ann, rows[0]), maps[0])


def test_dpt_rid_maps_keep_each_image_resolution(tiny_dpt, offline):
    rng = np.random.default_rng(5)
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for shape in ((24, 40, 3), (50, 18, 3))]
    maps = DptDepth(tiny_dpt).rid_maps(images)
    assert [m.shape for m in maps] == [(24, 40), (50, 18)]
    assert all(m.min() == 0.0 and m.max() == 1.0 for m in maps)


def test_dpt_folder_without_config_is_an_input_error(tmp_path, offline):
    (tmp_path / "weights").mkdir()
    with pytest.raises(InputError, match="config.json") as error:
        DptDepth(tmp_path / "weights")
    assert str(tmp_path / "weights") in str(error.value)
    with pytest.raises(InputError):
        DptDepth(tmp_path / "absent")


def test_dpt_precision_and_device(tiny_dpt, offline):
    import torch

    images = [np.random.default_rng(6).integers(0, 256, (24, 40, 3), dtype=np.uint8)]
    exact = DptDepth(tiny_dpt).rid_maps(images)[0]
    mixed = DptDepth(tiny_dpt, precision="bf16-mixed", device="auto")
    assert mixed.device == ("cuda" if torch.cuda.is_available() else "cpu")
    (rid_map,) = mixed.rid_maps(images)
    assert rid_map.dtype == np.float32 and rid_map.min() == 0.0 and rid_map.max() == 1.0
    assert not np.array_equal(rid_map, exact) and np.abs(rid_map - exact).mean() < 0.1
    with pytest.raises(InputError, match="precision"):
        DptDepth(tiny_dpt, precision="8-true")
    with pytest.raises(InputError, match="device"):
        DptDepth(tiny_dpt, device="tpu")
    with pytest.raises(InputError, match="batch size"):
        DptDepth(tiny_dpt, batch_size=0)
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="no CUDA GPU"):
            DptDepth(tiny_dpt, device="cuda")


def test_dpt_cache_follows_the_weights_content(road_copy, tmp_path, cache, offline, monkeypatch):
    """Weights replaced under the same path: recomputed; moved with the same content: reused."""
    from sglib.core.config import DataConfig
    from sglib.data.dataset import depth_fingerprint

    ann, digests = load_annotations(road_copy), cache.digests
    rows = np.array([row_of(ann, A, f) for f in (1, 6)])
    for seed, r in enumerate(rows):
        write_jpg(ann.image_path(r), 24, 40, seed)
    weights = save_tiny_dpt(tmp_path / "weights", seed=0)
    backend = DptDepth(weights)
    first = box_rids(ann, rows, backend, rids.rid_cache_dir(ann, backend, cache))
    key = depth_fingerprint(DataConfig(depth_backend="dpt", dpt_weights=str(weights)), road_copy, digests)

    moved = tmp_path / "moved"
    weights.rename(moved)
    reused = DptDepth(moved)
    folder = rids.rid_cache_dir(ann, backend, cache)  # the loaded model's key, its weights since moved
    assert rids.rid_cache_dir(ann, reused, cache) == folder
    monkeypatch.setattr(reused, "shard_rids", lambda ann, shards: pytest.fail("recomputed with the same weights"))
    np.testing.assert_array_equal(box_rids(ann, rows, reused, rids.rid_cache_dir(ann, reused, cache)), first)
    assert depth_fingerprint(DataConfig(depth_backend="dpt", dpt_weights=str(moved)), road_copy, digests) == key

    shutil.rmtree(moved)
    save_tiny_dpt(moved, seed=1)  # other weights under the same path
    replaced = DptDepth(moved)
    assert rids.rid_cache_dir(ann, replaced, cache) != folder
    assert rids.rid_cache_dir(ann, backend, cache) == folder  # a loaded model keeps the key of what it loaded
    again = box_rids(ann, rows, replaced, rids.rid_cache_dir(ann, replaced, cache))
    assert not np.allclose(again[boxes_in(ann, rows)], first[boxes_in(ann, rows)])
    assert depth_fingerprint(DataConfig(depth_backend="dpt", dpt_weights=str(moved)), road_copy, digests) != key
    with pytest.raises(InputError, match="no DPT weights"):
        depth_fingerprint(DataConfig(depth_backend="dpt", dpt_weights=str(tmp_path / "absent")), road_copy, digests)


# --- make_backend --------------------------------------------------------------------------


def test_auto_estimates_on_mini_road_only(road_copy):
    """auto simulates DPT's error on mini-ROAD only; a user's own maps are used as they are."""
    ann = load_annotations(road_copy)
    assert isinstance(make_backend("auto", ann), GroundDepth)
    (road_copy / "depth").mkdir()
    assert depth.resolve_backend("auto", ann) == "files" and isinstance(make_backend("auto", ann), FileDepth)
    with pytest.raises(InputError, match="mini-ROAD only") as error:
        make_backend("estimated", ann)
    assert str(road_copy) in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(InputError, match="mini-ROAD only"):
        depth.backend_tag("estimated", ann)
    (road_copy / depth.MINI_ROAD_META).write_text("{}")
    assert isinstance(make_backend("auto", ann), EstimatedDepth)
    assert isinstance(make_backend("estimated", ann), EstimatedDepth)
    assert isinstance(make_backend("ground", ann), GroundDepth)
    assert isinstance(make_backend("files", ann), FileDepth)
    assert depth.resolve_backend("auto", ann) == "estimated" and depth.resolve_backend("files", ann) == "files"


def test_auto_on_a_folder_with_maps_never_simulates(road_copy):
    """A user's maps under depth/ give the box medians of the stored maps, bit for bit."""
    ann = load_annotations(road_copy)
    write_depth_pngs(ann)
    rows = box_rows_with_boxes(ann)
    auto = make_backend("auto", ann)
    for got, exact in zip(auto.frame_rids(ann, rows), FileDepth().frame_rids(ann, rows)):
        np.testing.assert_array_equal(got, exact)


def test_estimated_backend_takes_the_mini_road_seed(road_copy):
    ann = load_annotations(road_copy)
    (road_copy / "depth").mkdir()
    (road_copy / depth.MINI_ROAD_META).write_text("{}")
    assert make_backend("estimated", ann).seed == 0  # no seed recorded
    (road_copy / depth.MINI_ROAD_META).write_text('{"seed": 7}')
    backend = make_backend("auto", ann)
    assert backend.seed == 7 and "seed7" in backend.cache_tag
    assert depth.backend_tag("auto", ann) == backend.cache_tag
    assert depth.backend_tag("files", ann) == FileDepth().cache_tag and depth.backend_tag("ground", ann) == "ground"


def test_make_backend_auto_takes_dpt_with_weights(road_copy, tiny_dpt, offline):
    ann = load_annotations(road_copy)
    assert isinstance(make_backend("auto", ann, str(tiny_dpt)), DptDepth)
    assert isinstance(make_backend("dpt", ann, str(tiny_dpt)), DptDepth)


def test_make_backend_errors(road_ann):
    with pytest.raises(InputError, match="dpt_weights"):
        make_backend("dpt", road_ann)
    with pytest.raises(InputError, match="midas"):
        make_backend("midas", road_ann)


# --- box_rids: the sharded cache ----------------------------------------------------------


class CountingBackend(depth.Backend):
    """A backend that records the rows it is asked for and returns a constant RID."""

    name = "counting"

    def __init__(self, value: float, fail_after: int | None = None):
        self.value = value
        self.fail_after = fail_after  # shards computed before an interruption
        self.calls: list[list[int]] = []

    def frame_rids(self, ann, rows):
        if self.fail_after is not None and len(self.calls) == self.fail_after:
            raise KeyboardInterrupt
        self.calls.append([int(r) for r in rows])
        ptr = ann.frames.box_ptr
        return [np.full(ptr[r + 1] - ptr[r], self.value, dtype=np.float32) for r in rows]

    def input_digest(self, ann, digests):
        return None


def boxes_in(ann, rows) -> np.ndarray:
    mask = np.zeros(len(ann.boxes.box), dtype=bool)
    for r in rows:
        mask[ann.frames.box_ptr[r] : ann.frames.box_ptr[r + 1]] = True
    return mask


def shard_files(folder) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def test_box_rids_cache_computes_only_new_frames(road_ann, tmp_path):
    cache = tmp_path / "cache" / "depth" / "key"  # the folder does not exist yet
    first_rows = [row_of(road_ann, A, f) for f in (11, 1, 6, 1, 16)]  # unsorted, repeated, 16 without boxes
    backend = CountingBackend(0.25)
    rid = box_rids(road_ann, first_rows, backend, cache)
    assert backend.calls == [[row_of(road_ann, A, f) for f in (1, 6, 11)]]  # one shard: video A
    assert shard_files(cache) == [f"{road_ann.videos[A]}/1-11.npz"]
    first = boxes_in(road_ann, first_rows)
    assert (rid[first] == 0.25).all() and np.isnan(rid[~first]).all()

    again = CountingBackend(0.75)
    np.testing.assert_array_equal(box_rids(road_ann, first_rows, again, cache), rid)
    assert again.calls == []  # every frame was done

    more_rows = first_rows + [row_of(road_ann, A, 21), row_of(road_ann, B, 6)]
    rid2 = box_rids(road_ann, more_rows, again, cache)
    assert again.calls == [[row_of(road_ann, A, 21)], [row_of(road_ann, B, 6)]]  # a shard per video
    new = boxes_in(road_ann, more_rows) & ~first
    assert (rid2[first] == 0.25).all() and (rid2[new] == 0.75).all()
    assert np.isnan(rid2[~(first | new)]).all()
    assert len(shard_files(cache)) == 3

    # without a cache folder, every call computes
    uncached = CountingBackend(0.5)
    box_rids(road_ann, first_rows, uncached)
    box_rids(road_ann, first_rows, uncached)
    assert len(uncached.calls) == 2


def test_shards_hold_at_most_shard_frames(road_ann, monkeypatch):
    monkeypatch.setattr(rids, "SHARD_FRAMES", 2)
    rows = box_rows_with_boxes(road_ann)
    shards = rids.plan_shards(road_ann, rows[::-1])
    assert np.array_equal(np.concatenate(shards), np.sort(rows))
    assert all(len(s) <= 2 and len(set(road_ann.frames.video[s])) == 1 for s in shards)


def test_box_rids_of_another_tag_or_other_boxes_are_recomputed(road_ann, tmp_path):
    """A shard written under another normalisation, error model or seed is redone; so is a frame
    whose boxes are not the annotation's (skip_bad_boxes), and an unreadable shard."""
    cache = tmp_path / "rids"
    rows = [row_of(road_ann, A, 1), row_of(road_ann, A, 6)]
    box_rids(road_ann, rows, CountingBackend(0.25), cache)
    tagged = CountingBackend(0.5)
    tagged.cache_tag = "counting/v2"
    assert (box_rids(road_ann, rows, tagged, cache)[boxes_in(road_ann, rows)] == 0.5).all()
    assert tagged.calls == [rows]

    (shard,) = [p for p in cache.rglob("*.npz")]
    with np.load(shard) as stored:
        arrays = {k: stored[k] for k in stored.files}
    arrays["box"] = arrays["box"].copy()
    arrays["box"][0] += 0.01  # frame 1's box moved: its RID no longer applies; frame 6's does
    with open(shard, "wb") as handle:
        np.savez(handle, **arrays)
    moved = CountingBackend(0.75)
    moved.cache_tag = "counting/v2"
    rid = box_rids(road_ann, rows, moved, cache)
    assert moved.calls == [[rows[0]]]
    assert (rid[boxes_in(road_ann, rows[:1])] == 0.75).all() and (rid[boxes_in(road_ann, rows[1:])] == 0.5).all()

    for path in cache.rglob("*.npz"):
        path.write_bytes(b"PK\x03\x04 half an archive")
    broken = CountingBackend(0.125)
    broken.cache_tag = "counting/v2"
    assert (box_rids(road_ann, rows, broken, cache)[boxes_in(road_ann, rows)] == 0.125).all()
    assert broken.calls == [rows]


def test_interrupted_box_rids_keeps_finished_shards(road_ann, tmp_path, monkeypatch):
    """Interrupted after the first shard, a rerun computes only the missing shards, and the
    result equals an uninterrupted run's."""
    monkeypatch.setattr(rids, "SHARD_FRAMES", 2)
    rows = box_rows_with_boxes(road_ann)
    shards = rids.plan_shards(road_ann, rows)
    assert len(shards) >= 3
    cache = tmp_path / "rids"
    with pytest.raises(KeyboardInterrupt):
        box_rids(road_ann, rows, CountingBackend(0.25, fail_after=1), cache)
    assert len(shard_files(cache)) == 1
    rerun = CountingBackend(0.25)
    rid = box_rids(road_ann, rows, rerun, cache)
    assert rerun.calls == [s.tolist() for s in shards[1:]]
    np.testing.assert_array_equal(rid, box_rids(road_ann, rows, CountingBackend(0.25), tmp_path / "whole"))
    assert shard_files(cache) == shard_files(tmp_path / "whole")


def test_interrupted_shard_write_leaves_no_partial_file(road_ann, tmp_path, monkeypatch):
    folder = tmp_path / "depth"
    rows = [row_of(road_ann, A, 1)]

    def interrupted(handle, **arrays):
        handle.write(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(rids.np, "savez", interrupted)
        with pytest.raises(KeyboardInterrupt):
            box_rids(road_ann, rows, CountingBackend(0.25), folder)
    assert shard_files(folder) == []  # no shard, no temp file left behind either
    retry = CountingBackend(0.25)
    box_rids(road_ann, rows, retry, folder)
    assert retry.calls == [rows] and len(shard_files(folder)) == 1


def test_rid_cache_dir_is_keyed_by_content_never_by_path(road_copy, tmp_path, cache):
    """Maps replaced under the same path: another cache; the same maps in another folder: the same."""
    ann = load_annotations(road_copy)
    write_depth_pngs(ann, seed=0)
    first = rids.rid_cache_dir(ann, FileDepth(), cache)
    assert first.parent == cache.root / "depth"
    assert rids.rid_cache_dir(ann, FileDepth(), cache) == first
    assert rids.rid_cache_dir(ann, GroundDepth(), cache) != first
    copy = tmp_path / "elsewhere"
    shutil.copytree(road_copy, copy)
    assert rids.rid_cache_dir(load_annotations(copy), FileDepth(), cache) == first
    write_depth_pngs(ann, seed=1)
    assert rids.rid_cache_dir(ann, FileDepth(), cache) != first


# --- estimated backend: the calibrated error model ----------------------------------------

H, W, CY, FOCAL, CAM_H = 240, 320, 0.42 * 240, 200.0, 1.5  # mini-ROAD's camera
#: (left pixel, depth m, width m, height m): cars 1.8 x 1.5 m, pedestrians 0.6 x 1.7 m, side by side
FRAME_BOXES = (
    (0, 3, 1.8, 1.5),
    (130, 5, 0.6, 1.7),
    (160, 8, 1.8, 1.5),
    (210, 12, 0.6, 1.7),
    (225, 20, 1.8, 1.5),
    (250, 30, 0.6, 1.7),
    (260, 45, 1.8, 1.5),
    (275, 55, 0.6, 1.7),
    (300, 40, 1.8, 1.5),
)


def mini_road_frame() -> tuple[np.ndarray, np.ndarray]:
    """A mini-ROAD-like true RID map (flat ground, zero sky, boxes at their near depth; max 1)
    and its normalised boxes, as sglib.synth.render paints them."""
    rows = np.arange(H) + 0.5
    inverse = np.repeat((np.clip(rows - CY, 0, None) / (FOCAL * CAM_H))[:, None], W, axis=1)
    boxes = []
    for u0, z, w, h in FRAME_BOXES:
        v1 = CY + FOCAL * CAM_H / z
        box = [u0, v1 - FOCAL * h / z, min(u0 + FOCAL * w / z, W), v1]
        inverse[int(box[1]) : int(np.ceil(box[3])), int(box[0]) : int(np.ceil(box[2]))] = 1 / z
        boxes.append(box)
    return (inverse / inverse.max()).astype(np.float32), np.array(boxes) / [W, H, W, H]


def estimate(truth, seed, scale=error_model.ERROR_SCALE):
    return normalise_rid(error_model.simulate_estimate(truth, np.random.default_rng(seed), scale))


def test_mini_road_constants_match_the_generator():
    from sglib.synth.build import META_FILE
    from sglib.synth.camera import GROUND_MAX_INVD

    assert error_model.MINI_ROAD_NEAREST_M == pytest.approx(1 / GROUND_MAX_INVD, rel=1e-12)
    assert depth.MINI_ROAD_META == META_FILE
    assert error_model.EVAL_MIN_RID == pytest.approx(1 / (80 * GROUND_MAX_INVD))


def test_alignment_recovers_scale_and_shift_and_scores_an_affine_copy_exact():
    truth, boxes = mini_road_frame()
    s, t = error_model.align_scale_shift((truth - 0.3) / 2.5, truth)
    assert s == pytest.approx(2.5) and t == pytest.approx(0.3)
    pixels, box_flags = error_model.alignment_errors(4.0 * truth + 7.0, truth, boxes)
    assert len(pixels) == (truth >= error_model.EVAL_MIN_RID).sum() and not pixels.any() and not box_flags.any()
    doubled, _ = error_model.alignment_errors(np.where(np.arange(W) < W // 2, truth, 2 * truth), truth)
    assert 0.2 < doubled.mean() < 0.8  # half the image off by a factor 2 is not alignable


def test_error_model_matches_dpt_large_kitti_delta():
    """Ranftl et al. 2021: 8.46 % of KITTI pixels off by > 1.25 after scale-and-shift alignment."""
    truth, boxes = mini_road_frame()
    pixel, box = [], []
    for seed in range(150):
        p, b = error_model.alignment_errors(estimate(truth, seed), truth, boxes)
        pixel.append(p.mean())
        box.append(b)
    assert error_model.DPT_KITTI_DELTA == 0.0846
    assert abs(np.mean(pixel) - error_model.DPT_KITTI_DELTA) < 0.01
    box = np.array(box)
    rid = median_in_boxes(truth, boxes)
    near, far = box[:, rid > 0.3].mean(), box[:, rid < 0.15].mean()
    assert near < error_model.DPT_KITTI_DELTA < far  # near boxes err less than pixels on average, far more
    blur_only = np.mean(
        [error_model.alignment_errors(estimate(truth, s, scale=0.0), truth)[0].mean() for s in range(3)]
    )
    assert blur_only < 0.02  # the calibrated share comes from the random error, not from the blur


def test_small_and_far_boxes_err_more():
    truth, boxes = mini_road_frame()
    rid = median_in_boxes(truth, boxes)
    height = (boxes[:, 3] - boxes[:, 1]) * H
    flags = np.array([error_model.alignment_errors(estimate(truth, seed), truth, boxes)[1] for seed in range(150)])
    far_small, near_large = (rid < 0.1) & (height < 16), (rid > 0.25) & (height > 30)
    assert far_small.sum() >= 3 and near_large.sum() >= 3
    assert flags[:, far_small].mean() > 5 * max(flags[:, near_large].mean(), 0.01)
    # without random error, only the blur: background bleeds into the medians of small boxes only
    ratio = median_in_boxes(estimate(truth, 0, scale=0.0), boxes) / rid
    assert np.abs(ratio[height > 30] - 1).max() < 0.02
    assert np.abs(ratio[height < 8] - 1).max() > 0.1


def test_estimate_is_affine_ambiguous_until_normalised():
    truth, _ = mini_road_frame()
    raw = [error_model.simulate_estimate(truth, np.random.default_rng(seed)) for seed in (0, 1)]
    assert all(r.min() > 0 or r.max() > 1.001 for r in raw)  # an arbitrary per-frame scale and shift
    assert abs(raw[0].max() - raw[1].max()) > 1e-3
    np.testing.assert_allclose(normalise_rid(3.5 * raw[0] - 2.0), normalise_rid(raw[0]), atol=1e-6)
    out = normalise_rid(raw[0])
    assert out.min() == 0.0 and out.max() == 1.0


def write_depth_pngs(ann, seed=0, size=(24, 32)):
    rng = np.random.default_rng(seed)
    for r in box_rows_with_boxes(ann):
        video, frame = int(ann.frames.video[r]), int(ann.frames.frame[r])
        ramp = np.repeat(np.linspace(0, 1, size[0])[:, None], size[1], axis=1)
        write_png(depth_png(ann, video, frame), ramp * rng.uniform(0.5, 1.0, size))


def test_estimated_depth_is_deterministic_per_frame(road_copy):
    ann = load_annotations(road_copy)
    write_depth_pngs(ann)
    rows = box_rows_with_boxes(ann)
    backend = EstimatedDepth(seed=3)
    first = backend.frame_rids(ann, rows)
    reverse = backend.frame_rids(ann, rows[::-1])[::-1]
    alone = [EstimatedDepth(seed=3).frame_rids(ann, [r])[0] for r in rows]
    for a, b, c in zip(first, reverse, alone):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(backend.rid_map(ann, rows[0]), backend.rid_map(ann, rows[0]))
    assert not np.array_equal(backend.rid_map(ann, rows[0]), EstimatedDepth(seed=4).rid_map(ann, rows[0]))
    exact = FileDepth().rid_map(ann, rows[0])
    assert not np.allclose(backend.rid_map(ann, rows[0]), exact, atol=1e-3)

    def draw():
        return error_model.frame_rng(3, ann.videos[A], 6).standard_normal(4)

    np.testing.assert_array_equal(draw(), draw())
    assert not np.array_equal(draw(), error_model.frame_rng(3, ann.videos[A], 11).standard_normal(4))
    assert not np.array_equal(draw(), error_model.frame_rng(3, ann.videos[B], 6).standard_normal(4))


def test_every_backend_normalises_through_one_function(road_copy, tiny_dpt, offline, monkeypatch):
    ann = load_annotations(road_copy)
    write_depth_pngs(ann)
    row = row_of(ann, A, 1)
    write_jpg(ann.image_path(row), 24, 40, seed=0)
    calls = []
    original = depth.normalise_rid

    def spy(values, *args, **kwargs):
        calls.append(np.shape(values))
        return original(values, *args, **kwargs)

    monkeypatch.setattr(depth, "normalise_rid", spy)
    for backend in (FileDepth(), EstimatedDepth(), GroundDepth(), DptDepth(tiny_dpt)):
        calls.clear()
        rid_map = backend.rid_map(ann, row)
        assert calls, backend.name
        assert rid_map.min() == 0.0 and rid_map.max() == 1.0, backend.name
        calls.clear()
        values = backend.frame_rids(ann, np.array([row]))[0]
        assert calls, backend.name
        assert ((values >= 0) & (values <= 1)).all()


def test_proximity_confusion_counts_boxes(road_copy):
    ann = load_annotations(road_copy)
    rows = box_rows_with_boxes(ann)
    n_boxes = int(sum(ann.frames.box_ptr[r + 1] - ann.frames.box_ptr[r] for r in rows))
    counts = rids.proximity_confusion(ann, rows, CountingBackend(0.1), CountingBackend(0.2))
    expected = np.zeros((3, 3), np.int64)
    expected[VISIBLE, NEAR] = n_boxes
    np.testing.assert_array_equal(counts, expected)
    write_depth_pngs(ann)
    same = rids.proximity_confusion(ann, np.r_[rows, rows], FileDepth(), FileDepth())
    assert same.sum() == n_boxes and np.trace(same) == n_boxes
    assert rids.proximity_confusion(ann, rows, FileDepth(), EstimatedDepth()).sum() == n_boxes
    assert rids.proximity_confusion(ann, [], FileDepth(), FileDepth()).sum() == 0
