"""Scene-graph augmentations for contrastive pretraining (paper, Data Augmentation).

Two stochastic augmentations, chained and drawn independently for every scene graph:
dropping ``visible`` agent nodes, and moving an agent's proximity one class up or down.
Both work on a collated :class:`~sglib.data.batch.SequenceBatch` with whole-batch tensor ops
(per-graph Python augmentation costs several times the model's forward and backward),
and draw from a ``torch.Generator`` so the same seed gives the same views.

Only the ``proximity`` field and the ego<->agent proximity edges change; node features
``x`` are left as they are.
"""

from __future__ import annotations

import torch
from torch import Tensor

from sglib.data.batch import SequenceBatch, remove_nodes
from sglib.core.proximity import NUM_PROXIMITY, VISIBLE


def _uniform(n: int, generator: torch.Generator | None, device: torch.device) -> Tensor:
    """n draws from U[0, 1) on the generator's device, moved to ``device``."""
    draw_device = generator.device if generator is not None else device
    return torch.rand(n, generator=generator, device=draw_device).to(device)


def _check_probability(p: float) -> None:
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"probability must be in [0, 1], got {p}")


def drop_visible_nodes(batch: SequenceBatch, p: float, generator: torch.Generator | None = None) -> SequenceBatch:
    """Drop each ``visible`` agent node with probability ``p``, with its edges.

    The ego and agents at other proximities are never dropped. Node ids are compacted
    in order, so nodes stay sorted by graph.
    """
    _check_probability(p)
    candidate = ~batch.is_ego & (batch.proximity == VISIBLE)
    return remove_nodes(batch, candidate & (_uniform(batch.num_nodes, generator, batch.x.device) < p))


def perturb_proximity(batch: SequenceBatch, p: float, generator: torch.Generator | None = None) -> SequenceBatch:
    """With probability ``p`` move each agent's proximity one class up or down (equally likely).

    The new class is clamped to ``[0, NUM_PROXIMITY - 1]`` (so a ``visible`` agent moved
    down stays ``visible``). The agent's ego->agent and agent->ego proximity edges (types
    below ``NUM_PROXIMITY``) take the new class, so each ego<->agent pair stays one
    scene-graph relation; other edges are untouched.
    """
    _check_probability(p)
    u = _uniform(batch.num_nodes, generator, batch.x.device)
    # One draw per node: u < p/2 moves down, p/2 <= u < p moves up.
    shift = (u < p).long() * torch.where(u < p / 2, -1, 1)
    agent = ~batch.is_ego
    proximity = torch.where(agent, (batch.proximity + shift).clamp(0, NUM_PROXIMITY - 1), batch.proximity)
    changed = proximity != batch.proximity

    src, dst = batch.edge_index
    ego_src, ego_dst = batch.is_ego[src], batch.is_ego[dst]
    agent_end = torch.where(ego_src, dst, src)
    update = (batch.edge_type < NUM_PROXIMITY) & (ego_src ^ ego_dst) & changed[agent_end]
    edge_type = torch.where(update, proximity[agent_end], batch.edge_type)
    return batch.replace(proximity=proximity, edge_type=edge_type)


def augment(
    batch: SequenceBatch,
    *,
    node_drop: float = 0.2,
    proximity_shift: float = 0.2,
    generator: torch.Generator | None = None,
) -> SequenceBatch:
    """One augmented view: :func:`drop_visible_nodes` then :func:`perturb_proximity`."""
    batch = drop_visible_nodes(batch, node_drop, generator)
    return perturb_proximity(batch, proximity_shift, generator)
