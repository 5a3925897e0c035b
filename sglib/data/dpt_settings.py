"""DPT-Large's settings (paper, Data Preprocessing): the digest of a local weights folder
(never downloaded), the device it runs on and the precisions of its forward, with the cache
tag each precision gives. The backend itself is :class:`sglib.data.depth.DptDepth`.
"""

from __future__ import annotations

from pathlib import Path

from sglib.core.errors import InputError
from sglib.core.fingerprint import DigestIndex

#: DPT's arithmetic: fp32, or a forward under torch.autocast (Lightning's precision names).
PRECISIONS = ("32", "16-mixed", "bf16-mixed")
DEVICES = ("auto", "cpu", "cuda")


def check_weights(weights: str | Path) -> Path:
    """The DPT weights folder ``weights``; one without ``config.json`` is an InputError."""
    folder = Path(weights).expanduser()
    if not (folder / "config.json").is_file():
        raise InputError(f"{folder}: no DPT weights here (expected config.json and model weights)")
    return folder


def weights_digest(weights: str | Path, digests: DigestIndex) -> str:
    """Content digest of a DPT weights folder (:func:`check_weights`), from the cache's ``digests``."""
    return digests.tree(check_weights(weights))


def torch_device(device: str) -> str:
    """``auto`` -> ``cuda`` where CUDA is present, else ``cpu``; ``cuda`` without CUDA is an InputError."""
    import torch

    if device not in DEVICES:
        raise InputError(f"unknown device {device!r} (choose from {', '.join(DEVICES)})")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError(
            "device cuda asked for, but torch finds no CUDA GPU on this machine (use --device cpu or auto)"
        )
    return device


def precision_tag(precision: str = "32") -> str:
    """The cache tag of DPT at ``precision``: ``dpt`` at fp32 (what a data build computes),
    ``dpt/<precision>`` under autocast."""
    return "dpt" if str(precision) == "32" else f"dpt/{precision}"


def check_precision(precision: str, source: str | None = None) -> str:
    """``precision`` as a string, one of :data:`PRECISIONS`, else an InputError (opened by
    ``source``, where the value came from, e.g. a variable's name)."""
    if str(precision) not in PRECISIONS:
        where = f"{source}: " if source else ""
        raise InputError(f"{where}unknown precision {precision!r} (choose from {', '.join(PRECISIONS)})")
    return str(precision)
