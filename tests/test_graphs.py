"""sglib.data.graphs (scene graphs, collate) and sglib.data.dataset.load_sequences on road_mini."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sglib.data import dataset as dataset_module
from sglib.core.config import profile_config
from sglib.core.errors import InputError
from sglib.data.graphs import build_scene_graphs, collate, feature_names
from sglib.core.proximity import NUM_PROXIMITY
from sglib.data.road import load_annotations
from sglib.data.windows import make_windows

A, B, C = 0, 1, 2  # video indices of road_mini's videos A, B, C (its README)
COLOCATED = NUM_PROXIMITY  # relation id of "colocated", after the proximity classes


def row_of(ann, video: int, frame: int) -> int:
    rows = np.flatnonzero((ann.frames.video == video) & (ann.frames.frame == frame))
    assert len(rows) == 1, (video, frame)
    return int(rows[0])


def box_index(ann, box_id: str) -> int:
    return ann.boxes.box_id.index(box_id)


def some_proximity(ann) -> np.ndarray:
    return np.arange(len(ann.boxes.box)) % NUM_PROXIMITY


# --- a naive per-frame reference ---------------------------------------------------------


def reference_graphs(ann, rows, proximity, relations):
    """One graph per frame, built with plain loops over frames and boxes."""
    n_features = len(ann.labels["agent"]) + len(ann.labels["action"]) + len(ann.labels["loc"]) + 1
    graphs = []
    for r in rows:
        start, stop = int(ann.frames.box_ptr[r]), int(ann.frames.box_ptr[r + 1])
        ego = np.zeros(n_features, dtype=np.float32)
        ego[-1] = 1.0
        x, prox, is_ego, box_row, edges = [ego], [-1], [True], [-1], []
        for k, b in enumerate(range(start, stop), start=1):
            features = [*ann.boxes.agent[b], *ann.boxes.action[b], *ann.boxes.loc[b], 0]
            x.append(np.array(features, dtype=np.float32))
            prox.append(int(proximity[b]))
            is_ego.append(False)
            box_row.append(b)
            edges.append((0, k, int(proximity[b])))
            edges.append((k, 0, int(proximity[b])))
        if "colocated" in relations:
            for i, bi in enumerate(range(start, stop), start=1):
                for j, bj in enumerate(range(start, stop), start=1):
                    if i != j and any(ann.boxes.loc[bi] & ann.boxes.loc[bj]):
                        edges.append((i, j, COLOCATED))
        graphs.append(dict(x=np.stack(x), proximity=prox, is_ego=is_ego, box_row=box_row, edges=sorted(edges)))
    return graphs


def store_edges(store, g: int) -> list[tuple[int, int, int]]:
    lo, hi = int(store.edge_ptr[g]), int(store.edge_ptr[g + 1])
    src, dst = store.edge_index[:, lo:hi].tolist()
    return sorted(zip(src, dst, store.edge_type[lo:hi].tolist()))


def assert_store_matches_reference(store, ann, rows, proximity, relations):
    expected = reference_graphs(ann, rows, proximity, relations)
    assert store.num_frames == len(rows)
    assert store.frame_row.tolist() == list(rows)
    assert store.num_relations == NUM_PROXIMITY + ("colocated" in relations)
    node_sizes = [len(g["x"]) for g in expected]
    edge_sizes = [len(g["edges"]) for g in expected]
    assert store.node_ptr.tolist() == np.concatenate([[0], np.cumsum(node_sizes)]).tolist()
    assert store.edge_ptr.tolist() == np.concatenate([[0], np.cumsum(edge_sizes)]).tolist()
    assert store.x.dtype == torch.float32 and store.edge_index.dtype == torch.long
    assert store.edge_type.dtype == torch.long and store.is_ego.dtype == torch.bool
    for g, ref in enumerate(expected):
        lo, hi = int(store.node_ptr[g]), int(store.node_ptr[g + 1])
        np.testing.assert_array_equal(store.x[lo:hi].numpy(), ref["x"])
        assert store.proximity[lo:hi].tolist() == ref["proximity"]
        assert store.is_ego[lo:hi].tolist() == ref["is_ego"]
        assert store.box_row[lo:hi].tolist() == ref["box_row"]
        assert store_edges(store, g) == ref["edges"]


@pytest.mark.parametrize("relations", [("proximity",), ("proximity", "colocated")])
def test_build_matches_naive_reference_on_road_mini(road_ann, relations):
    rows = np.arange(len(road_ann.frames))
    proximity = some_proximity(road_ann)
    store = build_scene_graphs(road_ann, rows, proximity, relations)
    assert_store_matches_reference(store, road_ann, rows, proximity, relations)


def shared_locations(ann):
    """road_mini with locations edited so that frames A6 and A21 hold co-located agents."""
    loc = ann.boxes.loc.copy()
    vehicle_lane, junction = ann.labels["loc"].index("VehLane"), ann.labels["loc"].index("Jun")
    loc[box_index(ann, "A06b2"), vehicle_lane] = 1  # shares VehLane with A06b1
    loc[box_index(ann, "A21b1"), junction] = 1
    loc[box_index(ann, "A21b2"), junction] = 1
    return dataclasses.replace(ann, boxes=dataclasses.replace(ann.boxes, loc=loc))


@pytest.mark.parametrize("relations", [("proximity",), ("proximity", "colocated")])
def test_build_matches_reference_with_colocated_agents(road_ann, relations):
    ann = shared_locations(road_ann)
    rows = np.array([row_of(ann, A, f) for f in (21, 6, 16, 1, 6)])  # unordered, repeated, one empty
    proximity = some_proximity(ann)
    store = build_scene_graphs(ann, rows, proximity, relations)
    assert_store_matches_reference(store, ann, rows, proximity, relations)
    if "colocated" in relations:
        # frame A6: ego + A06b1 (node 1) + A06b2 (node 2), joined both ways
        assert {(1, 2, COLOCATED), (2, 1, COLOCATED)} <= set(store_edges(store, 1))


def random_annotations(seed: int, n_frames: int = 40):
    """A duck-typed annotation set with up to 7 boxes a frame and dense locations."""
    rng = np.random.default_rng(seed)
    n_boxes = rng.integers(0, 8, n_frames)
    n_boxes[:3] = [0, 1, 7]
    total = int(n_boxes.sum())
    labels = {"agent": ["a0", "a1", "a2"], "action": ["b0", "b1"], "loc": ["l0", "l1", "l2", "l3"]}
    return SimpleNamespace(
        labels=labels,
        frames=SimpleNamespace(box_ptr=np.concatenate([[0], np.cumsum(n_boxes)]).astype(np.int64)),
        boxes=SimpleNamespace(
            agent=np.eye(3, dtype=np.uint8)[rng.integers(0, 3, total)],
            action=(rng.random((total, 2)) < 0.5).astype(np.uint8),
            loc=(rng.random((total, 4)) < 0.3).astype(np.uint8),
        ),
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_build_matches_reference_on_random_frames(seed):
    ann = random_annotations(seed)
    rows = np.random.default_rng(seed).permutation(len(ann.frames.box_ptr) - 1)
    proximity = np.random.default_rng(seed + 10).integers(0, NUM_PROXIMITY, len(ann.boxes.agent))
    store = build_scene_graphs(ann, rows, proximity, ("proximity", "colocated"))
    assert_store_matches_reference(store, ann, rows, proximity, ("proximity", "colocated"))
    assert int((store.edge_type == COLOCATED).sum()) > 20  # the colocated path is exercised


# --- feature layout ------------------------------------------------------------------------


def test_feature_names_order(road_ann):
    names = feature_names(road_ann.labels)
    labels = road_ann.labels
    assert names == (
        [f"agent:{n}" for n in labels["agent"]]
        + [f"action:{n}" for n in labels["action"]]
        + [f"loc:{n}" for n in labels["loc"]]
        + ["ego"]
    )
    assert len(names) == 10 + 19 + 12 + 1 and names[-1] == "ego"
    assert names.index("loc:xing") != names.index("action:Xing")


def node_features(store, ann, box_id: str) -> dict[str, float]:
    node = int((store.box_row == box_index(ann, box_id)).nonzero()[0, 0])
    return {name: float(v) for name, v in zip(store.feature_names, store.x[node]) if v}


def test_node_features_are_multi_hot(road_ann):
    store = build_scene_graphs(road_ann, np.arange(len(road_ann.frames)), some_proximity(road_ann))
    assert store.feature_names == feature_names(road_ann.labels)
    assert set(store.x.unique().tolist()) <= {0.0, 1.0}
    ego = store.x[store.is_ego]
    assert (ego[:, -1] == 1).all() and not ego[:, :-1].any()
    assert not store.x[~store.is_ego, -1].any()
    assert node_features(store, road_ann, "A06b2") == {
        "agent:Ped": 1,
        "action:Wait2X": 1,
        "action:XingFmLft": 1,
        "loc:Pav": 1,
        "loc:Jun": 1,
    }
    assert node_features(store, road_ann, "B06b1") == {
        "agent:LarVeh": 1,
        "action:MovTow": 1,
        "action:Brake": 1,
        "action:IncatLft": 1,
        "loc:IncomLane": 1,
    }
    assert node_features(store, road_ann, "A11b1") == {"agent:Bus": 1, "action:Stop": 1, "loc:IncomLane": 1}
    assert node_features(store, road_ann, "A21b1") == {}  # every id dropped out: all-zero row


def test_frame_without_boxes_is_an_ego_only_graph(road_ann):
    row = row_of(road_ann, A, 16)  # annotated, no annos
    store = build_scene_graphs(road_ann, [row], some_proximity(road_ann), ("proximity", "colocated"))
    assert store.node_ptr.tolist() == [0, 1] and store.edge_ptr.tolist() == [0, 0]
    assert store.edge_index.shape == (2, 0) and store.edge_type.shape == (0,)
    assert store.is_ego.tolist() == [True] and store.proximity.tolist() == [-1] and store.box_row.tolist() == [-1]
    assert store.x[0, -1] == 1 and not store.x[0, :-1].any()
    batch = collate(store, torch.zeros((1, 3), dtype=torch.long))
    batch.validate()
    assert batch.num_nodes == 3 and batch.batch.tolist() == [0, 1, 2]


def test_no_rows_gives_an_empty_store(road_ann):
    store = build_scene_graphs(road_ann, np.zeros(0, dtype=np.int64), some_proximity(road_ann))
    assert store.num_frames == 0 and store.x.shape == (0, 42) and store.edge_index.shape == (2, 0)


# --- collate -------------------------------------------------------------------------------


def windows_and_store(ann, relations=("proximity", "colocated")):
    windows = make_windows(ann, downsample=5, seq_len=5, stride=1)
    rows = np.unique(windows.rows)
    store = build_scene_graphs(ann, rows, some_proximity(ann), relations)
    graph_of_row = np.full(len(ann.frames), -1)
    graph_of_row[rows] = np.arange(len(rows))
    return windows, store, torch.from_numpy(graph_of_row[windows.rows])


def test_collate_equals_building_the_frames_directly(road_ann):
    ann = shared_locations(road_ann)
    windows, store, frames = windows_and_store(ann)
    assert len(windows) == 10
    pick = torch.tensor([7, 0, 3, 0])  # unordered, repeated
    y = torch.tensor([5, 6, 7, 8])
    batch = collate(store, frames[pick], y=y, index=pick)
    batch.validate()
    n_seq, seq_len = 4, 5
    assert (batch.num_sequences, batch.seq_len, batch.num_graphs) == (n_seq, seq_len, n_seq * seq_len)
    assert batch.y is y and batch.index is pick

    direct = build_scene_graphs(
        ann, windows.rows[pick.numpy()].reshape(-1), some_proximity(ann), ("proximity", "colocated")
    )
    torch.testing.assert_close(batch.x, direct.x)
    assert torch.equal(batch.is_ego, direct.is_ego) and torch.equal(batch.proximity, direct.proximity)
    sizes = direct.node_ptr[1:] - direct.node_ptr[:-1]
    assert torch.equal(batch.batch, torch.repeat_interleave(torch.arange(n_seq * seq_len), sizes))
    edge_sizes = direct.edge_ptr[1:] - direct.edge_ptr[:-1]
    global_edges = direct.edge_index + torch.repeat_interleave(direct.node_ptr[:-1], edge_sizes)
    assert torch.equal(batch.edge_index, global_edges) and torch.equal(batch.edge_type, direct.edge_type)
    assert int((batch.edge_type == COLOCATED).sum()) > 0

    # graph s*T + t is frame t of sequence s; its edges stay inside it
    for s in range(n_seq):
        for t in range(seq_len):
            g = s * seq_len + t
            source = int(frames[pick[s], t])
            nodes = (batch.batch == g).nonzero().view(-1)
            lo, hi = int(store.node_ptr[source]), int(store.node_ptr[source + 1])
            assert torch.equal(batch.x[nodes], store.x[lo:hi])
            assert bool(batch.is_ego[nodes[0]])
    assert torch.equal(batch.batch[batch.edge_index[0]], batch.batch[batch.edge_index[1]])


def test_collate_of_graphs_without_edges(road_ann):
    windows, store, frames = windows_and_store(road_ann)
    empty = int(np.flatnonzero(store.frame_row.numpy() == row_of(road_ann, A, 16))[0])
    batch = collate(store, torch.full((2, 3), empty))
    batch.validate()
    assert batch.edge_index.shape == (2, 0) and batch.edge_index.dtype == torch.long
    assert batch.edge_type.shape == (0,) and batch.num_nodes == 6
    none = collate(store, torch.zeros((0, 5), dtype=torch.long))
    none.validate()
    assert none.num_graphs == 0 and none.num_nodes == 0 and none.edge_index.shape == (2, 0)


# --- invalid input -------------------------------------------------------------------------


@pytest.mark.parametrize("relations", [("colocated",), ("proximity", "nearby"), (), ("Proximity",)])
def test_invalid_relations(road_ann, relations):
    with pytest.raises(InputError, match="relations"):
        build_scene_graphs(road_ann, [0], some_proximity(road_ann), relations)


@pytest.mark.parametrize("bad", [-1, NUM_PROXIMITY])
def test_proximity_out_of_range_for_a_used_box(road_ann, bad):
    proximity = some_proximity(road_ann)
    proximity[box_index(road_ann, "A06b2")] = bad
    with pytest.raises(InputError, match="proximity"):
        build_scene_graphs(road_ann, [row_of(road_ann, A, 1), row_of(road_ann, A, 6)], proximity)
    # an unused box may lack depth
    store = build_scene_graphs(road_ann, [row_of(road_ann, A, 1), row_of(road_ann, A, 11)], proximity)
    assert store.num_frames == 2


# --- the sequence dataset ------------------------------------------------------------------


@pytest.fixture
def smoke_config(road_copy):
    return profile_config("smoke", data={"road_root": str(road_copy)})


def test_load_sequences_builds_then_hits_the_cache(smoke_config, road_copy, tmp_path, cache, monkeypatch):
    ds = dataset_module.load_sequences(smoke_config, cache)
    ann = load_annotations(road_copy)
    d = smoke_config.data
    windows = make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride)
    assert len(ds) == len(windows) == 3
    assert ds.num_features == 42 and ds.class_names == ann.labels["av_action"]
    assert ds.frames.shape == (3, 5) and int(ds.frames.min()) >= 0
    assert torch.equal(ds.labels, torch.from_numpy(windows.label))
    np.testing.assert_array_equal(ds.store.frame_row.numpy()[ds.frames.numpy()], windows.rows)
    assert cache.root == (tmp_path / "cache").resolve()
    assert len(list((tmp_path / "cache" / "graphs").glob("*.pt"))) == 1

    def never(*args, **kwargs):
        raise AssertionError("the second load must come from the cache")

    monkeypatch.setattr(dataset_module, "build_scene_graphs", never)
    monkeypatch.setattr(dataset_module.depth.GroundDepth, "shard_rids", never)  # RIDs read from their shards
    again = dataset_module.load_sequences(smoke_config, cache)
    assert again.key == ds.key and len(again) == len(ds)
    for field in dataclasses.fields(ds.store):
        first, second = getattr(ds.store, field.name), getattr(again.store, field.name)
        assert torch.equal(first, second) if isinstance(first, torch.Tensor) else first == second, field.name
    assert torch.equal(again.frames, ds.frames) and torch.equal(again.labels, ds.labels)


def test_window_is_a_pyg_batch_of_t_graphs(smoke_config, road_copy, cache):
    ds = dataset_module.load_sequences(smoke_config, cache)
    ann = ds.ann
    for i in range(len(ds)):
        window = ds.window(i)
        assert window.num_graphs == 5
        assert int(window.y) == int(ds.labels[i])
        assert window.video == ann.videos[int(ds.windows.video[i])]
        assert [int(f) for f in window.frame] == ann.frames.frame[ds.windows.rows[i]].tolist()
        batch = ds.collate([i])
        assert torch.equal(window.x, batch.x) and torch.equal(window.edge_index, batch.edge_index)
        assert torch.equal(window.edge_type, batch.edge_type) and torch.equal(window.batch, batch.batch)
    first = ds.window(0)  # A frames 1..21, labelled with frame 26 (AV-TurRht)
    assert first.video == ann.videos[A] and ds.class_names[int(first.y)] == "AV-TurRht"
    assert [int(f) for f in first.frame] == [1, 6, 11, 16, 21]
    assert ds.window(2).video == ann.videos[C]


def test_box_proximity_covers_exactly_the_window_boxes(smoke_config, cache):
    ds = dataset_module.load_sequences(smoke_config, cache)
    ann = ds.ann
    in_windows = np.zeros(len(ann.boxes.box), dtype=bool)
    for r in np.unique(ds.windows.rows):
        in_windows[ann.frames.box_ptr[r] : ann.frames.box_ptr[r + 1]] = True
    proximity = ds.box_proximity()
    assert proximity.shape == (len(ann.boxes.box),)
    assert ((proximity >= 0) == in_windows).all()
    # the ground backend (no depth/ folder): RID of each box's bottom edge, horizon 0.5
    got = {ann.boxes.box_id[b]: int(proximity[b]) for b in np.flatnonzero(in_windows)}
    assert got == {"A01b1": 1, "A06b1": 1, "A06b2": 2, "A11b1": 2, "A21b1": 1, "A21b2": 0, "C01b1": 1}


def test_annotation_cache_holds_no_path_and_follows_a_moved_folder(road_copy, tmp_path, cache, monkeypatch):
    """``mv road road_moved``: the parsed tables are reused, and point at the new folder."""
    data = profile_config("smoke", data={"road_root": str(road_copy)}).data
    first, source = dataset_module.load_annotations(data, cache)
    assert first.root == road_copy.resolve()
    cached = list((tmp_path / "cache" / "annotations").glob("*.pkl"))
    assert len(cached) == 1 and str(road_copy).encode() not in cached[0].read_bytes()
    moved = road_copy.rename(tmp_path / "road_moved")
    monkeypatch.setattr(dataset_module.road, "load_annotations", lambda *a, **k: pytest.fail("parsed again"))
    data = profile_config("smoke", data={"road_root": str(moved)}).data
    ann, again = dataset_module.load_annotations(data, cache)
    assert again == source and ann.path == moved.resolve() / "road_trainval_v1.0.json"
    assert ann.root == moved.resolve() and ann.image_path(0).is_relative_to(moved.resolve())
    np.testing.assert_array_equal(ann.boxes.box, first.boxes.box)
    assert list((tmp_path / "cache" / "annotations").glob("*.pkl")) == cached


def test_graphs_follow_the_rid_shards_they_are_built_from(smoke_config, tmp_path, cache, monkeypatch):
    """Other RIDs in the shards (a restored backup, another precision): the graphs are built
    again from them; the first shards back: the first graphs come back from the cache."""
    from sglib.data import rids

    ds = dataset_module.load_sequences(smoke_config, cache)
    ann, rows = ds.ann, np.unique(ds.windows.rows)
    backend = dataset_module.depth.GroundDepth()
    folder = rids.rid_cache_dir(ann, backend, cache)
    shards = rids.plan_shards(ann, rows[ann.frames.box_ptr[rows + 1] > ann.frames.box_ptr[rows]])
    original = [backend.frame_rids(ann, shard) for shard in shards]
    for shard, values in zip(shards, original):
        rids.write_shard(folder, ann, shard, [1.0 - v for v in values], "ground")
    other = dataset_module.load_sequences(smoke_config, cache)
    assert other.key == ds.key  # the run key names the inputs; the graph cache, the RIDs too
    assert not np.array_equal(other.box_proximity(), ds.box_proximity())
    assert len(list((tmp_path / "cache" / "graphs").glob("*.pt"))) == 2
    for shard, values in zip(shards, original):
        rids.write_shard(folder, ann, shard, values, "ground")
    monkeypatch.setattr(dataset_module, "build_scene_graphs", lambda *a, **k: pytest.fail("graphs built again"))
    np.testing.assert_array_equal(
        dataset_module.load_sequences(smoke_config, cache).box_proximity(), ds.box_proximity()
    )
