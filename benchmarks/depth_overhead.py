"""The share of ``sglib depth``'s time outside DPT's forward, before and after the device post-processing.

    .venv/bin/python benchmarks/depth_overhead.py [--frames 32] [--height 960 --width 1280] [--batch-size 8]

Writes a synthetic ROAD folder (one video of ``--frames`` annotated frames, random JPEGs of
``--height`` x ``--width``, 1280x960 by default: ROAD's size, with 1 to 12 random boxes
each) and a tiny random DPT (the test suite's, tests/test_depth.py), then fills the RID
cache twice through the real engine (:func:`sglib.learn.depth_engine.predict_rids`, one CPU
process, no loader workers): once with the post-processing of DptDepth.box_rids (bicubic
upsampling, normalisation and box medians in torch, on the model's device) and once with
the former one (each frame upsampled in torch, then normalised and its box medians taken in
numpy), timing the model's forward (DptDepth.predict) and the post-processing inside it.
Prints one JSON object: per path, the seconds of the engine, of the forward and of the
post-processing, the share outside the forward and post-processing ms per frame; the box
medians alone of one batch, numpy's against the torch sort a GPU runs; and the largest
difference between the two paths' RIDs. Not part of benchmarks/run.py.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from sglib.core.road_layout import ANNOTATION_FILE, frame_image_path  # noqa: E402 (after the path insert)

FIXTURE = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "road_mini" / ANNOTATION_FILE
VIDEO = "2099-01-01-00-00-00_synthetic"


def synthetic_road(root: Path, frames: int, height: int, width: int, seed: int = 0) -> None:
    """``root``: a ROAD folder of one video, ``frames`` annotated frames of 1 to 12 random boxes
    (road_mini's label lists) and a JPEG per frame under ``rgb-images/`` (smooth random colours and noise)."""
    import cv2

    rng = np.random.default_rng(seed)
    meta = json.loads(FIXTURE.read_text())
    db = {}
    for f in range(1, frames + 1):
        x, y = np.sort(rng.uniform(0, 1, (2, rng.integers(1, 13), 2)), axis=2)
        annos = {
            f"b{f}-{k}": {
                "box": [float(x[k, 0]), float(y[k, 0]), float(x[k, 1]), float(y[k, 1])],
                "agent_ids": [1],
                "action_ids": [5],
                "loc_ids": [0],
                "duplex_ids": [],
                "triplet_ids": [],
                "tube_uid": f"t{k}",
            }
            for k in range(len(x))
        }
        db[str(f)] = {"annotated": 1, "rgb_image_id": f, "input_image_id": f, "width": width, "height": height}
        db[str(f)].update(av_action_ids=[0], annos=annos)
        path = frame_image_path(root, VIDEO, f)
        path.parent.mkdir(parents=True, exist_ok=True)
        coarse = rng.integers(0, 232, (max(1, height // 24), max(1, width // 24), 3), dtype=np.uint8)
        noise = rng.integers(0, 24, (height, width, 3), dtype=np.uint8)
        cv2.imwrite(str(path), cv2.resize(coarse, (width, height), interpolation=cv2.INTER_LINEAR) + noise)
    video = {"split_ids": ["train_1", "train_2", "train_3"], "numf": frames, "frames": db, "frame_labels": []}
    video.update({f"{t}_tubes": [] for t in ("agent", "action", "loc", "duplex", "triplet", "av_action")})
    meta["db"] = {VIDEO: video}
    (root / ANNOTATION_FILE).write_text(json.dumps(meta))


def former_box_rids(backend, predicted, shapes, boxes, names=None) -> list[np.ndarray]:
    """The post-processing before the device one: per frame, upsampled in torch, then
    :func:`sglib.data.depth.normalise_rid` and :func:`sglib.data.rids.median_in_boxes` in numpy."""
    import torch.nn.functional as F

    from sglib.data.depth import normalise_rid
    from sglib.data.rids import median_in_boxes

    out = []
    for p, shape, b in zip(predicted, shapes, boxes):
        resized = F.interpolate(p[None, None], size=tuple(shape), mode="bicubic", align_corners=False)
        out.append(median_in_boxes(normalise_rid(resized[0, 0].cpu().numpy()), b))
    return out


def medians_on_the_cpu(backend, ann) -> dict:
    """One batch through the forward and both post-processings (a warm-up), then its box
    medians alone, timed: numpy's partition (what the CPU runs) against the segmented torch
    sort (what a GPU runs), in ms per frame."""
    from sglib.data.depth import load_rgb
    from sglib.data.device_median import medians_in_boxes, sorted_medians

    ptr = ann.frames.box_ptr
    rows = np.flatnonzero(np.diff(ptr) > 0)[: backend.batch_size]
    images = [load_rgb(ann, r) for r in rows]
    args = (backend.predict(backend.preprocess(images)), [i.shape[:2] for i in images])
    boxes = [ann.boxes.box[ptr[r] : ptr[r + 1]] for r in rows]
    backend.box_rids(*args, boxes), former_box_rids(backend, *args, boxes)
    maps = backend.postprocess(*args)
    out = {}
    for name, medians in (("numpy_partition", medians_in_boxes), ("torch_sort", sorted_medians)):
        started = time.perf_counter()
        medians(maps, boxes)
        out[f"{name}_ms_per_frame"] = round(1e3 * (time.perf_counter() - started) / len(rows), 2)
    return out


def timed_engine(ann, backend, folder: Path, trainer, workers: int = 0, rows=None) -> dict:
    """:func:`predict_rids` on the frame ``rows`` (default: every frame of ``ann`` with boxes),
    its forward and post-processing timed (synchronised on CUDA); returns the seconds and the
    cached RIDs."""
    import torch

    from sglib.data import rids
    from sglib.learn.depth_engine import predict_rids

    spent = {"forward_s": 0.0, "postprocess_s": 0.0}
    batches = []  # (end, frames) of each post-processed batch

    def timer(key: str, call):
        def timed(*args, **kwargs):
            cuda = str(backend.device).startswith("cuda")  # Lightning places the model when it starts
            if cuda:
                torch.cuda.synchronize()
            started = time.perf_counter()
            result = call(*args, **kwargs)
            if cuda:
                torch.cuda.synchronize()
            spent[key] += time.perf_counter() - started
            if key == "postprocess_s":
                batches.append((time.perf_counter(), len(args[1])))
            return result

        return timed

    rows = np.flatnonzero(np.diff(ann.frames.box_ptr) > 0) if rows is None else rows
    predict, box_rids = backend.predict, backend.box_rids
    backend.predict, backend.box_rids = timer("forward_s", predict), timer("postprocess_s", box_rids)
    try:
        done = predict_rids(ann, rows, backend, folder, trainer, workers=workers, progress_every=1e9)
    finally:
        del backend.predict, backend.box_rids
    assert done["frames"] == len(rows), done
    engine = done["seconds"]
    return {
        "engine_s": round(engine, 3),
        **{k: round(v, 3) for k, v in spent.items()},
        "share_outside_forward": round(1 - spent["forward_s"] / engine, 3),
        "postprocess_ms_per_frame": round(1e3 * spent["postprocess_s"] / len(rows), 2),
        "frames_per_s": round(len(rows) / engine, 1),
        # from the end of the first batch to the end of the last: without the engine's start
        "steady_frames_per_s": round(sum(n for _, n in batches[1:]) / (batches[-1][0] - batches[0][0]), 1)
        if len(batches) > 1
        else None,
        "rids": rids.read_shards(folder, ann, rids.cache_tag(backend))[0],
    }


def main() -> None:
    import torch

    from sglib.core.config import TrainerConfig
    from sglib.data.depth import DptDepth
    from sglib.data.road import load_annotations

    sys.path.insert(0, str(FIXTURE.parents[2]))
    from test_depth import save_tiny_dpt

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=32)
    parser.add_argument("--height", type=int, default=960)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--batch-size", type=int, default=8)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        synthetic_road(tmp / "road", args.frames, args.height, args.width)
        ann = load_annotations(tmp / "road")
        backend = DptDepth(save_tiny_dpt(tmp / "dpt"), batch_size=args.batch_size)
        medians = medians_on_the_cpu(backend, ann)
        device = timed_engine(ann, backend, tmp / "device", TrainerConfig(accelerator="cpu"))
        backend.box_rids = lambda *a, **k: former_box_rids(backend, *a, **k)
        former = timed_engine(ann, backend, tmp / "former", TrainerConfig(accelerator="cpu"))
    new, old = device.pop("rids"), former.pop("rids")
    print(
        json.dumps(
            {
                "frames": args.frames,
                "frame_size": f"{args.width}x{args.height}",
                "boxes": int(len(new)),
                "batch_size": args.batch_size,
                "torch_threads": torch.get_num_threads(),
                "machine": f"{os.cpu_count()} cores, {platform.machine()}, torch {torch.__version__}",
                "device_postprocess": device,
                "former_postprocess": former,
                "box_medians_alone": medians,
                "max_abs_rid_difference": float(np.max(np.abs(new - old))),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
