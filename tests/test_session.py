"""What an entry point decides once (sglib.session): the depth source (SGLIB_DPT_WEIGHTS, the
flat-ground fallback announced and named in every table caption and figure title of the run)
and the training devices (a missing GPU is one line)."""

from __future__ import annotations

import matplotlib

matplotlib.use("agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from sglib import session
from sglib.core.config import DataConfig, profile_config
from sglib.core.errors import InputError
from sglib.report import figures, tables
from sglib.runs.store.results import FLAT_GROUND_NOTE, ResultsStore, depth_note


@pytest.fixture
def outputs(tmp_path, cache, monkeypatch):
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))  # what an entry point (session.setup) passes down
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    monkeypatch.setenv("SGLIB_FIGURES", str(tmp_path / "figures"))
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    return tmp_path


def test_every_real_road_run_names_its_depth(road_copy, outputs, cache, tmp_path):
    from sglib.data.dpt_settings import weights_digest
    from test_depth import save_tiny_dpt

    root = str(road_copy)
    assert depth_note(DataConfig(road_root=root), cache) == FLAT_GROUND_NOTE  # real ROAD, no weights, no maps
    weights = save_tiny_dpt(tmp_path / "weights")
    assert (
        depth_note(DataConfig(road_root=root, dpt_weights=str(weights)), cache)
        == f"depth: DPT, weights {weights_digest(weights, cache.digests)[:12]}"
    )
    assert depth_note(DataConfig(), cache) is None  # the embedded mini-ROAD: estimated, as the committed results
    assert depth_note(DataConfig(depth_backend="ground"), cache) == FLAT_GROUND_NOTE
    (road_copy / "depth").mkdir()
    assert depth_note(DataConfig(road_root=root), cache) == "depth: the dataset's own maps (depth/)"


def test_setup_announces_the_fallback_once_and_reads_the_weights_variable(road_copy, outputs, monkeypatch, capsys):
    config, store = session.setup("smoke", str(road_copy))
    assert store.depth_note == FLAT_GROUND_NOTE
    out = capsys.readouterr().out  # a notebook's first cell shows it; papermill streams stderr only
    assert out.count(FLAT_GROUND_NOTE.upper()) == 1
    from test_depth import save_tiny_dpt

    weights = save_tiny_dpt(outputs / "weights")
    monkeypatch.setenv("SGLIB_DPT_WEIGHTS", str(weights))
    config, store = session.setup("smoke", str(road_copy))
    assert config.data.dpt_weights == str(weights) and store.depth_note.startswith("depth: DPT, weights ")
    assert FLAT_GROUND_NOTE.upper() not in capsys.readouterr().out
    given = save_tiny_dpt(outputs / "given", seed=1)
    assert session.setup("smoke", str(road_copy), dpt_weights=str(given))[0].data.dpt_weights == str(given)


def test_defaults_leave_the_config_as_before(outputs, cache):
    config, store = session.setup("smoke")
    assert config == profile_config("smoke") and store.depth_note is None
    assert store.cache.root == cache.root  # the environment's cache, passed down with the store


def test_a_gpu_where_none_exists_is_one_line(monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(InputError, match="finds 0 CUDA GPU") as error:
        session.trainer_settings("gpu", 1)
    assert "\n" not in str(error.value)
    assert "torch.version.cuda" in str(error.value) and "CUDA wheel of torch 2.13.0" in str(error.value)  # what to do
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert session.trainer_settings("gpu", 2, "16-mixed") == {
        "accelerator": "gpu",
        "devices": 2,
        "precision": "16-mixed",
    }
    with pytest.raises(InputError, match="3 device"):
        session.trainer_settings("gpu", 3)
    with pytest.raises(InputError, match="16-mixed needs a GPU"):
        session.trainer_settings("cpu", 1, "16-mixed")
    with pytest.raises(InputError, match="precision"):
        session.trainer_settings("cpu", 1, "64")


def test_every_table_caption_and_figure_title_names_the_fallback(tmp_path, cache):
    from sglib.runs.studies.designs import SeedTable

    for note in (FLAT_GROUND_NOTE, None):
        store = ResultsStore(tmp_path / str(note), tmp_path / str(note) / "figures", cache, depth_note=note)
        markdown = tables.write_seed_table(
            store, SeedTable("t", "A study", ("method",), ("F1",), [(("PF",), np.ones((2, 1)))], ())
        )
        counts = tables.write_proximity_confusion(store, np.eye(3, dtype=int), frames=3)
        texts = [markdown, (store.root / "t.md").read_text(), (store.root / "table_proximity_confusion.md").read_text()]
        assert all((FLAT_GROUND_NOTE in text) == (note is not None) for text in texts)
        assert len(counts) == 3
        fig, ax = plt.subplots()
        fig.suptitle("Confusion")
        try:
            figures.save(store, fig, "x")
            figures.save(store, fig, "x")  # once, however often saved
            assert fig._suptitle.get_text() == ("Confusion\n" + FLAT_GROUND_NOTE if note else "Confusion")
        finally:
            plt.close(fig)
        untitled = plt.figure()
        try:
            figures.save(store, untitled, "y")
            assert (untitled._suptitle.get_text() if untitled._suptitle else None) == note
        finally:
            plt.close(untitled)


def test_dpt_precision_enters_only_the_configs_that_read_dpt(monkeypatch, tmp_path):
    """SGLIB_DPT_PRECISION set in a shell leaves every mini-ROAD config (and key) as it is."""
    monkeypatch.setenv("SGLIB_DPT_PRECISION", "16-mixed")
    assert "dpt_precision" not in session.depth_settings()
    assert session.depth_settings(road_root=str(tmp_path))["dpt_precision"] == "16-mixed"
    assert session.depth_settings("dpt")["dpt_precision"] == "16-mixed"
