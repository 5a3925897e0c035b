"""The dataset of scene-graph sequences: ROAD layout -> windows -> depth -> graphs.

Built once and cached under a key of the annotation file's content (sha256) and of
every config field that changes the graphs, the graphs also under the digest of the box
RIDs they are built from (:func:`graph_key`); a later load reads the cached tensors. Each
sample is a window of T frame graphs with its next-frame ego-action label and ids back
to its video and frames (paper, Data Preprocessing).
"""

from __future__ import annotations

import hashlib
import pickle
from types import SimpleNamespace
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from sglib.synth import GENERATOR_VERSION, ensure_dataset, mini_road_folder
from sglib.data import depth, dpt_settings, rids, road, video
from sglib.core.atomic import atomic_path
from sglib.core.cache import ANNOTATIONS, GRAPHS, Cache
from sglib.core.fingerprint import DigestIndex, code_fingerprint
from sglib.data.batch import SequenceBatch
from sglib.core.config import Config, DataConfig, stable_hash
from sglib.core.errors import InputError
from sglib.data.graphs import SceneGraphStore, build_scene_graphs, collate
from sglib.data.windows import Windows, make_windows, split_windows
from sglib.core.proximity import proximity_from_rid
from sglib.core.road_layout import DEPTH_MAPS


def dataset_location(data: DataConfig, cache: Cache) -> Path:
    """Where the ROAD folder of a data config is (``road_root``, or the mini-ROAD build's
    folder in ``cache``), without building anything: what figures use to find frame images."""
    if data.road_root:
        return Path(data.road_root).expanduser().resolve()
    return mini_road_folder(cache, data.synth_profile, data.synth_seed, data.synth_level)


def dataset_root(data: DataConfig, cache: Cache) -> Path:
    """The ROAD folder of a data config: ``road_root``, or the mini-ROAD build in ``cache``
    (built on first use)."""
    if data.road_root:
        return dataset_location(data, cache)
    return ensure_dataset(cache, data.synth_profile, data.synth_seed, data.synth_level)


def file_fingerprint(path: Path, digests: DigestIndex) -> dict:
    """The content of an input file as it enters cache keys: its sha256 (never its path or
    mtime, so a fresh clone computes the same keys)."""
    return {"sha256": digests.file(path)}


def annotation_file(data: DataConfig, cache: Cache, build: bool = True) -> Path:
    root = dataset_root(data, cache) if build else dataset_location(data, cache)
    return root / road.ANNOTATION_FILE if root.is_dir() else root


def depth_fingerprint(data: DataConfig, root: Path, digests: DigestIndex) -> dict:
    """What the depth of a data config depends on: the backend it resolves to, its tag and the
    content digest of its inputs (the depth maps, or the DPT weights and the frames; never
    their path), from the cache's ``digests``."""
    where = SimpleNamespace(root=root)
    name = depth.resolve_backend(data.depth_backend, where, data.dpt_weights)
    tag = depth.backend_tag(data.depth_backend, where, data.dpt_weights, data.dpt_precision)
    out: dict = {"backend": name, "tag": tag}
    if name in ("files", "estimated") and (root / DEPTH_MAPS).is_dir():
        out["files"] = depth.maps_digest(root, digests)
    if name == "dpt" and data.dpt_weights:
        out["weights"] = dpt_settings.weights_digest(data.dpt_weights, digests)
    if name == "dpt" and (frames := video.frames_digest(root, digests)) is not None:
        out["frames"] = frames  # DPT's RIDs are a function of the frames' bytes
    return out


def dataset_key(config: Config, source: dict | None, depth_part: dict) -> str:
    """The cache key of a sequence dataset from the digests of its inputs and its config."""
    d = config.data
    return stable_hash(
        {
            "source": source,
            "windows": [d.downsample, d.seq_len, d.stride, d.skip_bad_boxes],
            "depth": depth_part,
            "graph": config.graph.relations,
            "format": 2,
        }
    )


def mini_road_recipe(data: DataConfig) -> dict:
    """What the embedded mini-ROAD build of ``data`` is made from: profile, seed, difficulty
    level, generator version and the digest of the generator's sources. A seed gives a
    byte-identical build on every machine (docs/mini_road.md), so the recipe names the
    build's content without the build: a fresh clone keys its runs without generating."""
    return {
        "profile": data.synth_profile,
        "seed": data.synth_seed,
        "level": data.synth_level,
        "version": GENERATOR_VERSION,
        "code": code_fingerprint("mini_road"),
    }


