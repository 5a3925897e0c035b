"""The results store: ``paper_results/<run>/`` (or ``build/<label>/results/<run>/``), what
one training run leaves behind (docs/design.md, Results layout).

A run folder holds ``config.json`` (with the cache key), ``predictions.npz``,
``embeddings.npz``, ``attention.npz``, ``environment.json``, CSV logs, ``metrics.json`` and,
where the declared graph keeps it there (:func:`sglib.runs.store.graph.checkpoint_home`), ``model.ckpt``. Every
file is written atomically and ``metrics.json`` last: it marks the run complete (an interrupted run is no cache hit).

An entry point (a CLI command, a notebook's :func:`sglib.session.setup`, ``sglib verify``)
decides the store once, through the guard (:meth:`ResultsStore.for_config`, for the run's
:func:`output_label`: one build folder per profile and, on real ROAD, per depth source), and
passes it down; no module reads the destination from a global. Every table of a store goes
through :meth:`ResultsStore.write_table`, which adds the run's depth note (:func:`with_depth_note`).
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sglib.core import paths
from sglib.core.atomic import atomic_path, write_json, write_text
from sglib.core.cache import CHECKPOINTS, Cache
from sglib.core.config import MODES, Config, DataConfig, section_from_dict
from sglib.core.errors import InputError
from sglib.runs.store.graph import checkpoint_home
from sglib.runs.store.provenance import environment, uncommitted_code

#: The files of a run folder, named here only.
MARKER = "metrics.json"
CONFIG = "config.json"
CHECKPOINT = "model.ckpt"
PREDICTIONS = "predictions.npz"
TEST_PREDICTIONS = "test_predictions.npz"  # on mini-ROAD's test split (sglib.runs.reports.held_out)
TEST_SPLIT_DIR = "test_split"  # the reference predictors' test predictions
REFERENCES = "references.npz"  # their validation predictions (sglib.runs.studies.references)
PROXIMITY_CONFUSION = "proximity_confusion.npz"  # exact against estimated proximity (notebook 01)
EMBEDDINGS = "embeddings.npz"
ATTENTION = "attention.npz"
ENVIRONMENT = "environment.json"
STAGING = ".staging-"
TRASH = ".trash-"


def run_name(base: str, config: Config) -> str:
    """Run folder name: ``base`` for seed 0, ``base-seedN`` otherwise."""
    return base if config.seed == 0 else f"{base}-seed{config.seed}"


def run_names(config: Config) -> dict[str, str]:
    """Names of the pretraining run and the four downstream runs of a config's seed."""
    return {"pretrain": run_name("pretrain", config), **{mode: run_name(mode, config) for mode in MODES}}


def default_token() -> str:
    """One id per training: SGLIB_RUN_TOKEN (set by the CLI for the DDP ranks it launches), else the process id."""
    return os.environ.get("SGLIB_RUN_TOKEN") or str(os.getpid())


def save_arrays(path: Path, **arrays) -> None:
    """A compressed .npz, byte-reproducible: fixed member timestamps (np.savez stamps now),
    so a retraining with the same results writes the same bytes (``sglib verify``)."""
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for key, value in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with archive.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def saved_key(path: Path) -> str | None:
    """The ``key`` array of a saved .npz result, None where there is no file."""
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as saved:
        return str(saved["key"])


def keyed_arrays(path: Path, key: str, compute) -> dict[str, np.ndarray]:
    """The arrays of the .npz result ``path`` kept under ``key`` (beside them): those of ``compute()``,
    saved first where the file holds another key or none."""
    if saved_key(path) != key:
        save_arrays(path, **compute(), key=np.array(key))
    with np.load(path, allow_pickle=False) as saved:
        return {name: saved[name] for name in saved.files if name != "key"}


def _pid_alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


#: What every table and figure of a run on the flat-ground fallback says of its depth.
FLAT_GROUND_NOTE = "depth: flat-ground estimate, not DPT"


