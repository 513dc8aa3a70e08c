"""Signed distance to the hands' collision primitives (box, sphere, cylinder, capsule)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from cmt_core.hands.primitives import KIND_CODES, local_signed_distance

F64 = torch.float64
#: (kind, dims) with dims as the primitives store them: box (x, y, z) sizes, sphere (r, -, -),
#: cylinder and capsule (radius, length along z, -), metres
CASES = [("box", (0.02, 0.03, 0.05)), ("sphere", (0.015, 0.0, 0.0)),
         ("cylinder", (0.01, 0.04, 0.0)), ("capsule", (0.008, 0.03, 0.0))]


def _mesh(kind: str, dims) -> trimesh.Trimesh:
    if kind == "box":
        return trimesh.creation.box(extents=dims)
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=5, radius=dims[0])
    return trimesh.creation.cylinder(radius=dims[0], height=dims[1], sections=256)


@pytest.mark.parametrize("kind,dims", CASES)
def test_matches_trimesh_signed_distance(kind, dims):
    """Against trimesh's exact distance to a fine tessellation (positive inside there), and
    for the capsule the distance to its axis segment, sampled every 1.5 µm, less the radius."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.04, 0.04, size=(400, 3))
    ours = local_signed_distance(torch.tensor([KIND_CODES[kind]]), torch.tensor([dims], dtype=F64),
                                 torch.as_tensor(pts)[None])[0].numpy()
    if kind == "capsule":  # trimesh's capsule mesh stops 0.24 mm short of its poles: brute force
        axis = np.linspace(-dims[1] / 2, dims[1] / 2, 20001)
        seg = np.stack([0 * axis, 0 * axis, axis], axis=-1)
        ref = np.linalg.norm(pts[:, None] - seg[None], axis=-1).min(-1) - dims[0]
    else:
        ref = -trimesh.proximity.signed_distance(_mesh(kind, dims), pts)
    assert np.abs(ours - ref).max() < 1e-4, f"{kind}: worst {np.abs(ours - ref).max() * 1000:.3f} mm"
    assert (np.sign(ours) == np.sign(ref))[np.abs(ref) > 1e-4].all()


@pytest.mark.parametrize("points", [64, 3])
def test_mixed_kinds_equal_each_primitive_alone(points):
    """Grouping primitives by kind (many points) or choosing per primitive (few points)
    gives every primitive the distance, and gradient, it has on its own."""
    g = torch.Generator().manual_seed(1)
    order = [0, 2, 1, 3, 0, 3, 2, 1, 1]  # kinds interleaved
    kinds = torch.tensor([KIND_CODES[CASES[i][0]] for i in order])
    dims = torch.tensor([CASES[i][1] for i in order], dtype=F64)
    p = (torch.randn(2, len(order), points, 3, generator=g, dtype=F64) * 0.03).requires_grad_(True)
    together = local_signed_distance(kinds, dims, p)
    assert together.shape == (2, len(order), points)
    (grad,) = torch.autograd.grad(together.sum(), p)
    for m in range(len(order)):
        q = p[:, m : m + 1].detach().requires_grad_(True)
        alone = local_signed_distance(kinds[m : m + 1], dims[m : m + 1], q)
        (grad_alone,) = torch.autograd.grad(alone.sum(), q)
        assert torch.allclose(together[:, m : m + 1], alone, atol=1e-12)
        assert torch.allclose(grad[:, m : m + 1], grad_alone, atol=1e-12)