def _mini_road_depth(data: DataConfig) -> dict | None:
    """The depth part of a mini-ROAD key where the backend needs no file to name it
    (its exact maps come with the recipe): ``auto`` is ``estimated`` there."""
    name = depth.mini_road_backend(data.depth_backend)
    if name in ("estimated", "files", "ground"):
        return {"backend": name, "tag": depth.resolved_backend_tag(name, data.synth_seed)}
    return None


def data_inputs(config: Config, cache: Cache, build: bool = True) -> dict:
    """The data part of a run key, cheap to recompute (no parsing): on real ROAD the digests of
    the annotation file and of the depth inputs (remembered in ``cache``); on the embedded mini-ROAD its
    :func:`mini_road_recipe` (and the depth backend's tag), so nothing is generated to key
    a run. Returns those parts and the dataset key they give."""
    recipe_depth = None if config.data.road_root else _mini_road_depth(config.data)
    if recipe_depth is not None:
        source, depth_part = {"mini_road": mini_road_recipe(config.data)}, recipe_depth
    else:
        path = annotation_file(config.data, cache, build)
        source = file_fingerprint(path, cache.digests) if path.is_file() else None
        depth_part = depth_fingerprint(config.data, path.parent if path.is_file() else path, cache.digests)
    return {"annotations": source, "depth": depth_part, "dataset": dataset_key(config, source, depth_part)}


def depth_source(config: Config, cache: Cache) -> str:
    """The depth source of a real ROAD config as a folder name: its backend, and but for the flat
    ground (``ground``, no inputs) 8 hex of the digest of its depth fingerprint (:func:`data_inputs`:
    the maps, or the DPT weights and frames; file digests remembered in ``cache``),
    e.g. ``dpt-1a2b3c4d``: what keeps two depth sources' outputs apart (docs/distributed.md)."""
    part = data_inputs(config, cache, build=False)["depth"]
    return part["backend"] if part["backend"] == "ground" else f"{part['backend']}-{stable_hash(part, 8)}"


@dataclass
class SequenceDataset(torch.utils.data.Dataset):
    """Windows of T scene graphs; ``dataset[i]`` is ``i``, ``collate`` builds the batch."""

    ann: road.RoadAnnotations
    windows: Windows
    store: SceneGraphStore
    frames: Tensor  # (S, T) graph ids in ``store``
    labels: Tensor  # (S,) next-frame ego action
    key: str

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def __getitem__(self, index: int) -> int:
        return index

    @property
    def class_names(self) -> list[str]:
        return list(self.ann.labels["av_action"])

    @property
    def num_features(self) -> int:
        return int(self.store.x.shape[1])

    def box_proximity(self) -> np.ndarray:
        """Proximity class of every box in ``ann.boxes`` (-1 for boxes outside the windows)."""
        out = np.full(len(self.ann.boxes.box), -1, dtype=np.int64)
        agents = self.store.box_row >= 0
        out[self.store.box_row[agents].numpy()] = self.store.proximity[agents].numpy()
        return out

    def collate(self, indices) -> SequenceBatch:
        index = torch.as_tensor(indices, dtype=torch.long)
        return collate(self.store, self.frames[index], y=self.labels[index], index=index)

    def window(self, index: int):
        """Window ``index`` as a PyG ``Batch`` of its T graphs, with label and provenance."""
        from torch_geometric.data import Batch, Data

        batch = self.collate([index])
        graphs = []
        for t in range(batch.seq_len):
            nodes = (batch.batch == t).nonzero().view(-1)
            keep = batch.batch[batch.edge_index[0]] == t
            graphs.append(
                Data(
                    x=batch.x[nodes],
                    edge_index=batch.edge_index[:, keep] - nodes[0],
                    edge_type=batch.edge_type[keep],
                    proximity=batch.proximity[nodes],
                    frame=int(self.ann.frames.frame[self.windows.rows[index, t]]),
                )
            )
        out = Batch.from_data_list(graphs)
        out.y = self.labels[index]
        out.video = self.ann.videos[int(self.windows.video[index])]
        return out