def depth_note(data: DataConfig, cache: Cache) -> str | None:
    """The depth source every table (:meth:`ResultsStore.write_table`) and figure title of a run names: on real ROAD
    always (:data:`FLAT_GROUND_NOTE`, DPT with its weights' digest, or the folder's own maps),
    on the embedded mini-ROAD only a flat ground asked for (its ``auto`` is ``estimated``, the
    committed results' depth). Reads the ROAD folder's listing and the weights' digest (``cache``)."""
    from types import SimpleNamespace

    from sglib.data import depth, dpt_settings
    from sglib.data.dataset import dataset_location

    if not data.road_root:
        name = depth.mini_road_backend(data.depth_backend)
        return FLAT_GROUND_NOTE if name == "ground" else None
    root = dataset_location(data, cache)
    name = depth.resolve_backend(data.depth_backend, SimpleNamespace(root=root), data.dpt_weights)
    if name == "dpt" and data.dpt_weights:
        return f"depth: DPT, weights {dpt_settings.weights_digest(data.dpt_weights, cache.digests)[:12]}"
    return {"ground": FLAT_GROUND_NOTE, "files": "depth: the dataset's own maps (depth/)"}.get(name, f"depth: {name}")


def output_label(config, cache: Cache) -> str | None:
    """None for the canonical run, else its build label (:mod:`sglib.core.paths`, the guard): the
    profile on mini-ROAD, or on real ROAD ``road-<profile>-<depth source>``
    (:func:`sglib.data.dataset.depth_source`), so two depth sources never share a folder.
    ``config`` is a :class:`~sglib.core.config.Config` or its ``to_dict()``; ``cache`` remembers the digests."""
    from sglib.data.dataset import depth_source

    if isinstance(config, dict):
        data = section_from_dict(DataConfig, config.get("data") or {})
        config = Config(profile=config.get("profile", paths.CANONICAL_PROFILE), data=data)
    if config.data.road_root:
        return f"road-{config.profile}-{depth_source(config, cache)}"
    return None if config.profile == paths.CANONICAL_PROFILE else config.profile


#: The column of a CSV table that names the run's depth source (:func:`with_depth_note`).
DEPTH_COLUMN = "depth"


def with_depth_note(text: str, suffix: str, note: str | None) -> str:
    """A table's text as :meth:`ResultsStore.write_table` writes it: where the run has a depth
    ``note`` (:func:`depth_note`), a markdown table opens with it in italics, a LaTeX one with it
    as a comment and a CSV gets a last column ``depth`` holding it on every row; once, however
    often a text passes through."""
    if note is None:
        return text
    if suffix in (".md", ".tex"):
        line = f"*{note}*\n\n" if suffix == ".md" else f"% {note}\n"
        return text if text.startswith(line) else line + text
    if suffix != ".csv":
        raise ValueError(f"no depth note rule for a {suffix} table")
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or rows[0][-1:] == [DEPTH_COLUMN]:
        return text
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows([[*rows[0], DEPTH_COLUMN], *([*r, note] for r in rows[1:])])
    return out.getvalue()


