"""Lightning DDP on CPU (gloo, 2 processes): rank agreement and the one-process reference.

The two ranks are launched as torchrun or SLURM launch them (docs/distributed.md): two
processes started from outside with LOCAL_RANK, WORLD_SIZE, MASTER_ADDR and MASTER_PORT,
running the ``ddp`` strategy; nothing is pickled to them. One launch serves both the
pretraining and the depth checks (``sglib depth``'s engine, sglib.learn.depth_engine).

Under DDP each rank draws its own half of the global batch and its own augmentation
stream; ContrastivePretraining gathers the projections of both ranks, so each rank's
loss is InfoNCE over the whole global batch. The reference is one process computing the
same thing: each rank's recorded batch, augmented with that rank's generator, encoded
separately (BatchNorm statistics are per rank under DDP), concatenated, one InfoNCE.
Its loss and gradient must equal the ranks' logged loss and all-reduced gradient, on the
same initial weights. Final weights are compared with a tolerance: Adam divides by the
gradient's own size, so a gradient that is zero in exact arithmetic (a bias before
BatchNorm) turns float noise into steps of size lr, and the noise of a per-rank sum
differs from that of one process's sum.
"""

from __future__ import annotations

import json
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

from sglib.runs.execution import experiments
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences
from sglib.data import rids as rid_cache
from sglib.data.depth import DptDepth
from sglib.learn.depth_engine import predict_rids
from sglib.learn.distributed import check_rank_batches, pretrain_config
from sglib.core.errors import InputError
from sglib.learn.losses import info_nce
from sglib.data.road import load_annotations
from sglib.learn.modules import ContrastivePretraining, _views_generator
from test_depth import save_tiny_dpt

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"
STEPS = 3
DATA = {"stride": 1}  # road_mini's 10 stride-1 windows
RANK_SCRIPT = """
import json, os, sys
from pathlib import Path
import numpy as np
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences
from sglib.data.depth import DptDepth
from sglib.learn.depth_engine import predict_rids
from sglib.learn.distributed import record_steps
from test_ddp import DATA, STEPS

root, out, weights = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
config = profile_config("smoke", data={**DATA, "road_root": root}, pretrain={"batch_size": 4},
                        trainer={"accelerator": "cpu", "devices": 2, "strategy": "ddp"})
dataset = load_sequences(config, Cache.from_environment())  # a launched script: an entry point
record_steps(config, dataset, np.arange(8), STEPS, out)
done = predict_rids(dataset.ann, np.unique(dataset.windows.rows), DptDepth(weights, batch_size=2), out / "rids",
                    config.trainer, workers=0)
(out / f"depth{os.environ['LOCAL_RANK']}.json").write_text(json.dumps(done))
"""


def _copy_fixture(root: Path) -> Path:
    """road_mini plus a random image for every frame that holds boxes."""
    shutil.copytree(FIXTURE, root)
    ann = load_annotations(root)
    rng = np.random.default_rng(0)
    for row in np.flatnonzero(np.diff(ann.frames.box_ptr) > 0):
        path = ann.image_path(row)
        path.parent.mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(path), rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8))
    return root


