"""Contrastive loss L_con (paper, Graph Contrastive Learning: Loss)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def info_nce(z1: Tensor, z2: Tensor, tau: float = 0.5) -> Tensor:
    r"""InfoNCE in its NT-Xent form (SimCLR), symmetric over both views.

    With :math:`\mathbf{u}_1..\mathbf{u}_{2N}` the L2-normalised rows of
    :math:`[\mathbf{z}_1; \mathbf{z}_2]` and :math:`p(k)` the other view of anchor
    :math:`k`:

    .. math::
        \mathcal{L} = \frac{1}{2N} \sum_{k=1}^{2N} -\log
            \frac{\exp(\mathbf{u}_k^\top \mathbf{u}_{p(k)} / \tau)}
                 {\sum_{m \ne k} \exp(\mathbf{u}_k^\top \mathbf{u}_m / \tau)}

    i.e. one positive and 2N - 2 negatives per anchor; self-similarity is excluded.
    The paper uses tau = 0.5.
    """
    if z1.shape != z2.shape or z1.dim() != 2:
        raise ValueError(f"expected two (N, D) views of equal shape, got {tuple(z1.shape)} and {tuple(z2.shape)}")
    n = z1.shape[0]
    u = F.normalize(torch.cat([z1, z2]), dim=1)
    logits = (u @ u.T) / tau
    eye = torch.eye(2 * n, dtype=torch.bool, device=u.device)
    logits = logits.masked_fill(eye, float("-inf"))
    positives = torch.cat([torch.arange(n, 2 * n), torch.arange(n)]).to(u.device)
    return F.cross_entropy(logits, positives)
