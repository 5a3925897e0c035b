"""Lightning modules, sampling, checkpoints and cached runs on the hand-written ROAD fixture."""

from __future__ import annotations

import copy
import json
from dataclasses import asdict

import numpy as np
import pytest
import pytorch_lightning as pl
import torch
import torch.nn.functional as F

from sglib.core.config import MODES
from sglib.runs.execution import experiments
from sglib.runs.store import provenance, results
from sglib.runs.store.results import ResultsStore
from sglib.data.datamodule import class_weights, eval_loader, train_loader
from sglib.learn.modules import ActionPrediction, ContrastivePretraining, make_trainer


@pytest.fixture()
def workspace(fixture_workspace):
    return fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})


def _module(config, ds, mode="pf"):
    return ActionPrediction(
        ds.num_features, ds.store.num_relations, len(ds.class_names), asdict(config.model), mode, 0.02, 1e-5
    )


def test_class_weights_are_inverse_frequency():
    labels = np.array([0, 0, 0, 1, 2, 2])
    weights = class_weights(labels, 3)
    np.testing.assert_allclose(weights, [1 / 3, 1 / 3, 1 / 3, 1.0, 0.5, 0.5])
    # each class carries the same total weight
    totals = np.bincount(labels, weights=weights)
    np.testing.assert_allclose(totals, 1.0)


def test_class_weighted_sampling_balances_classes(workspace):
    config, ds = workspace
    # a synthetic imbalanced label vector over many copies of the fixture's windows
    ds.labels = torch.tensor([0] * 90 + [1] * 9 + [2] * 1)
    ds.frames = ds.frames[torch.zeros(100, dtype=torch.long)]
    indices = np.arange(100)
    loader = train_loader(ds, indices, batch_size=100, seed=0, weighted=True)
    drawn = torch.cat([batch.y for _ in range(40) for batch in loader])
    shares = torch.bincount(drawn, minlength=3).float() / len(drawn)
    assert torch.allclose(shares, torch.full((3,), 1 / 3), atol=0.03), shares
    plain = torch.cat([batch.y for _ in range(40) for batch in train_loader(ds, indices, 100, seed=0, weighted=False)])
    assert torch.bincount(plain, minlength=3)[0] / len(plain) > 0.85


def test_sampling_is_seeded(workspace):
    config, ds = workspace
    indices = np.arange(len(ds))
    first = [b.index.tolist() for b in train_loader(ds, indices, 2, seed=3, weighted=True)]
    second = [b.index.tolist() for b in train_loader(ds, indices, 2, seed=3, weighted=True)]
    assert first == second


def test_url_encoder_stays_frozen(workspace, tmp_path):
    config, ds = workspace
    module = _module(config, ds, "url")
    before = {k: v.clone() for k, v in module.encoder.state_dict().items()}
    decoder_before = {k: v.clone() for k, v in module.decoder.state_dict().items()}
    modes = []  # the encoder's mode during every training step

    class EncoderMode(pl.Callback):
        def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
            modes.append(pl_module.encoder.training)

    trainer = make_trainer(config.override(), tmp_path / "url", max_epochs=3)
    trainer.callbacks.append(EncoderMode())
    trainer.fit(module, train_loader(ds, np.arange(len(ds)), 2, seed=0, weighted=True))
    assert modes and not any(modes), (
        "URL keeps the frozen encoder in eval mode while training (BN statistics must not drift)"
    )
    module.train()  # also when a caller switches the whole module to training mode
    assert not module.encoder.training and module.decoder.training
    after = module.encoder.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before), "URL must not change encoder weights or buffers"
    assert not all(torch.equal(decoder_before[k], v) for k, v in module.decoder.state_dict().items())
    assert not any(p.requires_grad for p in module.encoder.parameters()), "URL's encoder takes no gradients"


def test_pf_fine_tunes_the_encoder(workspace, tmp_path):
    config, ds = workspace
    module = _module(config, ds, "pf")
    before = {k: v.clone() for k, v in module.encoder.named_parameters()}
    make_trainer(config, tmp_path / "pf", max_epochs=2).fit(
        module, train_loader(ds, np.arange(len(ds)), 2, seed=0, weighted=True)
    )
    assert any(not torch.equal(before[k], v) for k, v in module.encoder.named_parameters())


