"""``sglib depth``'s frames/s and GPU utilisation on one GPU, DPT-Large's shape with random weights.

    .venv/bin/python benchmarks/gpu_depth.py [--frames 480] [--batch-size 32] [--workers 12] [--precision 16-mixed]
    .venv/bin/python benchmarks/gpu_depth.py --device cpu --frames 8 --small     # the test's check, in seconds

Writes a synthetic ROAD folder (benchmarks/depth_overhead.py: one video of ``--frames``
1280x960 JPEGs with 1 to 12 boxes each) and a randomly initialised DPT of DPT-Large's shape
(Intel/dpt-large's config: hidden 1024, 24 layers, 16 heads, 384x384 input; ``--small``: the
test suite's tiny DPT), its output scaled to unit size (:func:`unit_output`), then runs the
real engine (:func:`sglib.learn.depth_engine.predict_rids` in ``--workers`` loader workers, at
``--precision``) once on one batch to warm up and once on every frame, sampling the GPU's
utilisation (``nvidia-smi``) every 0.2 s meanwhile. Prints one JSON object: frames/s (of the
whole run; steady: after its first batch), the seconds of the forward and of the
post-processing, the share outside the forward, the utilisation's mean and median (null on
the CPU) and the device. Goal on one H100: at least 150 frames/s (docs/distributed.md).
Not part of benchmarks/run.py.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from depth_overhead import FIXTURE, synthetic_road, timed_engine  # noqa: E402

#: Intel/dpt-large's config.json, less its weights.
DPT_LARGE = {
    "hidden_size": 1024,
    "num_hidden_layers": 24,
    "num_attention_heads": 16,
    "intermediate_size": 4096,
    "image_size": 384,
    "patch_size": 16,
    "qkv_bias": True,
    "backbone_out_indices": [5, 11, 17, 23],
    "readout_type": "project",
    "reassemble_factors": [4, 2, 1, 0.5],
    "neck_hidden_sizes": [256, 512, 1024, 1024],
    "fusion_hidden_size": 256,
}


def save_dpt_large(folder: Path) -> Path:
    """A randomly initialised DPT of DPT-Large's shape, saved like a checkpoint (nothing downloaded)."""
    import torch
    from transformers import DPTConfig, DPTForDepthEstimation, DPTImageProcessor

    torch.manual_seed(0)
    DPTForDepthEstimation(DPTConfig(**DPT_LARGE)).save_pretrained(folder)
    DPTImageProcessor(size={"height": 384, "width": 384}).save_pretrained(folder)
    return folder


def unit_output(model, size: int) -> None:
    """Scale the last convolution of a random DPT's head so that its largest output on a random
    image is 1: a random DPT's output (about 1e-9 for the tiny one) underflows fp16 to a
    constant map, which the engine refuses."""
    import torch

    with torch.no_grad():
        out = model(pixel_values=torch.randn(1, 3, size, size, generator=torch.Generator().manual_seed(0)))
        last = [m for m in model.head.modules() if isinstance(m, torch.nn.Conv2d)][-1]
        scale = 1.0 / float(out.predicted_depth.max())
        last.weight.mul_(scale)
        last.bias.mul_(scale)


class Utilisation(threading.Thread):
    """The GPU's utilisation (%) from ``nvidia-smi`` every ``every`` seconds until :meth:`stop`."""

    def __init__(self, every: float = 0.2):
        super().__init__(daemon=True)
        self.every, self.samples, self.done = every, [], threading.Event()

    def run(self) -> None:
        query = ["nvidia-smi", "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits", "--id=0"]
        while not self.done.wait(self.every):
            try:
                self.samples.append(float(subprocess.run(query, capture_output=True, text=True).stdout.split()[0]))
            except (OSError, ValueError, IndexError):
                return

    def stop(self) -> dict:
        self.done.set()
        self.join()
        if not self.samples:
            return {"mean": None, "median": None, "samples": 0}
        return {
            "mean": round(statistics.fmean(self.samples), 1),
            "median": statistics.median(self.samples),
            "samples": len(self.samples),
        }


def main(argv: list[str] | None = None) -> dict:
    import torch

    from sglib.core.config import TrainerConfig
    from sglib.data.depth import DptDepth
    from sglib.data.road import load_annotations

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", choices=("cuda", "cpu"), default="cuda")
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--workers", type=int, default=min(12, max(0, (os.cpu_count() or 1) - 2)))
    parser.add_argument("--precision", help="default: 16-mixed on cuda, 32 on the CPU")
    parser.add_argument("--small", action="store_true", help="the test suite's tiny DPT instead of DPT-Large's shape")
    args = parser.parse_args(argv)
    args.precision = args.precision or ("16-mixed" if args.device == "cuda" else "32")
    sys.path.insert(0, str(FIXTURE.parents[2]))
    from test_depth import save_tiny_dpt

    trainer = TrainerConfig(accelerator="gpu" if args.device == "cuda" else "cpu", devices=1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        synthetic_road(tmp / "road", args.frames, 960, 1280)
        ann = load_annotations(tmp / "road")
        weights = (save_tiny_dpt if args.small else save_dpt_large)(tmp / "dpt")
        backend = DptDepth(weights, batch_size=args.batch_size, precision=args.precision)
        unit_output(backend.model, backend.processor.size["height"])
        rows = np.flatnonzero(np.diff(ann.frames.box_ptr) > 0)
        timed_engine(ann, backend, tmp / "warm-up", trainer, args.workers, rows[: args.batch_size])
        sampler = Utilisation()
        if args.device == "cuda":
            sampler.start()
        timed = timed_engine(ann, backend, tmp / "rids", trainer, args.workers, rows)
        utilisation = sampler.stop() if args.device == "cuda" else {"mean": None, "median": None, "samples": 0}
    timed.pop("rids")
    result = {
        "device": torch.cuda.get_device_name(0) if args.device == "cuda" else "cpu",
        "model": "tiny DPT (tests/test_depth.py)" if args.small else "DPT-Large shape, random weights",
        "dpt_parameters_m": round(sum(p.numel() for p in backend.model.parameters()) / 1e6, 1),
        "precision": args.precision,
        "frames": int(len(rows)),
        "frame_size": "1280x960",
        "batch_size": args.batch_size,
        "loader_workers": args.workers,
        **timed,
        "gpu_utilisation_percent": utilisation,
        "goal_frames_per_s": 150,
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
