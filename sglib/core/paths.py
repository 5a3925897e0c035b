"""Every path sglib reads or writes, in one place.

Paths are relative to the repository root (or the installed package's parent), never to
the working directory, and each can be overridden by an environment variable.
"""

from __future__ import annotations

import os
from pathlib import Path

from sglib.core.errors import InputError

REPO_ROOT = Path(__file__).resolve().parents[2]


def _env_path(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default


def cache_dir() -> Path:
    """Generated datasets, depth and graph caches (outside git). Env: SGLIB_CACHE."""
    return _env_path("SGLIB_CACHE", REPO_ROOT / ".cache")


#: The one run whose outputs are committed: profile ``paper`` on the embedded mini-ROAD.
CANONICAL_PROFILE = "paper"
_CANONICAL = {"SGLIB_RESULTS": "paper_results", "SGLIB_FIGURES": "figures"}


class OutputGuardError(InputError):
    """A non-canonical run tried to write into the committed paper_results/ or figures/."""


def output_label(config) -> str | None:
    """None for the canonical run, else its build label: the profile on mini-ROAD, or on real
    ROAD ``road-<profile>-<depth source>`` (:func:`depth_source`), so that two depth sources never
    share a folder. ``config`` is a :class:`~sglib.core.config.Config` or its ``to_dict()``."""
    if isinstance(config, dict):
        from sglib.core.config import Config, DataConfig, section_from_dict

        config = Config(
            config.get("profile", CANONICAL_PROFILE), data=section_from_dict(DataConfig, config.get("data") or {})
        )
    if config.data.road_root:
        return f"road-{config.profile}-{depth_source(config)}"
    return None if config.profile == CANONICAL_PROFILE else config.profile


def depth_source(config) -> str:
    """The depth source of a real ROAD config as a folder name: its backend, and but for the flat
    ground (``ground``, no inputs) 8 hex of the digest of its depth fingerprint
    (:func:`sglib.data.dataset.data_inputs`: the maps, or the DPT weights and frames; the file
    digests are cached in ``<cache>/digests.json``), e.g. ``dpt-1a2b3c4d``."""
    from sglib.core.config import stable_hash
    from sglib.data.dataset import data_inputs

    part = data_inputs(config, build=False)["depth"]
    return part["backend"] if part["backend"] == "ground" else f"{part['backend']}-{stable_hash(part, 8)}"


def _output_dir(env: str, kind: str, label: str | None) -> Path:
    """The guard: where outputs of the run labelled ``label`` (:func:`output_label`) go. Only the
    canonical run may resolve to the committed folder; any other goes under build/<label>/<kind>
    unless the environment names a folder, and a folder inside the committed one is refused."""
    committed = REPO_ROOT / _CANONICAL[env]
    if os.environ.get(env):
        folder = _env_path(env, committed)
    else:
        folder = committed if label is None else build_dir() / label / kind
    if label is not None and (folder == committed or committed in folder.parents):
        raise OutputGuardError(
            f"{folder}: only the canonical run (profile paper on mini-ROAD) may write here, not {label!r}"
        )
    return folder


def committed_results_dir() -> Path:
    """paper_results/ of the checkout: the results only the canonical run writes."""
    return REPO_ROOT / _CANONICAL["SGLIB_RESULTS"]


def results_dir(config) -> Path:
    """Trained runs and tables of ``config``: paper_results/ for the canonical run, else
    build/<label>/results. Env: SGLIB_RESULTS. Entry points hold it as a
    :class:`sglib.runs.store.results.ResultsStore`."""
    return _output_dir("SGLIB_RESULTS", "results", output_label(config))


def figures_dir(config) -> Path:
    """Rendered figures, PNG and PDF: figures/ or build/<label>/figures. Env: SGLIB_FIGURES."""
    return labelled_figures_dir(output_label(config))


def labelled_figures_dir(label: str | None) -> Path:
    """:func:`figures_dir` of the run labelled ``label`` (:func:`output_label`, e.g. the name of
    its ``build/notebooks/<label>`` folder; None or ``paper`` for the canonical run)."""
    return _output_dir("SGLIB_FIGURES", "figures", None if label == CANONICAL_PROFILE else label)


def build_dir() -> Path:
    """Executed notebook copies written by ``sglib reproduce``. Env: SGLIB_BUILD."""
    return _env_path("SGLIB_BUILD", REPO_ROOT / "build")


def notebooks_dir() -> Path:
    return REPO_ROOT / "notebooks"
