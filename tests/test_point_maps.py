"""Articulated hands map link transforms to points by one fixed sparse product: forward and
backward agree with the plain sparse product it replaces."""

from __future__ import annotations

import pytest
import torch

from cmt_core import build_registry
from cmt_core.hands.articulated import ArticulatedHand, transform_columns
from cmt_core.sparse import SparseProduct, csr_pair
from cmt_core.testing import load_registered_hand, random_pose

ARTICULATED = [n for n in build_registry().hand_names() if isinstance(load_registered_hand(n), ArticulatedHand)]


@pytest.mark.parametrize("name", ARTICULATED)
def test_points_and_gradients_match_the_coo_product(name):
    hand = load_registered_hand(name)
    pose = random_pose(hand, 6, seed=5).requires_grad_(True)
    T = hand.link_transforms(pose)
    b = T.shape[0]
    columns = transform_columns(T)
    weights = torch.randn(hand._point_map.shape[0], 3 * b, generator=torch.Generator().manual_seed(0))
    ours = SparseProduct.apply(hand._point_csr, hand._point_csr_t, columns)
    (g_ours,) = torch.autograd.grad((ours * weights).sum(), pose, retain_graph=True)
    plain = torch.sparse.mm(hand._point_map, columns)
    (g_plain,) = torch.autograd.grad((plain * weights).sum(), pose)
    assert torch.allclose(ours, plain, atol=1e-6)
    assert torch.allclose(g_ours, g_plain, rtol=1e-4, atol=1e-4)
    # and the state's points are these rows
    state = hand.forward(pose.detach())
    p = hand.num_surface_points
    assert torch.allclose(state.surface_points, plain.detach()[:p].reshape(p, b, 3).transpose(0, 1), atol=1e-6)


def test_sparse_product_gradcheck():
    m = torch.sparse_coo_tensor(torch.tensor([[0, 0, 1, 2], [0, 3, 1, 2]]), torch.randn(4, dtype=torch.float64), (3, 4), check_invariants=True).coalesce()
    x = torch.randn(4, 5, dtype=torch.float64, requires_grad=True)
    csr, csr_t = csr_pair(m)
    assert torch.autograd.gradcheck(lambda x: SparseProduct.apply(csr, csr_t, x), (x,))
