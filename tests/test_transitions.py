"""sglib.analysis.transitions: last-frame ego actions, transition/steady masks and their F1."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sglib.analysis.transitions import last_frame_actions, subset_scores, transition_masks, transition_scores
from sglib.learn.metrics import f1_scores

#: A hand-made video: the ego action of 12 frames (-1: no mapped class) ...
EGO = np.array([0, 0, 0, 1, 1, 1, 2, 2, -1, 0, 0, 0])
#: ... cut into windows of 2 frames, each labelled with the next frame's action; [6, 7] has
#: no label (frame 8 maps to no class) and is dropped, [7, 8] ends on that frame.
ROWS = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 8], [9, 10]])
LABELS = EGO[ROWS[:, -1] + 1]


def toy_dataset():
    rows, labels = ROWS[LABELS >= 0], LABELS[LABELS >= 0]  # a window needs a labelled next frame
    return SimpleNamespace(
        ann=SimpleNamespace(frames=SimpleNamespace(ego_action=EGO)), windows=SimpleNamespace(rows=rows), labels=labels
    )


def test_last_frame_actions_read_the_window_end():
    ds = toy_dataset()
    assert ds.labels.tolist() == [0, 1, 1, 1, 2, 2, 0, 0]
    assert last_frame_actions(ds).tolist() == [0, 0, 1, 1, 1, 2, -1, 0]
    assert last_frame_actions(ds, [7, 0, 6]).tolist() == [0, 0, -1]
    assert last_frame_actions(ds).dtype == np.int64


def test_transition_and_steady_masks():
    ds = toy_dataset()
    transition, steady = transition_masks(ds.labels, last_frame_actions(ds))
    # labels 0 1 1 1 2 2 0 0 after last actions 0 0 1 1 1 2 -1 0
    assert transition.tolist() == [False, True, False, False, True, False, False, False]
    assert steady.tolist() == [True, False, True, True, False, True, False, True]
    assert not (transition & steady).any() and not (transition | steady)[6]  # no last action: neither
    with pytest.raises(ValueError):
        transition_masks(np.zeros(3), np.zeros(4))


def test_scores_on_each_subset():
    ds = toy_dataset()
    last = last_frame_actions(ds)
    carry = np.where(last >= 0, last, 0)  # carry the current action forward
    out = transition_scores(ds.labels, carry, last, num_classes=3)
    assert out["transition"]["n"] == 2 and out["steady"]["n"] == 5 and out["all"]["n"] == 8
    assert out["transition"]["weighted_f1"] == 0.0  # carrying forward misses every change
    assert out["steady"]["weighted_f1"] == 1.0 and out["steady"]["f1"] == [1.0, 1.0, 1.0]
    assert out["all"]["weighted_f1"] == pytest.approx(f1_scores(ds.labels, carry, 3)["weighted_f1"])
    oracle = transition_scores(ds.labels, ds.labels, last, num_classes=3)
    assert all(oracle[k]["weighted_f1"] == 1.0 for k in ("all", "transition", "steady"))
    # per-class F1 of the transition subset: labels (1, 2), predictions (0, 1)
    assert out["transition"]["f1"] == [0.0, 0.0, 0.0] and out["transition"]["support"] == [0, 1, 1]


def test_an_empty_subset_scores_zero():
    out = subset_scores(np.array([1, 2]), np.array([1, 2]), np.zeros(2, bool), 3)
    assert out["n"] == 0 and out["weighted_f1"] == 0.0


def test_last_frame_actions_of_a_real_dataset(fixture_workspace):
    _, ds = fixture_workspace()
    last = last_frame_actions(ds)
    assert len(last) == len(ds)
    np.testing.assert_array_equal(last, ds.ann.frames.ego_action[ds.windows.rows[:, -1]])
    # the label is the ego action of the frame after the window's last kept frame
    np.testing.assert_array_equal(ds.labels.numpy(), ds.ann.frames.ego_action[ds.windows.label_row])