def load_annotations(data: DataConfig, cache: Cache) -> tuple[road.RoadAnnotations, dict]:
    """The parsed annotations of a data config and the fingerprint of their file.

    Parsing ROAD-sized JSON takes seconds; the parsed tables are kept in ``cache`` (pickle of
    our own arrays) under a key of the file's content (sha256). The entry holds no path: the
    file's current place is attached on loading, so a moved ROAD folder reads its own frames.
    """
    root = dataset_root(data, cache)
    path = annotation_file(data, cache)
    source = file_fingerprint(path, cache.digests) if path.is_file() else None
    if source is None:
        return road.load_annotations(root, skip_bad_boxes=data.skip_bad_boxes), {}
    kept = cache.path(ANNOTATIONS, stable_hash({"source": source, "skip": data.skip_bad_boxes, "format": 2}) + ".pkl")
    path = path.resolve()
    if kept.is_file():
        with open(kept, "rb") as handle:
            return road.RoadAnnotations(path=path, root=path.parent, **pickle.load(handle)), source
    ann = road.load_annotations(path, skip_bad_boxes=data.skip_bad_boxes)
    tables = {f.name: getattr(ann, f.name) for f in fields(ann) if f.name not in ("path", "root")}
    with atomic_path(kept) as tmp:
        with open(tmp, "wb") as handle:
            pickle.dump(tables, handle, protocol=pickle.HIGHEST_PROTOCOL)
    return ann, source


def graph_key(key: str, ann: road.RoadAnnotations, rows: np.ndarray, rid: np.ndarray) -> str:
    """The graph cache key: the dataset ``key`` and the digest of the box RIDs of the frame
    ``rows`` the graphs are built from, so graphs never outlive the RID shards they came from."""
    in_rows = np.zeros(len(ann.frames.frame), dtype=bool)
    in_rows[np.asarray(rows, dtype=np.int64)] = True
    used = np.repeat(in_rows, np.diff(ann.frames.box_ptr))
    digest = hashlib.sha256(np.ascontiguousarray(rid[used], dtype=np.float32).tobytes()).hexdigest()
    return stable_hash({"dataset": key, "rids": digest})


def load_sequences(config: Config, cache: Cache) -> SequenceDataset:
    """Load (or build and keep in ``cache``) the sequence dataset of ``config``: the box RIDs
    from their shards (:func:`sglib.data.rids.box_rids`), the graphs from theirs (:func:`graph_key`)."""
    ann, source = load_annotations(config.data, cache)
    d = config.data
    windows = make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride)
    key = data_inputs(config, cache)["dataset"]
    rows = np.unique(windows.rows)
    backend = depth.make_backend(d.depth_backend, ann, d.dpt_weights, precision=d.dpt_precision, digests=cache.digests)
    rid = rids.box_rids(ann, rows, backend, rids.rid_cache_dir(ann, backend, cache))
    kept = cache.path(GRAPHS, graph_key(key, ann, rows, rid) + ".pt")
    if kept.is_file():
        store = SceneGraphStore(**torch.load(kept, weights_only=True)["store"])
    else:
        proximity = np.where(np.isnan(rid), -1, proximity_from_rid(np.nan_to_num(rid)))
        store = build_scene_graphs(ann, rows, proximity, config.graph.relations)
        with atomic_path(kept) as tmp:
            torch.save({"store": {f.name: getattr(store, f.name) for f in fields(store)}}, tmp)
    graph_of_row = np.full(len(ann.frames.frame), -1, dtype=np.int64)
    graph_of_row[store.frame_row.numpy()] = np.arange(store.num_frames)
    return SequenceDataset(
        ann=ann,
        windows=windows,
        store=store,
        frames=torch.from_numpy(graph_of_row[windows.rows]),
        labels=torch.from_numpy(windows.label.astype(np.int64)),
        key=key,
    )


def subsample_labels(labels: np.ndarray, indices: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """A seeded, class-stratified share of ``indices``: ``ceil(fraction * n_c)`` of each class
    (at least one), for label-efficiency studies. ``fraction = 1`` returns ``indices``.

    Each class takes its first windows in ONE seeded order of ``indices`` that ignores the
    labels, so a smaller share is inside every larger one, and two label sets of the same
    windows (mini-ROAD's difficulty levels relabel the same windows) give the same subsets
    except where their labels differ."""
    if not 0.0 < fraction <= 1.0:
        raise InputError(f"label_fraction must be in (0, 1], got {fraction}")
    if fraction == 1.0:
        return indices
    order = np.asarray(indices)[np.random.default_rng(seed).permutation(len(indices))]
    kept = []
    for c in np.unique(labels[indices]):
        members = order[labels[order] == c]
        kept.append(members[: max(1, int(np.ceil(fraction * len(members) - 1e-9)))])
    return np.sort(np.concatenate(kept))


def split_indices(config: Config, dataset: SequenceDataset) -> tuple[np.ndarray, np.ndarray]:
    """Train and validation window indices of the config's split (random 80/20 or by video)."""
    d = config.data
    return split_windows(
        dataset.ann,
        dataset.windows,
        mode=d.split,
        val_fraction=d.val_fraction,
        seed=d.split_seed,
        train_split=d.train_split,
        val_split=d.val_split,
    )
