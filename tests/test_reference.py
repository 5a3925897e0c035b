"""sglib.analysis.reference: label-count features and the three reference predictors on toy
datasets whose answers are known."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sglib.analysis import reference
from sglib.analysis.reference import (
    boosted_tree_predictions,
    continue_predictions,
    count_feature_names,
    frame_label_counts,
    majority_predictions,
    reference_predictions,
    reference_scores,
    window_features,
)
from sglib.core.proximity import NEAR, NEAR_COLLISION, VISIBLE

NAMES = ["agent:Car", "agent:Ped", "action:Mov", "loc:VehLane", "ego"]
CAR, PED, MOV, LANE = range(4)


def store_of(frames: list[list[tuple[int, int]]]):
    """A SceneGraphStore-like store: per frame an ego node and agents (agent class, proximity);
    pedestrians also move, cars stand in the lane."""
    x, proximity, ptr = [], [], [0]
    for agents in frames:
        x.append([0, 0, 0, 0, 1])
        proximity.append(-1)
        for agent, prox in agents:
            x.append([agent == CAR, agent == PED, agent == PED, agent == CAR, 0])
            proximity.append(prox)
        ptr.append(len(x))
    proximity = torch.tensor(proximity)
    return SimpleNamespace(
        x=torch.tensor(x, dtype=torch.float32),
        proximity=proximity,
        is_ego=proximity < 0,
        node_ptr=torch.tensor(ptr),
        feature_names=NAMES,
    )


def test_frame_label_counts_by_hand():
    store = store_of([[], [(CAR, VISIBLE), (CAR, NEAR), (PED, NEAR_COLLISION)], [(PED, NEAR)]])
    counts = frame_label_counts(store)
    # columns: Car, Ped, Mov, VehLane, visible, near, near_collision (the ego column is left out)
    np.testing.assert_array_equal(counts, [[0, 0, 0, 0, 0, 0, 0], [2, 1, 1, 2, 1, 1, 1], [0, 1, 1, 0, 0, 1, 0]])
    names = count_feature_names(store, seq_len=2)
    assert names[:7] == [
        "t0:agent:Car",
        "t0:agent:Ped",
        "t0:action:Mov",
        "t0:loc:VehLane",
        "t0:proximity:visible",
        "t0:proximity:near",
        "t0:proximity:near_collision",
    ]
    assert len(names) == 14 and names[7] == "t1:agent:Car"


def toy_dataset(n: int = 600, seq_len: int = 3, seed: int = 0, transitions: float = 0.25):
    """Windows whose label is a rule on the last frame's counts: 1 (stop) if an agent is
    near_collision, else 2 (slow) if two or more cars are in the lane, else 0 (move); the
    ego's last-frame action equals the label except on a ``transitions`` share of windows."""
    rng = np.random.default_rng(seed)
    frames, labels = [], []
    for _ in range(n):
        window = [
            [(int(rng.integers(0, 2)), int(rng.integers(0, 3))) for _ in range(rng.integers(0, 4))]
            for _ in range(seq_len)
        ]
        last = window[-1]
        stop = any(p == NEAR_COLLISION for _, p in last)
        labels.append(1 if stop else (2 if sum(a == CAR for a, _ in last) >= 2 else 0))
        frames += window
    labels = np.array(labels)
    change = rng.random(n) < transitions
    ego_last = np.where(change, (labels + 1) % 3, labels)
    # FrameTable rows: frame k of window s is row s * T + k; only the last frames' actions matter here
    ego = np.full(n * seq_len, 0, dtype=np.int64)
    ego[np.arange(n) * seq_len + seq_len - 1] = ego_last
    return SimpleNamespace(
        store=store_of(frames),
        frames=torch.arange(n * seq_len).reshape(n, seq_len),
        labels=torch.from_numpy(labels),
        class_names=["move", "stop", "slow"],
        windows=SimpleNamespace(rows=np.arange(n * seq_len).reshape(n, seq_len)),
        ann=SimpleNamespace(frames=SimpleNamespace(ego_action=ego)),
    ), change


