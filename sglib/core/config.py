"""Run configuration and the two profiles (docs/design.md, Profiles).

``paper`` holds the paper's settings (Experimental Setup: n = 5 frames, 5x downsampling,
hidden 64, embedding 20, projection 32, tau 0.5, pretraining batch 256 x 50 epochs,
PF/URL 30 epochs batch 64 lr 0.02 wd 1e-5, baselines 50 epochs batch 64 lr 1e-3 wd 5e-4,
80/20 random split) on ROAD-sized mini-ROAD. ``smoke`` runs the same code on tiny data
and a few epochs so that every notebook executes in CI.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace

from sglib.core.errors import InputError


@dataclass(frozen=True)
class DataConfig:
    road_root: str | None = None  # a real ROAD folder; None = the embedded mini-ROAD
    synth_profile: str = "paper"  # mini-ROAD size when road_root is None
    synth_seed: int = 0
    synth_level: int = 0  # mini-ROAD difficulty 0-2 (0: the default world; docs/mini_road.md, Difficulty)
    downsample: int = 5
    seq_len: int = 5
    stride: int | None = None  # None = seq_len (non-overlapping windows)
    split: str = "random"  # "random" (the paper's 80/20) or "video" (ROAD split_ids)
    val_fraction: float = 0.2
    split_seed: int = 0  # fixed apart from the training seed, so seeds vary the model, not the split
    train_split: str = "train_1"
    val_split: str = "val_1"
    depth_backend: str = "auto"  # auto (mini-ROAD: estimated) | estimated | files (exact) | ground | dpt
    dpt_weights: str | None = None  # local folder with Intel/dpt-large weights
    dpt_precision: str = "32"  # DPT's forward: 32 | 16-mixed | bf16-mixed (the RID shards `sglib depth` wrote)
    skip_bad_boxes: bool = False


@dataclass(frozen=True)
class GraphConfig:
    relations: tuple[str, ...] = ("proximity",)  # add "colocated" for agent-agent edges


@dataclass(frozen=True)
class ModelConfig:
    hidden_channels: int = 64
    embedding_size: int = 20
    projection_size: int = 32
    num_layers: int = 2
    pool_ratio: float = 0.5
    conv: str = "mrgin"  # mrgin | rgcn | rgat
    pooling: str = "sag"  # sag | none
    temporal: str = "lstm_attn"  # lstm_attn | mean | last
    dropout: float = 0.0


@dataclass(frozen=True)
class PretrainConfig:
    epochs: int = 50
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    tau: float = 0.5
    node_drop: float = 0.2  # probability of dropping each `visible` agent (augmentation 1)
    proximity_shift: float = 0.2  # probability of moving an edge's proximity +-1 (augmentation 2)


@dataclass(frozen=True)
class DownstreamConfig:
    epochs: int = 30
    batch_size: int = 64
    lr: float = 0.02  # the paper's PF/URL rate, for the decoder q_psi
    encoder_lr: float = 1e-3  # PF fine-tunes the pretrained encoder slower: at 0.02 it diverged (README)
    weight_decay: float = 1e-5
    baseline_epochs: int = 50
    baseline_lr: float = 1e-3
    baseline_weight_decay: float = 5e-4
    class_weighted_sampling: bool = True
    label_fraction: float = 1.0  # share of training labels used (label efficiency); the encoder still pretrains on all
    find_lr: bool = False  # Lightning's learning-rate finder, as the paper tuned lr with it


@dataclass(frozen=True)
class TrainerConfig:
    accelerator: str = "cpu"
    devices: int | str = 1
    strategy: str = "auto"
    num_nodes: int = 1
    precision: str = "32"  # Lightning's precision: 32, 16-mixed or bf16-mixed
    num_threads: int = 1  # small graph batches: a second thread gains little and loses much on a busy laptop


@dataclass(frozen=True)
class Config:
    profile: str = "paper"
    seed: int = 0
    data: DataConfig = field(default_factory=DataConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    downstream: DownstreamConfig = field(default_factory=DownstreamConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)

    def to_dict(self) -> dict:
        """The config as a dict; ``data.dpt_precision`` only where it is not fp32 (the RIDs of
        every run before that option existed: their saved configs and keys stay as they were)."""
        out = asdict(self)
        if out["data"]["dpt_precision"] == "32":
            del out["data"]["dpt_precision"]
        return out

    def override(self, **sections) -> "Config":
        """Return a copy with fields replaced, e.g. ``override(model={"conv": "rgcn"}, seed=1)``."""
        changes = {}
        for name, value in sections.items():
            if not hasattr(self, name):
                raise InputError(f"unknown config section {name!r}")
            current = getattr(self, name)
            if is_dataclass(current) and isinstance(value, dict):
                known = {f.name for f in fields(current)}
                unknown = set(value) - known
                if unknown:
                    raise InputError(f"unknown {name} option(s): {', '.join(sorted(unknown))}")
                changes[name] = replace(current, **value)
            else:
                changes[name] = value
        return replace(self, **changes)


#: The config of each profile (module docstring).
PROFILES = {
    "paper": Config(),
    "smoke": Config(
        profile="smoke",
        data=DataConfig(synth_profile="smoke"),
        pretrain=PretrainConfig(epochs=2, batch_size=64),
        downstream=DownstreamConfig(epochs=2, baseline_epochs=2),
    ),
}
PROFILE_NAMES = tuple(PROFILES)

#: The downstream modes in the paper's table order (Experimental Setup).
MODES = ("baseline_no_aug", "baseline_aug", "url", "pf")
#: Short names of the seven ego actions (the paper's table columns), in ROAD's label order.
SHORT_CLASS_NAMES = ("Stop", "Mov", "TurRht", "TurLft", "MovRht", "MovLft", "Ovtak")
#: Columns of every per-class F1 table (Table "Per-class and weighted F1 scores").
F1_COLUMNS = (*SHORT_CLASS_NAMES, "Weighted Avg.")
MODE_TITLES = {"baseline_no_aug": "Baseline (No Aug.)", "baseline_aug": "Baseline (Aug.)", "url": "URL", "pf": "PF"}


def profile_config(profile: str | None = None, **overrides) -> Config:
    """The config of a profile: ``None`` reads SGLIB_PROFILE (default ``paper``)."""
    config = for_profile(PROFILES, profile or os.environ.get("SGLIB_PROFILE", "paper"), "config")
    return config.override(**overrides) if overrides else config


def for_profile(table: dict, profile: str, what: str):
    """The entry of ``profile`` in a ``table`` keyed by profile name; an unknown profile is
    an InputError naming ``what`` the table holds and the profiles it knows."""
    try:
        return table[profile]
    except KeyError:
        raise InputError(f"no {what} for profile {profile!r} (known: {', '.join(table)})") from None


def section_from_dict(cls, values: dict):
    """A config section (e.g. :class:`DataConfig`) from a saved dict; keys the section no
    longer has are ignored, missing ones take their defaults. The one way a saved run's
    config becomes a dataclass again."""
    return cls(**{f.name: values[f.name] for f in fields(cls) if f.name in values})


def stable_hash(obj, length: int = 12) -> str:
    """A short hash of a JSON-serialisable object, stable across processes."""
    blob = json.dumps(obj, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:length]
