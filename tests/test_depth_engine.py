"""``sglib depth`` (sglib.learn.depth_engine): a tiny random DPT through Lightning's predict loop
on road_mini with generated frames; the RIDs of DptDepth.frame_rids, resumable shards, content
provenance, frames from ROAD's videos, one-line errors for missing or broken frames, and ``sglib data
build`` reading what it wrote (two processes equal to one: tests/test_ddp.py, in its launch of two ranks)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from sglib import cli
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.core.errors import InputError
from sglib.data import depth, rids, video
from sglib.data.dataset import load_annotations
from sglib.data.depth import DptDepth
from sglib.data.windows import make_windows
from sglib.learn import depth_engine
from test_depth import offline, save_tiny_dpt, tiny_dpt, write_jpg  # noqa: F401 (fixtures)

HEIGHT, WIDTH = 24, 32  # small frames: the pipeline does not depend on the size


@pytest.fixture
def road(road_copy, cache, monkeypatch):
    """road_mini with a JPEG for every window frame, and the ``cache`` fixture's folder (also as
    SGLIB_CACHE, for the commands)."""
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    config = profile_config("smoke", data={"road_root": str(road_copy)})
    ann, _ = load_annotations(config.data, cache)
    rows = np.unique(make_windows(ann).rows)
    for i, r in enumerate(rows):
        write_jpg(ann.image_path(r), HEIGHT, WIDTH, seed=i)
    return road_copy, ann, rows


def depth_args(root, weights, *extra, device: str = "cpu") -> list[str]:
    """``sglib depth`` on ``root`` with DPT ``weights`` (None: from SGLIB_DPT_WEIGHTS)."""
    given = ["--dpt-weights", str(weights)] if weights else []
    return [
        "depth",
        "--profile",
        "smoke",
        "--road-root",
        str(root),
        *given,
        "--device",
        device,
        "--batch-size",
        "2",
        "--workers",
        "0",
        *extra,
    ]


def cached(ann, weights, cache: Cache) -> tuple[np.ndarray, np.ndarray]:
    """The fp32 DPT box RIDs of ``weights`` in ``cache``, and per frame row whether they are there."""
    backend = DptDepth(weights)
    return rids.read_shards(rids.rid_cache_dir(ann, backend, cache), ann, rids.cache_tag(backend))


def with_boxes(ann, rows) -> np.ndarray:
    ptr = ann.frames.box_ptr
    return rows[ptr[rows + 1] > ptr[rows]]


def test_sglib_depth_gives_the_rids_of_dpt_frame_rids(road, cache, tiny_dpt, offline, capsys, monkeypatch):
    root, ann, rows = road
    assert cli.main(depth_args(root, tiny_dpt, "--workers", "2")) == 0
    assert "frame(s) in" in capsys.readouterr().out
    rid, done = cached(ann, tiny_dpt, cache)
    frames = with_boxes(ann, rows)
    assert done[frames].all() and not done[np.setdiff1d(rows, frames)].any()
    ptr = ann.frames.box_ptr
    reference = DptDepth(tiny_dpt, batch_size=2)
    for shard in rids.plan_shards(ann, frames):  # the same batches as the engine's
        for r, values in zip(shard, reference.frame_rids(ann, shard)):
            np.testing.assert_array_equal(rid[ptr[r] : ptr[r + 1]], values)

    # the dataset build reads the shards instead of running DPT
    monkeypatch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran again"))
    assert (
        cli.main(["data", "build", "--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(tiny_dpt)]) == 0
    )
    assert "windows of" in capsys.readouterr().out


def test_interrupted_then_rerun_computes_only_the_missing_shards(road, cache, tiny_dpt, tmp_path, offline, monkeypatch):
    root, ann, rows = road
    monkeypatch.setattr(rids, "SHARD_FRAMES", 3)
    shards = rids.plan_shards(ann, with_boxes(ann, rows))
    assert len(shards) >= 3
    forward = DptDepth.predict
    calls = []

    def breaks_in_the_second_shard(self, pixel_values):
        calls.append(len(pixel_values))
        if len(calls) == 3:  # shards of 3 frames in batches of 2: batch 3 is in shard 2
            raise RuntimeError("power cut")
        return forward(self, pixel_values)

    with monkeypatch.context() as patch:
        patch.setattr(DptDepth, "predict", breaks_in_the_second_shard)
        with pytest.raises(RuntimeError, match="power cut"):
            cli.main(depth_args(root, tiny_dpt))
    _, done = cached(ann, tiny_dpt, cache)
    assert done.sum() == len(shards[0]) and done[shards[0]].all()  # the first shard survived, nothing else

    counted = []
    monkeypatch.setattr(DptDepth, "predict", lambda self, x: counted.append(len(x)) or forward(self, x))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    assert sum(counted) == sum(len(s) for s in shards[1:])  # only the missing shards
    resumed = cached(ann, tiny_dpt, cache)
    counted.clear()
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "uninterrupted"))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    whole = cached(ann, tiny_dpt, Cache(tmp_path / "uninterrupted"))
    np.testing.assert_array_equal(resumed[0], whole[0])
    np.testing.assert_array_equal(resumed[1], whole[1])


def test_weights_replaced_recompute_and_moved_weights_reuse(road, cache, tmp_path, offline, monkeypatch):
    root, ann, rows = road
    weights = save_tiny_dpt(tmp_path / "weights", seed=0)
    assert cli.main(depth_args(root, weights)) == 0
    first = cached(ann, weights, cache)[0]
    counted = []
    forward = DptDepth.predict
    monkeypatch.setattr(DptDepth, "predict", lambda self, x: counted.append(len(x)) or forward(self, x))
    moved = tmp_path / "moved"
    weights.rename(moved)
    monkeypatch.setenv("SGLIB_DPT_WEIGHTS", str(moved))  # read by the CLI's config builder
    assert cli.main(depth_args(root, None)) == 0
    assert counted == []  # same content elsewhere: reused
    shutil.rmtree(moved)
    save_tiny_dpt(moved, seed=1)
    assert cli.main(depth_args(root, moved)) == 0
    assert sum(counted) == len(with_boxes(ann, rows))  # other weights under the same path: recomputed
    assert not np.allclose(np.nan_to_num(cached(ann, moved, cache)[0]), np.nan_to_num(first))


def test_other_backends_fill_the_same_cache(road, cache, capsys):
    root, ann, rows = road
    assert cli.main(["depth", "--profile", "smoke", "--road-root", str(root), "--device", "cpu"]) == 0
    out = capsys.readouterr()
    assert "(ground)" in out.out and "FLAT-GROUND" in out.err  # no weights, no maps: the fallback, announced
    backend = depth.GroundDepth()
    rid, done = rids.read_shards(rids.rid_cache_dir(ann, backend, cache), ann, "ground")
    assert done[with_boxes(ann, rows)].all()
    np.testing.assert_array_equal(rid, rids.box_rids(ann, rows, backend))


def test_depth_cuda_without_a_gpu_is_one_line(road, tiny_dpt, offline, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present")
    root, _, _ = road
    assert cli.main(depth_args(root, tiny_dpt, device="cuda")) == 2
    err = capsys.readouterr().err
    assert "no CUDA GPU" in err and len(err.strip().splitlines()) == 1
    assert "torch.version.cuda" in err and "CUDA wheel of torch 2.13.0 from the PyTorch index" in err  # what to do


def test_precision_is_keyed_and_a_default_build_never_takes_bf16_rids(road, cache, tiny_dpt, offline, capsys):
    """``--precision bf16-mixed`` over an fp32 cache computes every frame into its own cache;
    the same precision again reuses it; the fp32 cache and its RIDs stay as they were."""
    root, ann, rows = road
    frames = len(with_boxes(ann, rows))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    fp32 = cached(ann, tiny_dpt, cache)[0]
    capsys.readouterr()
    assert cli.main(depth_args(root, tiny_dpt, "--precision", "bf16-mixed")) == 0
    assert f"{frames} frame(s) in" in capsys.readouterr().out
    mixed = DptDepth(tiny_dpt, precision="bf16-mixed")
    assert rids.cache_tag(mixed) == "dpt/bf16-mixed"
    assert rids.rid_cache_dir(ann, mixed, cache) != rids.rid_cache_dir(ann, DptDepth(tiny_dpt), cache)
    rid, done = rids.read_shards(rids.rid_cache_dir(ann, mixed, cache), ann, "dpt/bf16-mixed")
    assert done[with_boxes(ann, rows)].all() and not np.array_equal(np.nan_to_num(rid), np.nan_to_num(fp32))
    np.testing.assert_array_equal(cached(ann, tiny_dpt, cache)[0], fp32)
    assert cli.main(depth_args(root, tiny_dpt, "--precision", "bf16-mixed")) == 0
    assert "nothing to compute" in capsys.readouterr().out


def test_a_changed_frame_is_keyed_and_recomputed(road, cache, tiny_dpt, offline, capsys, monkeypatch):
    """A re-extracted JPEG gives another cache key (its frames computed again); the same frames the same key."""
    from sglib.core.config import DataConfig
    from sglib.data.dataset import depth_fingerprint

    root, ann, rows = road
    data = DataConfig(road_root=str(root), depth_backend="dpt", dpt_weights=str(tiny_dpt))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    first, key = rids.rid_cache_dir(ann, DptDepth(tiny_dpt), cache), depth_fingerprint(data, root, cache.digests)
    assert rids.rid_cache_dir(ann, DptDepth(tiny_dpt), cache) == first
    assert depth_fingerprint(data, root, cache.digests) == key
    write_jpg(ann.image_path(with_boxes(ann, rows)[0]), HEIGHT, WIDTH, seed=99)  # the frame repaired
    assert rids.rid_cache_dir(ann, DptDepth(tiny_dpt), cache) != first
    assert depth_fingerprint(data, root, cache.digests) != key
    capsys.readouterr()
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    assert f"{len(with_boxes(ann, rows))} frame(s) in" in capsys.readouterr().out


def write_videos(root, ann, frames: int | None = None) -> dict[str, list[np.ndarray]]:
    """``videos/<video>.mp4`` (mp4v) of random frames, ``numf`` (or ``frames``) each; returns each
    video's frames as OpenCV decodes them back, in RGB (the codec is lossy)."""
    import cv2

    decoded = {}
    for v, name in enumerate(ann.videos):
        path = video.video_path(root, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 12.0, (WIDTH, HEIGHT))
        rng = np.random.default_rng(v)
        for _ in range(frames or ann.numf[name]):
            writer.write(rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8))
        writer.release()
        capture, decoded[name] = cv2.VideoCapture(str(path)), []
        while (frame := capture.read())[0]:
            decoded[name].append(cv2.cvtColor(frame[1], cv2.COLOR_BGR2RGB))
        capture.release()
    return decoded


