"""Ground-truth explanation metrics of sglib.analysis.groundtruth against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from sglib.analysis import groundtruth as gt


def mann_whitney(score: np.ndarray, positive: np.ndarray) -> float:
    """Reference AUROC: P(positive > negative) + 0.5 P(tie) over all pairs."""
    pos, neg = score[positive], score[~positive]
    diff = pos[:, None] - neg[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def test_auroc_per_window_by_hand_with_ties_and_undefined_windows():
    score = np.array([0.9, 0.1, 0.5, 0.5, 3.0, 2.0, 1.0, 7.0, 7.0, 0.2, 0.3])
    cause = np.array([1, 0, 1, 0, 0, 1, 0, 1, 1, 0, 0], dtype=bool)
    window = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2, 3, 3])
    auroc = gt.window_auroc(score, cause, window, 5)
    # window 0: causes {0.9, 0.5} vs others {0.1, 0.5}: pairs 1, 1, 1, 0.5 -> 3.5 / 4
    # window 1: cause 2.0 vs {3.0, 1.0} -> 0.5; window 2: only causes; 3: none; 4: no nodes
    assert auroc[:2] == pytest.approx([0.875, 0.5])
    assert np.isnan(auroc[2:]).all()


def test_auroc_matches_mann_whitney_on_random_windows_and_large_scores():
    rng = np.random.default_rng(0)
    window = np.repeat(np.arange(50), rng.integers(2, 12, 50))
    score = np.round(rng.normal(0, 30, len(window)))  # large values and ties: no logit squashing
    cause = rng.random(len(window)) < 0.3
    auroc = gt.window_auroc(score, cause, window, 50)
    for w in range(50):
        nodes = window == w
        if 0 < cause[nodes].sum() < nodes.sum():
            assert auroc[w] == pytest.approx(mann_whitney(score[nodes], cause[nodes]))
        else:
            assert np.isnan(auroc[w])


def test_precision_at_k_by_hand_with_ties_shared_out():
    score = np.array([5.0, 4.0, 4.0, 1.0, 2.0, 1.0])
    cause = np.array([0, 1, 0, 1, 1, 0], dtype=bool)
    window = np.array([0, 0, 0, 0, 1, 1])
    assert gt.precision_at_k(score, cause, window, 3, 1)[:2] == pytest.approx([0.0, 1.0])
    # window 0, k=2: 5.0 (not a cause), then one of the tied 4.0s: half a cause -> 0.5 / 2
    assert gt.precision_at_k(score, cause, window, 3, 2)[0] == pytest.approx(0.25)
    # k=3: 5.0 and both 4.0s -> 1 cause of 3; window 1 has 2 agents: 1 cause of min(3, 2)
    assert gt.precision_at_k(score, cause, window, 3, 3)[:2] == pytest.approx([1 / 3, 0.5])
    assert np.isnan(gt.precision_at_k(score, cause, window, 3, 1)[2])


def test_decoy_first_by_hand():
    score = np.array([3.0, 5.0, 1.0, 2.0, 2.0, 2.0, 9.0, 4.0, 0.0])
    cause = np.array([1, 0, 0, 1, 0, 0, 0, 1, 0], dtype=bool)
    decoy = np.array([0, 1, 0, 0, 1, 1, 0, 0, 0], dtype=bool)
    window = np.array([0, 0, 0, 1, 1, 1, 2, 2, 2])
    # 0: decoy 5 > cause 3; 1: cause tied with two decoys -> 2/3; 2: no decoy (the 9 is neither)
    out = gt.decoy_first(score, cause, decoy, window, 3)
    assert out[:2] == pytest.approx([1.0, 2 / 3]) and np.isnan(out[2])


def test_labels_from_a_hand_made_causes_dict_and_from_window_sets():
    causes = {
        "vidA": {"6": {"causes": ["b1"], "decoys": ["b2"]}, "11": {"causes": ["b2"], "decoys": []}},
        "vidB": {"1": {"causes": [], "decoys": ["b1"]}},
    }
    video = np.array(["vidA", "vidA", "vidA", "vidA", "vidB", "vidB", "vidC"], dtype=object)
    frame = np.array(["6", "6", "11", "16", "1", "1", "1"], dtype=object)
    box = np.array(["b1", "b2", "b2", "b1", "b1", "b3", "b1"], dtype=object)
    cause, decoy = gt.label_nodes(video, frame, box, causes)
    assert cause.tolist() == [True, False, True, False, False, False, False]
    assert decoy.tolist() == [False, True, False, False, True, False, False]
    with pytest.raises(ValueError):
        gt.label_nodes(video[:1], frame[:1], box[:1], {"vidA": {"6": {"causes": ["b1"], "decoys": ["b1"]}}})
    window = np.array([0, 0, 1, 1, 2])
    sets = [{"causes": {"b1"}, "decoys": {"b2"}}, {"causes": ["b2"]}, {}]
    cause, decoy = gt.label_nodes_by_window(window, box[:5], sets)
    assert cause.tolist() == [True, False, True, False, False] and decoy.tolist() == [False, True, False, False, False]
    cause, _ = gt.label_nodes_by_window(window, box[:5], {1: {"causes": ["b1"]}})
    assert cause.tolist() == [False, False, False, True, False]


def test_summary_means_and_counts_with_an_undefined_auroc():
    score = np.array([2.0, 1.0, 0.0, 1.0, 2.0, 0.0, 5.0, 3.0, 4.0])
    cause = np.array([1, 0, 0, 1, 0, 0, 0, 1, 1], dtype=bool)
    decoy = np.array([0, 1, 0, 0, 1, 0, 0, 0, 0], dtype=bool)
    window = np.array([0, 0, 0, 1, 1, 1, 2, 3, 3])
    # window 0: AUROC 1, top node a cause; 1: AUROC 0.5, a decoy first; 2: no cause;
    # 3: every agent a cause: AUROC undefined, still a window with a cause (precision 1)
    out = gt.groundtruth_summary(score, cause, decoy, window, 4)
    assert out["auroc"] == pytest.approx(0.75)
    assert out["precision@1"] == pytest.approx(2 / 3)  # 1, 0, 1
    assert out["precision@3"] == pytest.approx((1 / 3 + 1 / 3 + 2 / 2) / 3)
    assert out["decoy_first"] == pytest.approx(0.5)
    assert out["chance_precision"] == pytest.approx((1 / 3 + 1 / 3 + 1) / 3)
    assert {k: out[k] for k in gt.COUNTS} == {
        "windows_with_cause": 3,
        "windows_scored": 2,
        "windows_undefined": 1,
        "windows_with_decoy": 2,
    }
    none = gt.groundtruth_summary(score[6:7], cause[6:7], decoy[6:7], np.array([0]), 1)
    assert np.isnan(none["auroc"]) and np.isnan(none["chance_precision"]) and none["windows_with_cause"] == 0


@pytest.fixture()
def dataset(fixture_workspace):
    return fixture_workspace()[1]


def test_node_keys_name_the_boxes_of_the_collated_nodes(dataset):
    indices = np.array([len(dataset) - 1, 0, 2])
    keys = gt.node_keys(dataset, indices)
    batch = dataset.collate(indices)
    agents = ~batch.is_ego
    assert len(keys["box_id"]) == int(agents.sum())
    graph = batch.batch[agents].numpy()
    assert np.array_equal(keys["window"], graph // batch.seq_len) and np.array_equal(
        keys["frame"], graph % batch.seq_len
    )
    ann = dataset.ann
    for i in range(len(keys["box_id"])):
        w, t, row = keys["window"][i], keys["frame"][i], keys["box_row"][i]
        frame_row = dataset.windows.rows[indices[w], t]
        assert ann.frames.box_ptr[frame_row] <= row < ann.frames.box_ptr[frame_row + 1]
        assert keys["box_id"][i] == ann.boxes.box_id[row]
        assert keys["video"][i] == ann.videos[ann.frames.video[frame_row]]
        assert keys["frame_key"][i] == str(int(ann.frames.frame[frame_row]))
    # and the node features are those of the named box
    agent_columns = len(ann.labels["agent"])
    assert np.array_equal(batch.x[agents][:, :agent_columns].numpy(), ann.boxes.agent[keys["box_row"]])
