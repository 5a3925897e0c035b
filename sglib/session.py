"""What a notebook's first code cell calls: resolve the profile, the depth source, the
training devices and where results go.

The committed results are the ``paper`` profile on mini-ROAD. Any other run (the smoke
profile, or real ROAD through ``road_root``) writes under ``build/<label>/`` unless
SGLIB_RESULTS / SGLIB_FIGURES say otherwise, so it can never overwrite them. The CLI builds
its configs through the same :func:`depth_settings` and :func:`trainer_settings`.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from sglib.core.cache import Cache
from sglib.core.config import Config, profile_config
from sglib.core.errors import InputError
from sglib.data.depth import BACKENDS, mini_road_backend
from sglib.data.dpt_settings import check_precision
from sglib.learn.cuda import no_cuda_hint
from sglib.report.ledger import data_name
from sglib.runs.store.results import FLAT_GROUND_NOTE, ResultsStore

ACCELERATORS = ("cpu", "gpu", "auto")
DEPTH_BACKENDS = ("auto", *BACKENDS)
WEIGHTS_VARIABLE = "SGLIB_DPT_WEIGHTS"
DPT_PRECISION_VARIABLE = "SGLIB_DPT_PRECISION"


def depth_settings(
    depth_backend: str = "auto",
    dpt_weights: str | None = None,
    dpt_precision: str | None = None,
    *,
    road_root: str | None = None,
) -> dict:
    """The data overrides that choose depth: ``depth_backend``, the DPT weights folder
    (``dpt_weights``, else the SGLIB_DPT_WEIGHTS variable, else none) and, on a real ROAD
    folder ``road_root`` or with ``dpt`` named, the precision of DPT's RIDs to read
    (``dpt_precision``, else SGLIB_DPT_PRECISION, else 32: the shards ``sglib depth
    --precision`` wrote; docs/distributed.md). Mini-ROAD's configs never carry it, so the
    variable set in a shell changes no committed run's key."""
    if depth_backend not in DEPTH_BACKENDS:
        raise InputError(f"unknown depth backend {depth_backend!r} (choose from {', '.join(DEPTH_BACKENDS)})")
    weights = dpt_weights or os.environ.get(WEIGHTS_VARIABLE) or None
    precision = check_precision(dpt_precision or os.environ.get(DPT_PRECISION_VARIABLE) or "32", DPT_PRECISION_VARIABLE)
    return {
        "depth_backend": depth_backend,
        **({"dpt_weights": str(Path(weights).expanduser())} if weights else {}),
        **({"dpt_precision": precision} if road_root or depth_backend == "dpt" else {}),
    }


def trainer_settings(accelerator: str = "cpu", devices: int = 1, precision: str = "32") -> dict:
    """The trainer overrides of a run on ``devices`` of ``accelerator`` at ``precision``; a GPU
    asked for where torch finds none (or fewer than ``devices``), or 16-mixed on the CPU, is a
    one-line InputError instead of a Lightning traceback."""
    if accelerator not in ACCELERATORS:
        raise InputError(f"unknown accelerator {accelerator!r} (choose from {', '.join(ACCELERATORS)})")
    precision = check_precision(precision)
    if not isinstance(devices, int) or devices < 1:
        raise InputError(f"devices must be a positive count, got {devices!r}")
    if accelerator == "gpu":
        import torch

        found = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if found < devices:
            advice = no_cuda_hint() if not found else "use fewer devices or accelerator cpu"
            raise InputError(
                f"accelerator gpu with {devices} device(s) asked for, but torch finds {found} CUDA GPU(s) "
                f"on this machine: {advice}"
            )
    if accelerator == "cpu" and precision == "16-mixed":
        raise InputError("precision 16-mixed needs a GPU; on the CPU use 32 or bf16-mixed")
    return {"accelerator": accelerator, "devices": devices, "precision": precision}


def announce_depth(note: str | None, stream=None) -> None:
    """Say loudly (on ``stream``, default stderr) that a run's depth is the flat-ground
    fallback, where its store's depth ``note`` says so (every table and figure title
    of the run repeats the note); any other note says nothing here."""
    if note == FLAT_GROUND_NOTE:
        rule = "!" * 78
        print(
            f"{rule}\nsglib: {note.upper()}: no DPT weights (--dpt-weights or {WEIGHTS_VARIABLE}) and no "
            f"depth maps under <road root>/depth; proximities come from each box's bottom edge\n{rule}",
            file=stream or sys.stderr,
            flush=True,
        )


def setup(
    profile: str | None = None,
    road_root: str | None = None,
    *,
    depth_backend: str = "auto",
    dpt_weights: str | None = None,
    accelerator: str = "cpu",
    devices: int = 1,
    precision: str = "32",
) -> tuple[Config, ResultsStore]:
    """The run config of a notebook (``profile`` or SGLIB_PROFILE, default ``paper``) with its
    depth source (:func:`depth_settings`) and training devices (:func:`trainer_settings`), and
    its results store, decided once by the guard (:meth:`ResultsStore.for_config`), with the
    machine's cache (a notebook is an entry point: :meth:`~sglib.core.cache.Cache.from_environment`). A flat-
    ground depth is announced on stdout (:func:`announce_depth`): in a notebook, in its first
    cell's output; under ``sglib reproduce``, once on the console (papermill streams the
    notebooks' stderr only)."""
    data = {
        **({"road_root": road_root} if road_root else {}),
        **depth_settings(depth_backend, dpt_weights, road_root=road_root),
    }
    config = profile_config(profile, data=data, trainer=trainer_settings(accelerator, devices, precision))
    store = ResultsStore.for_config(config, Cache.from_environment())
    announce_depth(store.depth_note, sys.stdout)
    return config, store


def data_line(config: Config, store: ResultsStore) -> str:
    """What a chapter's data are, in one line: synthetic mini-ROAD at its level (its video names
    look like ROAD's: docs/mini_road.md) or real ROAD with its depth source, and the profile."""
    if config.data.road_root:
        depth = store.depth_note or f"depth: {config.data.depth_backend}"
        return f"Data: {data_name(config.data)}, {depth}; profile {config.profile}."
    backend = mini_road_backend(config.data.depth_backend)
    return (
        f"Data: {data_name(config.data)}, generated by sglib in ROAD's layout (its video names look like ROAD's; "
        f"docs/mini_road.md), not real driving; depth: {store.depth_note or backend}; profile {config.profile}."
    )


def describe(config: Config, store: ResultsStore):
    """:func:`data_line` as Markdown: what every notebook's first output shows."""
    from IPython.display import Markdown

    return Markdown(data_line(config, store))
