"""InfoNCE / NT-Xent (paper, Graph Contrastive Learning: Loss)."""

from __future__ import annotations

import math

import pytest
import torch

from sglib.learn.losses import info_nce


def reference_nt_xent(z1, z2, tau):
    """SimCLR's NT-Xent written out anchor by anchor."""
    views = [v / v.norm() for v in list(z1) + list(z2)]
    n2 = len(views)
    total = 0.0
    for k in range(n2):
        positive = (k + n2 // 2) % n2
        numerator = math.exp(float(views[k] @ views[positive]) / tau)
        denominator = sum(math.exp(float(views[k] @ views[m]) / tau) for m in range(n2) if m != k)
        total += -math.log(numerator / denominator)
    return total / n2


@pytest.mark.parametrize("tau", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("n", [2, 7])
def test_matches_reference(n, tau):
    gen = torch.Generator().manual_seed(n)
    z1, z2 = (
        torch.randn(n, 32, generator=gen, dtype=torch.float64),
        torch.randn(n, 32, generator=gen, dtype=torch.float64),
    )
    assert float(info_nce(z1, z2, tau)) == pytest.approx(reference_nt_xent(z1, z2, tau), rel=1e-10)


def test_symmetric_in_the_views():
    z1, z2 = torch.randn(9, 16), torch.randn(9, 16)
    torch.testing.assert_close(info_nce(z1, z2), info_nce(z2, z1))


def test_closed_form_for_orthogonal_identical_views():
    """z1 = z2 = I: positive similarity 1, the 2N-2 negatives 0 (tau = 0.5)."""
    n = 4
    z = torch.eye(n, dtype=torch.float64)
    expected = math.log(math.exp(2.0) + 2 * n - 2) - 2.0
    assert float(info_nce(z, z, 0.5)) == pytest.approx(expected, rel=1e-12)


def test_scale_invariant_and_differentiable():
    z1 = torch.randn(5, 8, requires_grad=True)
    z2 = torch.randn(5, 8)
    loss = info_nce(z1, z2)
    torch.testing.assert_close(loss, info_nce(3 * z1, 0.5 * z2))
    loss.backward()
    assert torch.isfinite(z1.grad).all()


def test_aligned_views_score_lower_than_random():
    z = torch.randn(16, 8)
    assert info_nce(z, z + 0.01 * torch.randn_like(z)) < info_nce(z, torch.randn_like(z))


def test_rejects_mismatched_views():
    with pytest.raises(ValueError):
        info_nce(torch.randn(4, 8), torch.randn(5, 8))