@dataclass(frozen=True)
class ResultsStore:
    """One results folder (``root``) and its figures folder: where each run lives, what a run
    keeps, staging and swap, completeness, and reading a saved run back; ``cache`` is the
    machine's cache the entry point chose (:class:`~sglib.core.cache.Cache`: the datasets and
    the checkpoints a run keeps there), passed down with the store."""

    root: Path
    figures: Path
    cache: Cache
    token: str = field(default_factory=default_token)
    depth_note: str | None = None  # named in every table and figure title (:func:`depth_note`)

    @classmethod
    def for_config(cls, config, cache: Cache, root: Path | None = None, figures: Path | None = None) -> "ResultsStore":
        """The store of ``config``'s outputs (a :class:`~sglib.core.config.Config` or its ``to_dict()``), the one
        way a store is made: as the guard decides for its :func:`output_label` (:func:`sglib.core.paths.results_dir`:
        paper_results/ for the canonical run only), or in the folders an entry point chose (``root``: ``--results
        DIR``, ``sglib verify``'s scratch store; ``figures``, else the guard's); its tables and figures name the
        depth source (:func:`depth_note`)."""
        data = config.data if isinstance(config, Config) else section_from_dict(DataConfig, config.get("data", {}))
        label = None if root and figures else output_label(config, cache)  # digests a ROAD folder's depth inputs
        return cls(
            Path(root) if root else paths.results_dir(label),
            Path(figures) if figures else paths.figures_dir(label),
            cache,
            depth_note=depth_note(data, cache),
        )

    def write_table(self, path: Path, text: str) -> str:
        """The one way a table of this store's runs is written (sglib.report: markdown, CSV,
        LaTeX): atomically, naming the depth source where the store has a depth note
        (:func:`with_depth_note`: always on real ROAD). Returns the text written."""
        text = with_depth_note(text, Path(path).suffix, self.depth_note)
        write_text(path, text)
        return text

    @property
    def committed(self) -> bool:
        """Whether this is the checkout's committed paper_results/."""
        return self.root == paths.committed_results_dir()

    @property
    def explanations_dir(self) -> Path:
        """Fidelity, contrastivity, ground-truth and retrieval results."""
        return self.root / "explanations"

    @property
    def sweeps_dir(self) -> Path:
        """The hyperparameter sweeps' databases and tables."""
        return self.root / "sweeps"

    def run_dir(self, name: str) -> Path:
        return self.root / name

    def staging_dir(self, name: str) -> Path:
        """Where a (re)training of ``name`` writes until :meth:`finish_run` swaps it in."""
        return self.root / f"{name}{STAGING}{self.token}"

    def has_run(self, name: str) -> bool:
        """Whether run ``name`` finished (its marker exists)."""
        return (self.run_dir(name) / MARKER).is_file()

    def is_complete(self, name: str, key: str) -> bool:
        """True when run ``name`` finished with the cache ``key`` (same data, config, seed and code)."""
        try:
            saved = self.load_config(name)
        except (OSError, ValueError):
            return False
        return saved.get("key") == key and self.has_run(name)

    def require_runs(self, config: Config) -> dict[str, str]:
        """The run names of ``config``, checked complete (figures never train)."""
        names = run_names(config)
        missing = [n for n in names.values() if not self.has_run(n)]
        if missing:
            raise InputError(f"{self.root}: missing run(s) {', '.join(missing)}; train them first (sglib reproduce)")
        return names

    def leftovers(self, name: str = "*") -> list[Path]:
        """Staging and trash folders (of run ``name``; default: of every run) that a dead process left: a
        training killed before :meth:`finish_run`; ``sglib status`` lists them, the run's next training removes them."""
        if not self.root.is_dir():
            return []
        own = {f"{STAGING}{self.token}", f"{TRASH}{self.token}"}
        return sorted(
            old
            for marker in (STAGING, TRASH)
            for old in self.root.glob(f"{name}{marker}*")
            if not any(old.name.endswith(o) for o in own) and not _pid_alive(old.name.rsplit("-", 1)[-1])
        )

    def start_run(self, name: str, key: str, config: dict, inputs: dict | None = None) -> Path:
        """A fresh staging folder for run ``name`` holding its config (with the cache ``key`` and the
        key's ``inputs``, what ``sglib status`` re-checks); the previous run stays untouched until
        :meth:`finish_run` replaces it. The committed results come from committed code only: a run
        into them while the code it depends on has uncommitted changes is refused (:func:`uncommitted_code`)."""
        if self.committed and (changed := uncommitted_code()):
            raise paths.OutputGuardError(
                f"{self.run_dir(name)}: the committed results are trained from committed code only; "
                f"{', '.join(changed[:3])}{' ...' if len(changed) > 3 else ''} changed: commit first, "
                "or set SGLIB_RESULTS"
            )
        for old in self.leftovers(name):
            shutil.rmtree(old, ignore_errors=True)
        folder = self.staging_dir(name)
        shutil.rmtree(folder, ignore_errors=True)
        write_json(folder / CONFIG, {"key": key, **config, **({"key_inputs": inputs} if inputs else {})})
        return folder

    def finish_run(self, folder: Path, metrics: dict, seed: int) -> Path:
        """Keep what the run's kind keeps (:meth:`keep_checkpoint`), write the environment and the marker, then swap
        the staging folder in by rename (old run -> trash, staging -> final, trash deleted); returns the run folder."""
        # beside its staging folder: a name may hold folders (sweeps/<study>/trial-NNN)
        final = folder.with_name(folder.name.split(STAGING)[0])
        self.keep_checkpoint(folder, final.relative_to(self.root).as_posix())
        write_json(folder / ENVIRONMENT, environment(seed))
        write_json(folder / MARKER, metrics)
        if final == folder:
            return folder
        trash = final.with_name(f"{final.name}{TRASH}{self.token}")
        shutil.rmtree(trash, ignore_errors=True)
        if final.exists():
            os.rename(final, trash)
        os.rename(folder, final)
        shutil.rmtree(trash, ignore_errors=True)
        return final

    def keep_checkpoint(self, folder: Path, name: str) -> None:
        """Keep ``model.ckpt`` where the declared graph keeps run ``name``'s model
        (:func:`~sglib.runs.store.graph.checkpoint_home`): in the run folder (committed), in the
        cache under its key, or nowhere. A kept one loses its callback states
        (:func:`drop_callback_states`)."""
        checkpoint = folder / CHECKPOINT
        if not checkpoint.is_file():
            return
        saved = json.loads((folder / CONFIG).read_text())
        home = checkpoint_home(name, saved.get("key_inputs", {}).get("kind"))
        if home == "discarded":
            checkpoint.unlink()
            return
        drop_callback_states(checkpoint)
        if home == "cache":
            cached = self.cached_checkpoint(saved["key"])
            cached.parent.mkdir(parents=True, exist_ok=True)
            os.replace(checkpoint, cached)

    def checkpoint(self, name: str) -> Path | None:
        """The checkpoint of run ``name``: in its folder, else in the cache under its key; None when neither exists."""
        here = self.run_dir(name) / CHECKPOINT
        if here.is_file():
            return here
        try:
            cached = self.cached_checkpoint(self.load_config(name)["key"])
        except (OSError, ValueError, KeyError):
            return None
        return cached if cached.is_file() else None

    def cached_checkpoint(self, key: str) -> Path:
        """Where the checkpoint of a run that does not keep one in its folder lives: the cache, by key."""
        return self.cache.path(CHECKPOINTS, f"{key}.ckpt")

    def cached_report(self, name: str, key: str, *beside: str) -> dict | None:
        """``explanations/<name>.json`` if computed under ``key`` (and the files ``beside`` it exist), else None."""
        folder = self.explanations_dir
        try:
            cached = json.loads((folder / f"{name}.json").read_text())
        except (OSError, ValueError):
            return None
        return cached if cached.get("key") == key and all((folder / f).is_file() for f in beside) else None

    def save_report(self, name: str, report: dict) -> dict:
        """Write ``explanations/<name>.json`` (numpy scalars as floats, NaN as null) and return
        it as written (keys sorted, as :func:`~sglib.core.atomic.write_json` writes them), so a
        fresh and a cached report are the same object, in the same order."""
        written = json.loads(
            json.dumps(report, default=float, sort_keys=True), parse_constant=lambda c: None if c == "NaN" else float(c)
        )
        write_json(self.explanations_dir / f"{name}.json", written)
        return written

    def run_identity(self, name: str) -> list[str]:
        """What a report computed from run ``name`` depends on: its name, cache key and the
        sha256 of its ``predictions.npz``. A retrain under the same key (``--force``, another
        CPU kind) that changes the model's outputs changes the identity; one that reproduces
        them byte for byte keeps it."""
        return [name, self.run_key(name), self.cache.digests.file(self.run_dir(name) / PREDICTIONS)]

    def run_key(self, name: str) -> str:
        """The cache key of the complete run ``name``."""
        if not self.has_run(name):
            raise InputError(f"{self.run_dir(name)}: missing run {name!r}; train it first (sglib reproduce)")
        return self.load_config(name)["key"]

    def load_arrays(self, name: str, file: str) -> dict[str, np.ndarray]:
        with np.load(self.run_dir(name) / file, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}

    def load_config(self, name: str) -> dict:
        return json.loads((self.run_dir(name) / CONFIG).read_text())

    def load_data_config(self, name: str) -> DataConfig:
        """The data config a saved run was trained with."""
        return section_from_dict(DataConfig, self.load_config(name)["data"])

    def load_metrics(self, name: str) -> dict:
        return json.loads((self.run_dir(name) / MARKER).read_text())

    def load_model(self, name: str):
        """The Lightning module of a saved downstream run (its ``model.ckpt``), in eval mode."""
        from sglib.learn.modules import ActionPrediction

        path = self.checkpoint(name)
        if path is None or not self.has_run(name):
            raise InputError(
                f"{self.run_dir(name)}: no complete run {name!r} with {CHECKPOINT}; train it first (sglib reproduce)"
            )
        return ActionPrediction.load_from_checkpoint(path, map_location="cpu").eval()


def drop_callback_states(checkpoint: Path) -> None:
    """Rewrite a Lightning checkpoint without its callback states. ModelCheckpoint's records the staging folder
    (with the writing process's id), so two byte-identical trainings would leave checkpoints that differ;
    loading a model (:meth:`ResultsStore.load_model`, a PF run's pretrained encoder) never reads them."""
    import torch

    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    if state.pop("callbacks", None) is not None:
        with atomic_path(checkpoint) as tmp, open(tmp, "wb") as handle:
            # a file object: the archive's records are named "archive/", not after the temporary file
            torch.save(state, handle)