@pytest.mark.parametrize("kind", ["pretrain", "downstream"])
def test_checkpoint_round_trip_gives_identical_outputs(workspace, tmp_path, kind):
    config, ds = workspace
    if kind == "pretrain":
        module = ContrastivePretraining(
            ds.num_features, ds.store.num_relations, asdict(config.model), asdict(config.pretrain)
        )
        cls = ContrastivePretraining
    else:
        module, cls = _module(config, ds), ActionPrediction
    folder = tmp_path / kind
    make_trainer(config, folder, max_epochs=1).fit(
        module, train_loader(ds, np.arange(len(ds)), 2, seed=0, weighted=False)
    )
    loaded = cls.load_from_checkpoint(folder / "model.ckpt", map_location="cpu")
    batch = ds.collate(list(range(len(ds))))
    module.eval()
    loaded.eval()
    with torch.no_grad():
        a, b = module.encoder(batch), loaded.encoder(batch)
    assert torch.equal(a.context, b.context)
    assert torch.equal(a.node_scores, b.node_scores), "SAGPool scores must survive save/load"
    assert torch.equal(a.kept, b.kept)
    assert torch.equal(a.temporal_weights, b.temporal_weights)
    if kind == "downstream":
        with torch.no_grad():
            assert torch.equal(module(batch)[0], loaded(batch)[0])


def test_runs_are_cached_and_deterministic(workspace, cache):
    config, ds = workspace
    store = ResultsStore.for_config(config, cache)
    runs = experiments.paper_runs(store, config, ds)
    metrics = {m: store.load_metrics(r) for m, r in runs.items()}
    stamp = (store.run_dir(runs["pf"]) / "metrics.json").stat().st_mtime_ns
    checkpoint = (store.run_dir(runs["pf"]) / "model.ckpt").read_bytes()
    identity = store.run_identity(runs["pf"])
    assert experiments.paper_runs(store, config, ds) == runs
    assert (store.run_dir(runs["pf"]) / "metrics.json").stat().st_mtime_ns == stamp, "a cache hit must not retrain"
    forced = experiments.paper_runs(store, config, ds, force=True)
    for mode, run in forced.items():
        again = store.load_metrics(run)
        if mode != "pretrain":
            assert again["f1"] == metrics[mode]["f1"]
        assert again["history"] == metrics[mode]["history"], f"{mode}: same seed must give the same losses"
    # the same bytes: the checkpoint keeps no callback state (ModelCheckpoint's staging path and pid)
    assert (store.run_dir(forced["pf"]) / "model.ckpt").read_bytes() == checkpoint
    assert "callbacks" not in torch.load(store.run_dir(forced["pf"]) / "model.ckpt", weights_only=False)
    assert store.run_identity(forced["pf"]) == identity  # so the reports computed from it stay valid
    for name in ("config.json", "predictions.npz", "embeddings.npz", "attention.npz", "model.ckpt", "environment.json"):
        assert (store.run_dir(runs["pf"]) / name).is_file()
    env = json.loads((store.run_dir(runs["pf"]) / "environment.json").read_text())
    assert env["seed"] == config.seed and env["packages"]["torch"].startswith("2.13.0")
    assert env["cpu"] == provenance.cpu_kind(), "a run records the CPU kind it was made on"


def test_umap_maps_only_for_the_papers_runs(workspace, cache):
    """The paper's downstream runs carry the 2-d UMAP map the UMAP figure draws; a study run
    under its own name and every pretraining keep the 20-d embeddings only."""
    config, ds = workspace
    store = ResultsStore.for_config(config, cache)
    runs = experiments.paper_runs(store, config, ds)
    study = experiments.downstream(store, config, ds, "baseline_no_aug", name="labels-1.00-baseline_no_aug")
    for mode in MODES:
        e = store.load_arrays(runs[mode], "embeddings.npz")
        assert e["train_umap"].shape == (len(e["train_index"]), 2) and e["val_umap"].shape == (len(e["val_index"]), 2)
    for run in (runs["pretrain"], study):
        e = store.load_arrays(run, "embeddings.npz")
        assert "train_umap" not in e and "val_umap" not in e
        assert e["train_embedding"].shape == (len(e["train_index"]), config.model.embedding_size)
    assert experiments.has_umap_map("pf", "pf-seed2", config.override(seed=2))
    assert not experiments.has_umap_map("pf", "pf", config.override(seed=2))


