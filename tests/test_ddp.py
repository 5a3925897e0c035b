"""Lightning DDP on CPU (gloo, 2 processes): rank agreement and the one-process reference.

The two ranks are launched as torchrun or SLURM launch them (docs/distributed.md): two
processes started from outside with LOCAL_RANK, WORLD_SIZE, MASTER_ADDR and MASTER_PORT,
running the ``ddp`` strategy; nothing is pickled to them.

Under DDP each rank draws its own half of the global batch and its own augmentation
stream; ContrastivePretraining gathers the projections of both ranks, so each rank's
loss is InfoNCE over the whole global batch. The reference is one process computing the
same thing: each rank's recorded batch, augmented with that rank's generator, encoded
separately (BatchNorm statistics are per rank under DDP), concatenated, one InfoNCE.
Its loss and gradient must equal the ranks' logged loss and all-reduced gradient, on the
same initial weights. Later steps are compared with a tolerance only: Adam divides by
the gradient's own size, so a gradient that is zero in exact arithmetic (a bias before
BatchNorm) turns float noise into steps of size lr, and noise differs between a
per-rank sum and one process's sum.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from sglib.config import profile_config
from sglib.dataset import load_sequences
from sglib.depth import load_rgb, median_in_boxes, normalise_rid
from sglib.distributed import FrameImages, pretrain_config, predict_frame_rids, record_steps
from sglib.errors import InputError
from sglib.losses import info_nce
from sglib.train import ContrastivePretraining, _views_generator

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"
STEPS = 3
RANK_SCRIPT = """
import sys
import numpy as np
from sglib.config import profile_config
from sglib.dataset import load_sequences
from sglib.distributed import record_steps

config = profile_config("smoke", data={"road_root": sys.argv[1], "stride": 1}, pretrain={"batch_size": 4},
                        trainer={"accelerator": "cpu", "devices": 2, "strategy": "ddp"})