def test_window_features_stack_the_frames_in_order():
    ds, _ = toy_dataset(n=5)
    counts = frame_label_counts(ds.store)
    features = window_features(ds, [3, 1])
    assert features.shape == (2, 3 * 7)
    np.testing.assert_array_equal(features[0], counts[[9, 10, 11]].reshape(-1))
    np.testing.assert_array_equal(features[1], counts[[3, 4, 5]].reshape(-1))


def test_majority_and_continue():
    assert majority_predictions(np.array([2, 0, 2, 1]), 3).tolist() == [2, 2, 2]
    assert majority_predictions(np.array([1, 0]), 2).tolist() == [0, 0]  # ties: the lowest id
    assert continue_predictions(np.array([3, -1, 0]), fallback=5).tolist() == [3, 5, 0]


def test_boosted_tree_learns_a_rule_in_the_counts():
    ds, _ = toy_dataset(n=800)
    train, val = np.arange(600), np.arange(600, 800)
    y = ds.labels.numpy()
    pred = boosted_tree_predictions(window_features(ds, train), y[train], window_features(ds, val), seed=0)
    assert (pred == y[val]).mean() > 0.97
    again = boosted_tree_predictions(window_features(ds, train), y[train], window_features(ds, val), seed=0)
    np.testing.assert_array_equal(pred, again)  # seeded


def test_the_class_weighted_tree_weighs_each_class_alike():
    # f = 0: 60 windows of class 0 and 20 of class 1; f = 1: 40 of class 0 and 5 of class 1. Plainly, class 0 wins
    # both; with weights 1/100 and 1/25 class 1 holds 0.8 of its weight at f = 0 against class 0's 0.6.
    x = np.repeat([[0.0], [1.0], [0.0], [1.0]], [60, 40, 20, 5], axis=0)
    y = np.repeat([0, 0, 1, 1], [60, 40, 20, 5])
    probe = np.array([[0.0], [1.0]])
    assert boosted_tree_predictions(x, y, probe).tolist() == [0, 0]
    assert boosted_tree_predictions(x, y, probe, class_weighted=True).tolist() == [1, 0]


def test_reference_predictions_and_scores_on_the_toy_split():
    ds, change = toy_dataset(n=800, seed=1)
    train, val = np.arange(600), np.arange(600, 800)
    y = ds.labels.numpy()
    preds = reference_predictions(ds, train, val, seed=0)
    assert set(preds) == set(reference.PREDICTORS)
    assert all(len(p) == len(val) for p in preds.values())
    assert (preds["majority"] == np.bincount(y[train]).argmax()).all()
    np.testing.assert_array_equal(preds["continue"], ds.ann.frames.ego_action[ds.windows.rows[val, -1]])
    last = ds.ann.frames.ego_action[ds.windows.rows[val, -1]]
    scores = reference_scores(preds, y[val], last, len(ds.class_names))
    cont = scores["continue"]
    assert cont["transition"]["n"] == change[val].sum() and cont["steady"]["n"] == (~change[val]).sum()
    assert cont["transition"]["weighted_f1"] == 0.0 and cont["steady"]["weighted_f1"] == 1.0
    assert scores["boosted_tree"]["all"]["weighted_f1"] > 0.97
    assert scores["boosted_tree"]["transition"]["weighted_f1"] > 0.9  # it reads the scene, not the ego
    majority = scores["majority"]["all"]
    assert majority["weighted_f1"] == pytest.approx(
        majority["f1"][int(preds["majority"][0])] * majority["support"][int(preds["majority"][0])] / len(val)
    )


def test_counts_of_a_real_store_match_the_annotations(fixture_workspace):
    _, ds = fixture_workspace()
    counts = frame_label_counts(ds.store)
    ann, ptr = ds.ann, ds.ann.frames.box_ptr
    for g, row in enumerate(ds.store.frame_row.numpy()):
        boxes = slice(ptr[row], ptr[row + 1])
        expected = np.concatenate([ann.boxes.agent[boxes], ann.boxes.action[boxes], ann.boxes.loc[boxes]], 1).sum(0)
        np.testing.assert_array_equal(counts[g, :-3], expected)
        assert counts[g, -3:].sum() == ptr[row + 1] - ptr[row]