def test_interrupted_run_is_not_trusted(workspace, cache):
    config, ds = workspace
    store = ResultsStore.for_config(config, cache)
    name = experiments.pretrain(store, config, ds)
    key = store.load_config(name)["key"]
    assert store.is_complete(name, key)
    (store.run_dir(name) / results.MARKER).unlink()
    assert not store.is_complete(name, key)


class _LoggedEveryStep(ActionPrediction):
    """The losses and accuracy logged as Lightning's ``on_epoch`` mean, one log call per step."""

    def training_step(self, batch, batch_idx):
        loss = F.cross_entropy(self(batch)[0], batch.y)
        self.log("train_loss", loss, on_step=False, on_epoch=True, batch_size=batch.num_sequences)
        return loss

    def validation_step(self, batch, batch_idx):
        logits, _ = self(batch)
        self.log("val_loss", F.cross_entropy(logits, batch.y), on_epoch=True, batch_size=batch.num_sequences)
        self.log("val_acc", (logits.argmax(1) == batch.y).float().mean(), on_epoch=True, batch_size=batch.num_sequences)
        self._validation.append((batch.y, logits.argmax(1)))


def test_epoch_means_are_lightnings_on_epoch_means(workspace, tmp_path):
    """Logging once per epoch writes the same CSV, digit for digit, as a log call per step;
    the validation batches differ in size, so the mean must weight them."""
    config, ds = workspace
    indices = np.arange(len(ds))
    assert len(ds) % 2, "the last validation batch must be smaller"
    logs = {}
    for cls in (ActionPrediction, _LoggedEveryStep):
        pl.seed_everything(0, verbose=False)
        module = cls(
            ds.num_features,
            ds.store.num_relations,
            len(ds.class_names),
            asdict(config.model),
            "baseline_no_aug",
            0.02,
            1e-5,
        )
        folder = tmp_path / cls.__name__
        make_trainer(config, folder, max_epochs=3).fit(
            module, train_loader(ds, indices, 2, seed=0, weighted=True), eval_loader(ds, indices, 2)
        )
        logs[cls] = (folder / "logs" / "metrics.csv").read_text()
    assert "val_acc" in logs[ActionPrediction] and logs[ActionPrediction].count("\n") > 3
    assert logs[ActionPrediction] == logs[_LoggedEveryStep]


def test_foreach_adam_is_the_per_tensor_loop_bit_for_bit(workspace):
    """Both modules' optimizers run Adam's foreach update, which must equal torch's CPU default."""
    config, ds = workspace
    pretraining = ContrastivePretraining(
        ds.num_features, ds.store.num_relations, asdict(config.model), asdict(config.pretrain)
    )
    assert pretraining.configure_optimizers().defaults["foreach"] is True
    module = _module(config, ds, "pf")
    reference = copy.deepcopy(module)
    fast = module.configure_optimizers()
    assert fast.defaults["foreach"] is True
    reference_params = dict(reference.named_parameters())
    names = {id(p): n for n, p in module.named_parameters()}
    slow = torch.optim.Adam(
        [{**g, "params": [reference_params[names[id(p)]] for p in g["params"]]} for g in fast.param_groups],
        **{**fast.defaults, "foreach": False},
    )
    batch = ds.collate(list(range(len(ds))))
    initial = {n: p.detach().clone() for n, p in module.named_parameters()}
    for _ in range(5):
        for m, optimizer in ((module, fast), (reference, slow)):
            optimizer.zero_grad()
            F.cross_entropy(m(batch)[0], batch.y).backward()
            optimizer.step()
    assert all(torch.equal(p, reference_params[n]) for n, p in module.named_parameters())
    assert not all(torch.equal(p, initial[n]) for n, p in module.named_parameters()), "the steps must move the weights"