@pytest.fixture
def road_videos(road_copy, cache, monkeypatch):
    """road_mini as ROAD ships it: videos/<video>.mp4 and no rgb-images/ (the cache as in :func:`road`)."""
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    ann, _ = load_annotations(profile_config("smoke", data={"road_root": str(road_copy)}).data, cache)
    return road_copy, ann, np.unique(make_windows(ann).rows), write_videos(road_copy, ann)


def test_depth_from_videos_gives_the_rids_of_the_decoded_frames(
    road_videos, cache, tiny_dpt, offline, capsys, monkeypatch
):
    root, ann, rows, decoded = road_videos
    build = ["data", "build", "--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(tiny_dpt)]
    assert cli.main(build) == 2  # no silent DPT pass in the build: `sglib depth` first
    err = capsys.readouterr().err.strip()
    assert f"sglib depth --road-root {root} --profile smoke --dpt-weights {tiny_dpt}" in err and "\n" not in err

    assert cli.main(depth_args(root, tiny_dpt, "--workers", "2")) == 0
    rid, done = cached(ann, tiny_dpt, cache)
    frames = with_boxes(ann, rows)
    assert done[frames].all()
    ptr, reference = ann.frames.box_ptr, DptDepth(tiny_dpt, batch_size=2)
    for shard in rids.plan_shards(ann, frames):  # the engine's batches, from the same decoded frames passed in
        for batch in (shard[i : i + 2] for i in range(0, len(shard), 2)):
            images = [decoded[ann.videos[ann.frames.video[r]]][ann.frames.frame[r] - 1] for r in batch]
            for r, rid_map in zip(batch, reference.rid_maps(images)):
                boxes = ann.boxes.box[ptr[r] : ptr[r + 1]]
                np.testing.assert_array_equal(rid[ptr[r] : ptr[r + 1]], rids.median_in_boxes(rid_map, boxes))

    capsys.readouterr()
    assert cli.main(depth_args(root, tiny_dpt)) == 0  # nothing to do: says what it reused, in seconds
    shards = len(rids.plan_shards(ann, frames))
    assert f"nothing to compute (dpt), {len(frames)} frame(s) in {shards} shard(s) reused, " in capsys.readouterr().out
    monkeypatch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran again"))
    assert cli.main(build) == 0


def test_read_frames_numbers_them_from_one_and_names_a_short_video(road_videos):
    root, ann, _, decoded = road_videos
    name = ann.videos[0]
    got = list(video.read_frames(video.video_path(root, name), [1, 2, 7]))
    assert [f for f, _ in got] == [1, 2, 7]
    for f, image in got:
        np.testing.assert_array_equal(image, decoded[name][f - 1])
    with pytest.raises(InputError, match=f"{name}.mp4: the video ends after frame {ann.numf[name]}, before frame 99"):
        list(video.read_frames(video.video_path(root, name), [3, 99]))


def test_no_frames_at_all_is_one_line_naming_the_folder(road_copy, tmp_path, tiny_dpt, offline, capsys, monkeypatch):
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    build = ["data", "build", "--profile", "smoke", "--road-root", str(road_copy)]
    for args in (depth_args(road_copy, tiny_dpt), build):
        assert cli.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert f"{road_copy}: no frames here" in err and "videos/" in err and "\n" not in err


def test_a_truncated_jpeg_is_an_error_naming_it_and_nothing_is_cached(
    road, cache, tiny_dpt, offline, capsys, monkeypatch
):
    root, ann, rows = road
    monkeypatch.setattr(rids, "SHARD_FRAMES", 1)  # the other frames' shards are written
    bad = with_boxes(ann, rows)[1]
    path = ann.image_path(bad)
    path.write_bytes(path.read_bytes()[:-200])
    assert cli.main(depth_args(root, tiny_dpt)) == 2
    err = capsys.readouterr().err.strip()
    assert f"{path}: truncated JPEG" in err and "\n" not in err
    _, done = cached(ann, tiny_dpt, cache)
    assert done[with_boxes(ann, rows)[0]] and not done[bad]


def test_an_error_in_a_loader_worker_is_one_short_line_naming_the_frame(road, tiny_dpt, offline, capsys, monkeypatch):
    root, ann, rows = road
    bad = str(ann.image_path(with_boxes(ann, rows)[2]))
    read = depth_engine.read_jpeg

    def breaks_on_one(path):
        if str(path) == bad:
            raise RuntimeError("bad pixels\nmore detail")
        return read(path)

    monkeypatch.setattr(depth_engine, "read_jpeg", breaks_on_one)  # forked workers see it
    assert cli.main(depth_args(root, tiny_dpt, "--workers", "2")) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"sglib: error: {bad}: RuntimeError: bad pixels"


def test_a_successful_depth_run_prints_only_its_progress_and_summary(road, tiny_dpt, offline, capfd):
    root, _, _ = road
    capfd.readouterr()
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    out, err = capfd.readouterr()
    assert [line.split(":")[0] for line in err.strip().splitlines()] == ["sglib depth"]  # no tips, bars or warnings
    assert len(out.strip().splitlines()) == 1 and "computed by this process" in out


def test_serial_dpt_and_load_rgb_read_the_frames_from_videos(road_videos, tiny_dpt, offline):
    """Without rgb-images/, DptDepth.frame_rids (a dataset load's serial path) and load_rgb decode the
    frames from videos/: the RIDs of the decoded frames passed in directly, the images themselves."""
    root, ann, rows, decoded = road_videos
    frames = with_boxes(ann, rows)[:5]
    ptr, backend = ann.frames.box_ptr, DptDepth(tiny_dpt, batch_size=2)
    images = [decoded[ann.videos[ann.frames.video[r]]][ann.frames.frame[r] - 1] for r in frames]
    expected = [
        rids.median_in_boxes(rid_map, ann.boxes.box[ptr[r] : ptr[r + 1]])
        for batch in range(0, len(frames), 2)
        for r, rid_map in zip(frames[batch : batch + 2], backend.rid_maps(images[batch : batch + 2]))
    ]
    for got, want in zip(backend.frame_rids(ann, frames), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(depth.load_rgb(ann, frames[-1]), images[-1])
    name, numf = ann.videos[0], ann.numf[ann.videos[0]]
    again = list(video.frame_images(root, [(name, 3), (name, 1), (ann.videos[1], 2)]))  # a new pass where it goes back
    for image, want in zip(again, [decoded[name][2], decoded[name][0], decoded[ann.videos[1]][1]], strict=True):
        np.testing.assert_array_equal(image, want)
    with pytest.raises(InputError, match=f"{name}.mp4: the video ends after frame {numf}, before frame {numf + 1}"):
        list(video.frame_images(root, [(name, numf + 1)]))
    np.testing.assert_array_equal(video.frame_image(root, name, 2), decoded[name][1])  # what a figure draws
    assert video.frame_image(root, name, numf + 1) is None and video.frame_image(root, "no-such-video", 1) is None
