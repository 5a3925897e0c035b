"""Reference predictors of the next ego action, to place the scene-graph models' F1 among.

Each is fitted on the training windows of a split and returns one prediction per
validation window:

- ``majority``: the most frequent training label (the floor);
- ``continue``: the ego's action in the window's last frame, carried forward. An ORACLE:
  it reads the ego's current action label, which the models never see (their inputs are
  the scene graphs alone); it shows how much of the score steadiness alone earns;
- ``boosted_tree``: scikit-learn's HistGradientBoostingClassifier (default parameters,
  seeded) on label counts: for each of the window's n frames, the number of agents with
  each agent, action and location label and in each proximity class (no graph structure,
  no ego label);
- ``boosted_tree_weighted``: the same tree with the methods' class weighting (each training
  window weighs 1 / the frequency of its class, as :func:`sglib.data.datamodule.class_weights`
  weighs the downstream sampler; paper, Downstream Learning Task), since the weighting alone
  moves weighted F1 (issue 32). The majority class has no weighted counterpart: under that
  weighting every class weighs the same.

With default parameters and fewer than 10 000 training windows the tree stops on no held-out
split, so its seed draws nothing: one fit gives the value of every training seed
(docs/statistics.md, "References and chance").

:func:`reference_scores` gives their F1 (via sglib.learn.metrics) on all windows and on the
transition and steady ones (:mod:`sglib.analysis.transitions`).
"""

from __future__ import annotations

import numpy as np

from sglib.analysis.transitions import last_frame_actions, transition_scores
from sglib.core.proximity import NUM_PROXIMITY, PROXIMITY_CLASSES

PREDICTORS = ("majority", "continue", "boosted_tree", "boosted_tree_weighted")


def frame_label_counts(store) -> np.ndarray:
    """(G, L + 3) per graph of a SceneGraphStore: agents per agent/action/location label
    (the node feature columns but ``ego``), then agents per proximity class."""
    x = store.x.numpy()
    agents = ~store.is_ego.numpy()
    proximity = store.proximity.numpy()
    one_hot = np.zeros((len(proximity), NUM_PROXIMITY), dtype=np.float32)
    one_hot[np.flatnonzero(agents), proximity[agents]] = 1.0
    per_node = np.concatenate([x[:, :-1] * agents[:, None], one_hot], axis=1)
    ptr = store.node_ptr.numpy()
    if len(ptr) < 2:
        return np.zeros((0, per_node.shape[1]), dtype=np.float32)
    return np.add.reduceat(per_node, ptr[:-1], axis=0)  # every graph has its ego node: no empty range


def count_feature_names(store, seq_len: int) -> list[str]:
    """Column names of :func:`window_features`: ``t<k>:<label>`` for frame k of the window."""
    names = list(store.feature_names[:-1]) + [f"proximity:{c}" for c in PROXIMITY_CLASSES]
    return [f"t{t}:{name}" for t in range(seq_len) for name in names]


def window_features(dataset, indices) -> np.ndarray:
    """(len(indices), T * (L + 3)) label counts of each window's frames, in frame order."""
    counts = frame_label_counts(dataset.store)
    frames = dataset.frames.numpy()[np.asarray(indices, dtype=np.int64)]
    return counts[frames].reshape(len(frames), -1)


def majority_predictions(y_train: np.ndarray, n_val: int, num_classes: int | None = None) -> np.ndarray:
    """The most frequent training label (ties: the lowest id) for each of ``n_val`` windows."""
    majority = int(np.bincount(np.asarray(y_train, dtype=np.int64), minlength=num_classes or 0).argmax())
    return np.full(n_val, majority, dtype=np.int64)


def continue_predictions(last_actions: np.ndarray, fallback: int) -> np.ndarray:
    """ORACLE: the ego's action in each window's last frame (``fallback`` where it has none);
    it reads the ego's current label, which the models never see."""
    last_actions = np.asarray(last_actions, dtype=np.int64)
    return np.where(last_actions >= 0, last_actions, int(fallback))


def boosted_tree_predictions(
    x_train: np.ndarray, y_train: np.ndarray, x_val: np.ndarray, seed: int = 0, *, class_weighted: bool = False
) -> np.ndarray:
    """HistGradientBoostingClassifier (scikit-learn defaults, ``random_state=seed``) fitted on
    the training features, each window weighing 1 / its class's training frequency when
    ``class_weighted``; its predictions for ``x_val``."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    y_train = np.asarray(y_train, dtype=np.int64)
    weight = 1.0 / np.bincount(y_train)[y_train] if class_weighted else None
    model = HistGradientBoostingClassifier(random_state=seed)
    model.fit(np.asarray(x_train), y_train, sample_weight=weight)
    return model.predict(np.asarray(x_val)).astype(np.int64)


def reference_predictions(dataset, train_idx, val_idx, seed: int = 0, evaluated=None) -> dict[str, np.ndarray]:
    """Predictions of each of :data:`PREDICTORS`, fitted on the windows ``train_idx`` of ``dataset``,
    for the windows ``val_idx`` of ``evaluated`` (default: ``dataset``; another build, e.g. the test split)."""
    evaluated = dataset if evaluated is None else evaluated
    labels = dataset.labels.numpy()
    y_train = labels[np.asarray(train_idx, dtype=np.int64)]
    majority = majority_predictions(y_train, len(val_idx), len(dataset.class_names))
    x_train, x_val = window_features(dataset, train_idx), window_features(evaluated, val_idx)
    return {
        "majority": majority,
        "continue": continue_predictions(
            last_frame_actions(evaluated, val_idx), int(majority[0]) if len(majority) else 0
        ),
        "boosted_tree": boosted_tree_predictions(x_train, y_train, x_val, seed),
        "boosted_tree_weighted": boosted_tree_predictions(x_train, y_train, x_val, seed, class_weighted=True),
    }


def reference_scores(predictions: dict[str, np.ndarray], y_true, last_actions, num_classes: int) -> dict[str, dict]:
    """Per predictor, :func:`~sglib.analysis.transitions.transition_scores` of its ``predictions``
    of windows whose next actions are ``y_true``: per-class and weighted F1 on all, transition and
    steady windows."""
    return {name: transition_scores(y_true, pred, last_actions, num_classes) for name, pred in predictions.items()}