record_steps(config, load_sequences(config), np.arange(8), int(sys.argv[3]), sys.argv[2])
"""


@pytest.fixture()
def workspace(tmp_path, monkeypatch):
    root = tmp_path / "road"
    shutil.copytree(FIXTURE, root)
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke", data={"road_root": str(root), "stride": 1}, pretrain={"batch_size": 4})
    dataset = load_sequences(config)
    assert len(dataset) == 10  # road_mini's stride-1 windows
    return config, dataset


def test_pretrain_config_keeps_the_global_batch():
    config = pretrain_config("paper", accelerator="gpu", devices=4, strategy="ddp", num_nodes=2)
    assert config.pretrain.batch_size == 256 // 8
    assert (config.trainer.devices, config.trainer.num_nodes, config.trainer.strategy) == (4, 2, "ddp")
    assert pretrain_config("smoke", batch_size=12, devices=3).pretrain.batch_size == 4
    assert pretrain_config("smoke", road_root="/data/road").data.road_root == "/data/road"
    with pytest.raises(InputError, match="does not split evenly"):
        pretrain_config("paper", devices=3)
    with pytest.raises(InputError, match="positive"):
        pretrain_config("paper", devices=0)


def _reference_step(module, dataset, seed: int, step: int, rank_indices: list[list[int]]):
    """One process's InfoNCE of the global batch, built as the DDP ranks build it."""
    views = [module.project_views(dataset.collate(idx), _views_generator(seed, step, rank)) for rank, idx in enumerate(rank_indices)]
    z1, z2 = (torch.cat([v[i] for v in views]) for i in (0, 1))
    local = [info_nce(a, b, tau=module.hparams.pretrain["tau"]) for a, b in views]
    return info_nce(z1, z2, tau=module.hparams.pretrain["tau"]), local


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _launch_two_ranks(config, folder: Path) -> list[dict]:
    env = {**os.environ, "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(_free_port()), "NODE_RANK": "0", "WORLD_SIZE": "2"}
    ranks = [
        subprocess.Popen(
            [sys.executable, "-c", RANK_SCRIPT, config.data.road_root, str(folder), str(STEPS)],
            env={**env, "LOCAL_RANK": str(rank)},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for rank in range(2)
    ]
    try:
        outputs = [rank.communicate(timeout=120)[0] for rank in ranks]
    finally:
        for rank in ranks:
            rank.kill()
    for rank, output in zip(ranks, outputs):
        assert rank.returncode == 0, output[-3000:]
    return [torch.load(folder / f"rank{r}.pt", weights_only=True) for r in range(2)]


def _biases_before_batchnorm(module: torch.nn.Module) -> set[str]:
    """Biases of a Linear feeding a BatchNorm: their gradient is zero in exact arithmetic."""
    names = set()
    for prefix, seq in module.named_modules():
        if isinstance(seq, torch.nn.Sequential):
            for (i, layer), after in zip(enumerate(seq), list(seq)[1:]):
                if isinstance(layer, torch.nn.Linear) and layer.bias is not None and isinstance(after, torch.nn.BatchNorm1d):
                    names.add(f"{prefix}.{i}.bias")
    return names


def test_ddp_ranks_agree_and_match_one_process(workspace, tmp_path):
    config, dataset = workspace  # the dataset is cached: the ranks load it from SGLIB_CACHE
    records = _launch_two_ranks(config, tmp_path / "ddp")
    assert [r["rank"] for r in records] == [0, 1]
    first, second = records

    # the same initial weights, the same synchronised gradients, the same final weights
    for name, value in first["initial"].items():
        assert torch.equal(value, second["initial"][name]), name
    for step in range(STEPS):
        for name, grad in first["grads"][step].items():
            assert torch.equal(grad, second["grads"][step][name]), f"step {step}: {name}"
    for name, value in first["final"].items():
        assert torch.equal(value, second["final"][name]), name
        assert not torch.equal(value, first["initial"][name]) or "bias" in name

    # each rank drew half of the global batch, the halves disjoint
    for step in range(STEPS):
        a, b = first["indices"][step], second["indices"][step]
        assert len(a) == len(b) == 4 and not set(a) & set(b) and set(a) | set(b) <= set(range(8))

    torch.set_num_threads(1)  # as Lightning gives each of the 2 processes on 2 cores
    module = ContrastivePretraining(dataset.num_features, dataset.store.num_relations, asdict(config.model), asdict(config.pretrain), config.seed)
    module.load_state_dict(first["initial"], strict=False)
    module.train()
    optimizer = module.configure_optimizers()
    flat = _biases_before_batchnorm(module)
    for step in range(STEPS):
        loss, local = _reference_step(module, dataset, config.seed, step, [first["indices"][step], second["indices"][step]])
        for record in records:
            torch.testing.assert_close(torch.tensor(record["losses"][step]), loss.detach(), rtol=1e-5, atol=1e-6 if step == 0 else 1e-5)
        if step == 0:
            # two InfoNCE over 4 are not one over 8: without the gather the loss would differ
            assert abs((sum(local) / 2 - loss).item()) > 1e-3
        optimizer.zero_grad()
        loss.backward()
        if step == 0:
            for name, param in module.named_parameters():
                torch.testing.assert_close(first["grads"][0][name], param.grad, rtol=1e-4, atol=1e-6, msg=name)
        optimizer.step()
    assert flat and len(flat) < len(first["final"])
    for name, param in module.named_parameters():
        atol = 2 * STEPS * config.pretrain.lr if name in flat else 1e-4  # Adam turns noise into steps of size lr
        torch.testing.assert_close(first["final"][name], param.detach(), rtol=0, atol=atol, msg=name)


class FakeDepth:
    """A depth backend without a model: RID = the normalised red channel."""

    name = "fake"
    device = "cpu"

    def rid_maps(self, images):
        return [normalise_rid(image[..., 0].astype(np.float32)) for image in images]


def _write_images(ann, rows) -> None:
    rng = np.random.default_rng(0)
    for row in rows:
        path = ann.image_path(row)
        path.parent.mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(path), rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8))


def test_depth_predictor_through_the_predict_loop(workspace, tmp_path):
    config, dataset = workspace
    ann = dataset.ann
    rows = np.unique(dataset.windows.rows)
    frames = FrameImages(ann, rows)
    assert 0 < len(frames) < len(rows)  # frames without boxes are skipped
    _write_images(ann, frames.rows)
    backend = FakeDepth()
    got = predict_frame_rids(ann, rows, backend, config.trainer, tmp_path / "parts", batch_size=3)
    ptr = ann.frames.box_ptr
    for row, rids in zip(rows, got):
        boxes = ann.boxes.box[ptr[row] : ptr[row + 1]]
        expected = median_in_boxes(backend.rid_maps([load_rgb(ann, row)])[0], boxes) if len(boxes) else np.empty(0)
        np.testing.assert_array_equal(rids, expected)
    assert not (tmp_path / "parts").exists()
