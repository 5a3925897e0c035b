"""Shared fixtures: the hand-made ROAD file of tests/fixtures/road_mini (see its README)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from sglib.data.road import ANNOTATION_FILE, load_annotations

ROAD_MINI = Path(__file__).parent / "fixtures" / "road_mini"


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread in every test (sglib's training default): tiny forwards spin-wait
    with more on a shared 2-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def road_ann():
    """The parsed road_mini annotations (shared: do not modify)."""
    return load_annotations(ROAD_MINI)


@pytest.fixture
def road_copy(tmp_path) -> Path:
    """A fresh ROAD root under tmp_path holding a copy of road_mini's JSON."""
    root = tmp_path / "road"
    root.mkdir()
    shutil.copy(ROAD_MINI / ANNOTATION_FILE, root / ANNOTATION_FILE)
    return root


@pytest.fixture
def cache(tmp_path):
    """An empty cache under tmp_path (:class:`sglib.core.cache.Cache`), as an entry point passes it down."""
    from sglib.core.cache import Cache

    return Cache(tmp_path / "cache")


@pytest.fixture()
def fixture_workspace(road_copy, tmp_path, cache, monkeypatch):
    """``build(**overrides) -> (config, dataset)``: the smoke profile on a copy of road_mini,
    with the ``cache`` fixture's folder (also as SGLIB_CACHE, for entry points) and SGLIB_RESULTS
    inside tmp_path; ``data`` overrides are merged."""
    from sglib.core.config import profile_config
    from sglib.data.dataset import load_sequences

    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))

    def build(**overrides):
        data = {"road_root": str(road_copy), **overrides.pop("data", {})}
        config = profile_config("smoke", data=data, **overrides)
        return config, load_sequences(config, cache)

    return build
