"""Node explainers for the action predictor: one score per agent node of each window
(issue "Does the attention explain?"; paper, Explainability Analysis).

Every explainer works on a collated :class:`~sglib.data.batch.SequenceBatch` of B windows
and returns an (N,) float tensor over the batch's nodes: a score for every agent node
(higher = more important for the model's predicted class) and NaN at the ego nodes, which
are never explained. ``model(batch)`` returns ``(logits, out)`` with ``out.node_scores``
(N,) and ``out.temporal_weights`` (B, T), as :class:`~sglib.learn.modules.ActionPrediction`.

- ``sagpool``: the paper's spatial explanation weighted by its temporal one: node ``i`` of
  frame ``t`` of window ``s`` scores ``node_scores[i] * temporal_weights[s, t]`` (SAGPool's
  tanh score times the LSTM attention of the frame), so one ranking covers the T frames.
  tanh scores can be negative (about a third of the PF run's agents), and the weight pulls
  those up towards 0 in little-attended frames;
- ``sagpool_frame``: the SAGPool score alone, per frame (the heat map of the paper's figure);
- ``gnnexplainer``: PyG's :class:`~torch_geometric.explain.algorithm.GNNExplainer` node mask
  (``object``: one learnt sigmoid mask per node; ``attributes``: one per feature, the
  node scoring its highest over its set features);
  one mask is optimised for the whole batch: windows are disjoint graphs, so each window's
  mask entries only get gradient from its own cross-entropy term. PyG averages that term
  over windows and the size/entropy penalties over nodes; with Adam's per-entry steps this
  equals one mask per window except that the penalties weigh as for a window of the
  batch's mean size instead of the window's own;
- ``integrated_gradients``: PyG's ``CaptumExplainer("IntegratedGradients")`` attributions of
  the predicted class's logit to the node features (zero baseline), summed over features
  (signed; ``absolute=True`` sums their magnitudes), all windows in one call: Captum sums
  the B selected logits, and a node's gradient of that sum is its own window's (disjoint
  windows), so the result equals explaining each window alone;
- ``nearest`` (no model): the agent's proximity class, or its relative inverse depth (RID,
  1 = closest) when given: the nearest agent first;
- ``random`` (no model): seeded uniform scores.

:func:`explain_windows` runs one explainer over a dataset's windows in chunks and returns
the agent-node scores with their window, frame and box provenance (:class:`NodeScores`);
:func:`subset_predictions` gives the predictions with an explanation's top-k agents removed
or kept alone, for the fidelity metrics of :mod:`sglib.analysis.faithfulness`.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from sglib.analysis.occlusion import top_agents
from sglib.data.batch import SequenceBatch, remove_nodes
from sglib.data.graphs import gather_ranges

EXPLAINERS = ("sagpool", "sagpool_frame", "gnnexplainer", "integrated_gradients", "nearest", "random")
MODEL_FREE = ("nearest", "random")
#: GNNExplainer: 50 Adam steps at rate 0.1, the rate of the authors' implementation
#: (RexYing/gnn-model-explainer; PyG's default is 100 steps at 0.01, under which the masks
#: barely leave their random initialisation, std 0.1, on the paper-profile model)
GNN_EPOCHS = 50
GNN_LR = 0.1
IG_STEPS = 16  # Captum's default is 50; Gauss-Legendre steps, 8 to 50 rank nodes alike here
CHUNK = 1024  # windows per explainer call
_MULTICLASS = dict(mode="multiclass_classification", task_level="graph", return_type="raw")


# -- model-free and attention explainers ----------------------------------------------------


def _agents_only(batch: SequenceBatch, score: Tensor) -> Tensor:
    return torch.where(batch.is_ego.to(score.device), torch.full_like(score, float("nan")), score.float())


def random_scores(batch: SequenceBatch, seed: int = 0) -> Tensor:
    """Uniform random scores, seeded (the same ``seed`` and batch give the same scores)."""
    generator = torch.Generator().manual_seed(int(seed))
    return _agents_only(batch, torch.rand(batch.num_nodes, generator=generator))


def nearest_scores(batch: SequenceBatch, rid: Tensor | None = None) -> Tensor:
    """The nearest agent first: its RID (N,) when given, else its proximity class
    (visible 0 < near 1 < near_collision 2; ties stay ties)."""
    score = batch.proximity.float() if rid is None else torch.as_tensor(rid, dtype=torch.float32)
    return _agents_only(batch, score)


@torch.no_grad()
def sagpool_scores(model, batch: SequenceBatch, *, per_frame: bool = False) -> Tensor:
    """SAGPool scores, weighted by the temporal attention of their frame unless ``per_frame``."""
    model.eval()
    _, out = model(batch)
    score = out.node_scores.detach().float()
    if not per_frame:
        weights = out.temporal_weights.detach().reshape(-1)  # graph g = s*T + t
        score = score * weights[batch.batch.to(weights.device)]
    return _agents_only(batch, score.cpu())


# -- PyG explainers ---------------------------------------------------------------------------


class SequenceModel(nn.Module):
    """``forward(x, edge_index) -> logits (B, C)``: ``model`` on ``template`` with node
    features ``x`` (PyG's explainers mask them) and edges ``edge_index``; every other field
    (relation types, graph ids, ego flags) comes from ``template``."""

    def __init__(self, model: nn.Module, template: SequenceBatch):
        super().__init__()
        self.model, self.template = model, template

    def forward(self, x: Tensor, edge_index: Tensor, **kwargs) -> Tensor:
        return self.model(self.template.replace(x=x, edge_index=edge_index))[0]


@contextlib.contextmanager
def _frozen(model: nn.Module):
    """Model parameters without gradients (the explainers only need input gradients)."""
    flags = [(p, p.requires_grad) for p in model.parameters()]
    for p, _ in flags:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in flags:
            p.requires_grad_(flag)


@torch.no_grad()
def pred_and_probs(model, batch: SequenceBatch) -> tuple[Tensor, Tensor]:
    """``(pred (B,), probs (B, C))`` of ``model`` on ``batch``."""
    model.eval()
    probs = torch.softmax(model(batch)[0].float(), 1)
    return probs.argmax(1), probs


def gnnexplainer_scores(
    model,
    batch: SequenceBatch,
    *,
    epochs: int = GNN_EPOCHS,
    lr: float = GNN_LR,
    mask_type: str = "object",
    seed: int = 0,
    **coeffs,
) -> Tensor:
    """PyG's GNNExplainer node mask for the predicted class (``explanation_type='model'``)
    of every window, one mask optimised over the batch (``index=None``), ``epochs`` Adam
    steps of rate ``lr`` from a ``seed``-ed initialisation. An ``attributes`` mask scores
    a node by its highest mask over its set features: features at 0 get no gradient, hence
    mask 0, so a sum would rank nodes by how many labels they carry, and a mean would let a
    node's irrelevant labels hide its relevant one. ``coeffs`` override GNNExplainer's
    regularisers (``node_feat_size``, ``node_feat_ent``, ...)."""
    from torch_geometric.explain import Explainer, GNNExplainer

    if mask_type not in ("object", "attributes"):
        raise ValueError(f"mask_type must be 'object' or 'attributes', got {mask_type!r}")
    wrapper = SequenceModel(model, batch)
    explainer = Explainer(
        model=wrapper,
        algorithm=GNNExplainer(epochs=epochs, lr=lr, **coeffs),
        explanation_type="model",
        node_mask_type=mask_type,
        edge_mask_type=None,
        model_config=_MULTICLASS,
    )
    with _frozen(model), torch.random.fork_rng(devices=[]), torch.enable_grad():
        torch.manual_seed(int(seed))
        explanation = explainer(batch.x, batch.edge_index)
    mask = explanation.node_mask.detach()
    if mask_type == "attributes":  # the node's most kept set feature (features at 0 have no gradient, mask 0)
        mask = torch.where(batch.x != 0, mask, torch.zeros_like(mask)).amax(1, keepdim=True)
    return _agents_only(batch, mask.sum(1).cpu())


def integrated_gradients_scores(
    model, batch: SequenceBatch, *, n_steps: int = IG_STEPS, absolute: bool = False, target: Tensor | None = None
) -> Tensor:
    """Integrated gradients (zero baseline, ``n_steps`` steps) of each window's logit of its
    predicted class (or of ``target`` (B,)) through PyG's CaptumExplainer, all windows in
    one call (``index=None``), summed over each node's features."""
    from torch_geometric.explain import CaptumExplainer, Explainer

    explainer = Explainer(
        model=SequenceModel(model, batch),
        algorithm=CaptumExplainer("IntegratedGradients", n_steps=n_steps),
        explanation_type="model" if target is None else "phenomenon",
        node_mask_type="attributes",
        edge_mask_type=None,
        model_config=_MULTICLASS,
    )
    with _frozen(model), torch.enable_grad():
        explanation = explainer(batch.x, batch.edge_index, target=None if target is None else target.long())
    mask = explanation.node_mask.detach()
    return _agents_only(batch, (mask.abs() if absolute else mask).sum(1).cpu())


def explain(method: str, model, batch: SequenceBatch, *, seed: int = 0, rid: Tensor | None = None, **options) -> Tensor:
    """The scores (N,) of explainer ``method`` (one of :data:`EXPLAINERS`) on ``batch``;
    ``options`` go to the explainer (``epochs``, ``n_steps``, ``mask_type``, ...)."""
    if method == "sagpool":
        return sagpool_scores(model, batch, **options)
    if method == "sagpool_frame":
        return sagpool_scores(model, batch, per_frame=True, **options)
    if method == "gnnexplainer":
        return gnnexplainer_scores(model, batch, seed=seed, **options)
    if method == "integrated_gradients":
        return integrated_gradients_scores(model, batch, **options)
    if method == "nearest":
        return nearest_scores(batch, rid, **options)
    if method == "random":
        return random_scores(batch, seed, **options)
    raise ValueError(f"unknown explainer {method!r}; expected one of {EXPLAINERS}")


# -- over a dataset -------------------------------------------------------------------------


@dataclass
class NodeScores:
    """One explainer's scores of the agent nodes of windows ``index``, in collation order
    (window, then frame, then node order of the frame's graph)."""

    method: str
    index: np.ndarray  # (B,) window ids in the dataset
    pred: np.ndarray  # (B,) predicted class (-1 without a model)
    probs: np.ndarray  # (B, C) class probabilities (empty without a model)
    score: np.ndarray  # (A,) float score of each agent node
    window: np.ndarray  # (A,) position in ``index`` of the node's window
    frame: np.ndarray  # (A,) frame t of the node in its window
    box_row: np.ndarray  # (A,) BoxTable row of the node's box (-1 if unknown)
    seconds: float  # wall time of the explainer calls (predictions included)


def node_box_rows(dataset, indices) -> Tensor:
    """(N,) BoxTable row of every node of ``dataset.collate(indices)`` (-1 at ego nodes)."""
    store = dataset.store
    flat = dataset.frames[torch.as_tensor(np.asarray(indices), dtype=torch.long)].reshape(-1)
    nodes = gather_ranges(store.node_ptr[flat], store.node_ptr[flat + 1] - store.node_ptr[flat])
    return store.box_row[nodes]


@contextlib.contextmanager
def _threads(count: int | None):
    """torch's intra-op threads set to ``count`` for the block (unchanged for None)."""
    before = torch.get_num_threads()
    if count:
        torch.set_num_threads(int(count))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def explain_windows(
    method: str,
    model,
    dataset,
    indices,
    *,
    chunk: int = CHUNK,
    seed: int = 0,
    box_rid: np.ndarray | None = None,
    device=None,
    threads: int | None = 1,
    **options,
) -> NodeScores:
    """Explainer ``method`` on the windows ``indices`` of ``dataset``, ``chunk`` windows per
    call; ``box_rid`` (RID per BoxTable row) turns ``nearest`` from proximity classes to RID.
    Random scores are seeded per chunk (``seed + chunk number``). ``threads`` sets torch's
    thread count for the call (None: leave it): on a shared 2-core machine one thread ran
    the gradient explainers 2.5-3x faster than two (OpenMP waits on the slowest thread)."""
    with _threads(threads):
        return _explain_windows(method, model, dataset, indices, chunk, seed, box_rid, device, options)


def _explain_windows(method, model, dataset, indices, chunk, seed, box_rid, device, options) -> NodeScores:
    if method not in EXPLAINERS:
        raise ValueError(f"unknown explainer {method!r}; expected one of {EXPLAINERS}")
    indices = np.asarray(indices, dtype=np.int64)
    needs_model = method not in MODEL_FREE
    if needs_model:
        model.eval()
        device = device if device is not None else next(iter(model.parameters()), torch.zeros(0)).device
    parts: dict[str, list] = {k: [] for k in ("pred", "probs", "score", "window", "frame", "box_row")}
    seconds = 0.0
    for number, start in enumerate(range(0, len(indices), chunk)):
        part = indices[start : start + chunk]
        batch = dataset.collate(part)
        rows = node_box_rows(dataset, part)
        rid = None
        if method == "nearest" and box_rid is not None:
            rid = torch.as_tensor(np.asarray(box_rid, dtype=np.float32)[rows.clamp(min=0).numpy()])
        began = time.perf_counter()
        if needs_model:
            batch = batch.to(device)
            pred, probs = pred_and_probs(model, batch)
            score = explain(method, model, batch, seed=seed + number, **options)
            parts["pred"].append(pred.cpu().numpy())
            parts["probs"].append(probs.cpu().numpy())
        else:
            score = explain(method, None, batch, seed=seed + number, rid=rid, **options)
        seconds += time.perf_counter() - began
        agents = ~batch.is_ego.cpu()
        graph = batch.batch.cpu()[agents]
        parts["score"].append(score[agents].numpy())
        parts["window"].append((graph // batch.seq_len).numpy() + start)
        parts["frame"].append((graph % batch.seq_len).numpy())
        parts["box_row"].append(rows[agents].numpy())
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    if not needs_model:
        cat["pred"], cat["probs"] = np.full(len(indices), -1), np.zeros((len(indices), 0), dtype=np.float32)
    return NodeScores(
        method=method,
        index=indices,
        pred=cat["pred"].astype(np.int64),
        probs=cat["probs"],
        score=cat["score"].astype(np.float64),
        window=cat["window"].astype(np.int64),
        frame=cat["frame"].astype(np.int64),
        box_row=cat["box_row"].astype(np.int64),
        seconds=seconds,
    )


# -- predictions on explanation subsets (for fidelity) -----------------------------------------


@torch.no_grad()
def subset_predictions(
    model, batch: SequenceBatch, score: Tensor, k: int, *, how: str = "remove"
) -> dict[str, np.ndarray]:
    """Class probabilities (B, C) of ``model`` on the full windows (``full``), without the
    explanation S = each window's top-``k`` agents (``complement``, G minus S) and on S alone
    with the egos (``explanation``, G_S).

    ``how='remove'`` deletes the left-out agents and their edges (as the occlusion fidelity);
    ``how='mask'`` zeroes their features instead, as PyG's ``Explainer.get_masked_prediction``
    does with a hard node mask. Also returns ``size``, the agents in S per window."""
    if how not in ("remove", "mask"):
        raise ValueError(f"how must be 'remove' or 'mask', got {how!r}")
    chosen = top_agents(batch, score, k, per_window=True).to(batch.x.device)
    agents = ~batch.is_ego

    def run(drop):
        if how == "remove":
            return pred_and_probs(model, remove_nodes(batch, drop))[1].cpu().numpy()
        return pred_and_probs(model, batch.replace(x=batch.x * (~drop).unsqueeze(1).to(batch.x.dtype)))[1].cpu().numpy()

    size = torch.bincount((batch.batch // batch.seq_len)[chosen], minlength=batch.num_sequences)
    return {
        "full": pred_and_probs(model, batch)[1].cpu().numpy(),
        "complement": run(chosen),
        "explanation": run(agents & ~chosen),
        "size": size.cpu().numpy(),
    }