@pytest.fixture()
def workspace(tmp_path, cache, monkeypatch):
    root = _copy_fixture(tmp_path / "road")
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke", data={**DATA, "road_root": str(root)}, pretrain={"batch_size": 4})
    dataset = load_sequences(config, cache)
    assert len(dataset) == 10
    return config, dataset


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory) -> Path:
    """Launch 2 ranks (gloo) on a copy of road_mini; their outputs are in the returned folder."""
    base = tmp_path_factory.mktemp("ddp")
    root, out, weights = _copy_fixture(base / "road"), base / "out", save_tiny_dpt(base / "tiny-dpt")
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = {
        **os.environ,
        "SGLIB_CACHE": str(base / "cache"),
        "SGLIB_RESULTS": str(base / "results"),
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
        "MASTER_ADDR": "127.0.0.1",
        "MASTER_PORT": str(port),
        "NODE_RANK": "0",
        "WORLD_SIZE": "2",
    }
    # build the ranks' dataset cache once (they find it through SGLIB_CACHE)
    load_sequences(profile_config("smoke", data={**DATA, "road_root": str(root)}), Cache(env["SGLIB_CACHE"]))
    ranks = [
        subprocess.Popen(
            [sys.executable, "-c", RANK_SCRIPT, str(root), str(out), str(weights)],
            env={**env, "LOCAL_RANK": str(rank)},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for rank in range(2)
    ]
    try:
        outputs = [rank.communicate(timeout=150)[0] for rank in ranks]
    finally:
        for rank in ranks:
            rank.kill()
    for rank, output in zip(ranks, outputs):
        assert rank.returncode == 0, output[-3000:]
    return out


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


def test_train_pretrain_command(monkeypatch, capsys, tmp_path):
    from sglib import cli

    args = cli.build_parser().parse_args(
        [
            "train",
            "pretrain",
            "--profile",
            "smoke",
            "--road-root",
            str(tmp_path),
            "--devices",
            "2",
            "--strategy",
            "ddp",
            "--accelerator",
            "cpu",
            "--batch-size",
            "8",
            "--force",
        ]
    )
    seen = {}
    monkeypatch.setattr("sglib.data.dataset.load_sequences", lambda config, cache: "dataset")
    monkeypatch.setattr(
        experiments,
        "pretrain",
        lambda store, config, dataset, force: seen.update(store=store, config=config, force=force) or "pretrain",
    )
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    assert args.func(args) == 0
    config = seen["config"]
    assert seen["force"] and config.data.road_root == str(tmp_path) and config.pretrain.batch_size == 4
    assert (config.trainer.accelerator, config.trainer.devices, config.trainer.strategy) == ("cpu", 2, "ddp")
    assert capsys.readouterr().out.strip() == str(tmp_path / "results" / "pretrain")


def test_fewer_sequences_per_process_than_a_batch_stop_before_training(workspace):
    """drop_last with more than a batch in the split: a share under the per-process batch would give 0 batches."""
    from sglib.data.dataset import split_indices

    config, dataset = workspace
    train = len(split_indices(config, dataset)[0])
    share = -(-train // 2)
    on_two = {"accelerator": "cpu", "devices": 2, "strategy": "ddp"}
    for batch, fits in ((share, True), (share + 1, False), (train, True)):  # a batch of the whole split is not dropped
        check = config.override(trainer=on_two, pretrain={"batch_size": batch})
        if fits:
            check_rank_batches(check, dataset)
        else:
            with pytest.raises(InputError, match=f"{train} training sequences give each of 2 processes {share}, fewer"):
                check_rank_batches(check, dataset)
    check_rank_batches(config.override(pretrain={"batch_size": share + 1}), dataset)  # one process draws them all


def _reference_step(module, dataset, seed: int, step: int, rank_indices: list[list[int]]):
    """One process's InfoNCE of the global batch, built as the DDP ranks build it."""
    views = [
        module.project_views(dataset.collate(idx), _views_generator(seed, step, rank))
        for rank, idx in enumerate(rank_indices)
    ]
    z1, z2 = (torch.cat([v[i] for v in views]) for i in (0, 1))
    local = [info_nce(a, b, tau=module.hparams.pretrain["tau"]) for a, b in views]
    return info_nce(z1, z2, tau=module.hparams.pretrain["tau"]), local


def _biases_before_batchnorm(module: torch.nn.Module) -> set[str]:
    """Biases of a Linear feeding a BatchNorm: their gradient is zero in exact arithmetic."""
    names = set()
    for prefix, seq in module.named_modules():
        if isinstance(seq, torch.nn.Sequential):
            for (i, layer), after in zip(enumerate(seq), list(seq)[1:]):
                if (
                    isinstance(layer, torch.nn.Linear)
                    and layer.bias is not None
                    and isinstance(after, torch.nn.BatchNorm1d)
                ):
                    names.add(f"{prefix}.{i}.bias")
    return names


@pytest.fixture()
def one_thread():
    """One intra-op thread, as Lightning gives each of 2 processes on 2 cores; restored after."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_ddp_ranks_agree_and_match_one_process(two_ranks, workspace, one_thread):
    config, dataset = workspace
    records = [torch.load(two_ranks / f"rank{r}.pt", weights_only=True) for r in range(2)]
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
    # each rank drew its own half of the global batch of 8
    for step in range(STEPS):
        a, b = first["indices"][step], second["indices"][step]
        assert len(a) == len(b) == 4 and not set(a) & set(b) and set(a) | set(b) <= set(range(8))

    module = ContrastivePretraining(
        dataset.num_features, dataset.store.num_relations, asdict(config.model), asdict(config.pretrain), config.seed
    )
    module.load_state_dict(first["initial"], strict=False)  # parameters; BatchNorm buffers start equal
    module.train()
    optimizer = module.configure_optimizers()
    for step in range(STEPS):
        loss, local = _reference_step(
            module, dataset, config.seed, step, [first["indices"][step], second["indices"][step]]
        )
        for record in records:
            torch.testing.assert_close(
                torch.tensor(record["losses"][step]), loss.detach(), rtol=1e-5, atol=1e-6 if step == 0 else 1e-5
            )
        if step == 0:
            # two InfoNCE over 4 are not one over 8: without the gather the loss would differ
            assert abs((sum(local) / 2 - loss).item()) > 1e-3
        optimizer.zero_grad()
        loss.backward()
        if step == 0:
            for name, param in module.named_parameters():
                torch.testing.assert_close(first["grads"][0][name], param.grad, rtol=1e-4, atol=1e-6, msg=name)
        optimizer.step()
    flat = _biases_before_batchnorm(module)
    assert flat
    for name, param in module.named_parameters():
        atol = 2 * STEPS * config.pretrain.lr if name in flat else 1e-4
        torch.testing.assert_close(first["final"][name], param.detach(), rtol=0, atol=atol, msg=name)
        assert not torch.equal(first["final"][name], first["initial"][name]), f"{name} did not train"


def test_depth_on_two_ranks_equals_one_process(two_ranks, workspace):
    """Each shard computed by one rank; the RIDs equal one process's, bit for bit."""
    config, dataset = workspace
    ann, rows = dataset.ann, np.unique(dataset.windows.rows)
    backend = DptDepth(two_ranks.parent / "tiny-dpt", batch_size=2)
    one = predict_rids(ann, rows, backend, two_ranks.parent / "one", config.trainer, workers=0)
    ranks = [json.loads((two_ranks / f"depth{r}.json").read_text()) for r in range(2)]
    assert min(r["shards"] for r in ranks) > 0 and sum(r["shards"] for r in ranks) == one["shards"]
    assert sum(r["frames"] for r in ranks) == one["frames"] > 0
    for a, b in zip(
        rid_cache.read_shards(two_ranks / "rids", ann, "dpt"),
        rid_cache.read_shards(two_ranks.parent / "one", ann, "dpt"),
    ):
        np.testing.assert_array_equal(a, b)


def test_the_notebooks_and_the_sweeps_pretraining_checks_the_batches_per_process(workspace, tmp_path):
    """The check sits in the one pretraining setup every path goes through (``sglib train``, the
    notebooks' ``experiments.pretrain`` and the sweep's trials), not in one command only."""
    from sglib.data.dataset import split_indices
    from sglib.runs.execution.fit import pretraining_setup

    config, dataset = workspace
    share = -(-len(split_indices(config, dataset)[0]) // 2)
    on_two = config.override(
        trainer={"accelerator": "cpu", "devices": 2, "strategy": "ddp"}, pretrain={"batch_size": share + 1}
    )
    with pytest.raises(InputError, match="fewer"):
        pretraining_setup(on_two, dataset, tmp_path)
