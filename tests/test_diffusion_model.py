"""The transfer model: backbone geometry, adaptation, every stage and ablation switch."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from cmt_core.diffusion import pointnet2
from cmt_core.diffusion.adaptation import CrossAttentionAdapter
from cmt_core.diffusion.config import AblationConfig, BackboneConfig, ModelConfig, PriorConfig
from cmt_core.diffusion.data import collate_map_pairs
from cmt_core.diffusion.model import CascadedTransferModel, TransferStage, stage_specs
from cmt_core.diffusion.pointnet2 import (
    FeaturePropagation,
    SetAbstraction,
    build_geometries,
    build_geometry,
    farthest_point_sample,
)
from cmt_core.diffusion.synthetic import synthetic_map_pair
from cmt_core.sparse import SparseProduct
from cmt_core.diffusion.text import HashingTextEncoder
from cmt_core.maps import ObjectMaps
from cmt_core.parts import NUM_PARTS


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny tensors: one intra-op thread avoids oversubscribing the 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


TINY = ModelConfig.tiny()
ENCODER = HashingTextEncoder(TINY.text.dim)


def tiny_model(seed: int = 0, **ablation) -> CascadedTransferModel:
    torch.manual_seed(seed)
    cfg = dataclasses.replace(TINY, ablation=AblationConfig(**ablation)) if ablation else TINY
    return CascadedTransferModel(cfg, text_encoder=ENCODER)


def as_if_trained(model: CascadedTransferModel) -> CascadedTransferModel:
    """The residual output layers start at zero, so an untrained model samples the template
    copy whatever the text or seed; give them weights, as training does."""
    for stage in model.stages.values():
        torch.nn.init.normal_(stage.target_head.weight, std=0.1)
    return model


@pytest.fixture(scope="module")
def batch():
    return collate_map_pairs([synthetic_map_pair(i, TINY.num_points) for i in range(2)])


def sample(model, batch, **kw):
    kw.setdefault("texts", batch["task_text"])
    kw.setdefault("steps", 3)
    return model.sample(batch["template_points"], ObjectMaps.from_batch(batch, "template"), batch["target_points"], **kw)


# ---------------------------------------------------------------- backbone geometry
def _fps_reference(x: torch.Tensor, num: int) -> torch.Tensor:
    out = []
    for cloud in x:
        chosen = [0]
        d = (cloud - cloud[0]).square().sum(-1)
        for _ in range(num - 1):
            nxt = int(d.argmax())
            chosen.append(nxt)
            d = torch.minimum(d, (cloud - cloud[nxt]).square().sum(-1))
        out.append(chosen)
    return torch.tensor(out)


def test_fps_matches_reference_on_both_paths():
    x = torch.randn(3, 200, 3, generator=torch.Generator().manual_seed(0))
    ref = _fps_reference(x, 40)
    assert torch.equal(farthest_point_sample(x, 40), ref)
    assert torch.equal(pointnet2._fps_torch(x, 40), ref)


def test_fps_prefix_property_used_for_deeper_levels():
    x = torch.randn(2, 256, 3, generator=torch.Generator().manual_seed(1))
    level1 = farthest_point_sample(x, 64)
    centres = torch.gather(x, 1, level1[..., None].expand(-1, -1, 3))
    assert torch.equal(farthest_point_sample(centres, 16), torch.arange(16).expand(2, 16))


def test_geometry_groups_and_interpolation():
    cfg = TINY.backbone
    x = torch.randn(2, 128, 3, generator=torch.Generator().manual_seed(2)) * 0.05
    geom = build_geometry(x, cfg)
    prev = x
    for lv, radius, s in zip(geom.levels, cfg.radii, cfg.npoints):
        assert lv.xyz.shape == (2, s, 3)
        # every neighbour is within the radius, or is the centre's nearest point
        dist = lv.group_offset.norm(dim=-1) * radius
        assert bool(((dist <= radius + 1e-6) | (dist == dist[..., :1])).all())
        dense = lv.interpolation.to_dense()
        assert dense.shape == (2 * prev.shape[1], 2 * s)
        assert torch.allclose(dense.sum(1), torch.ones(dense.shape[0]), atol=1e-5)
        assert torch.allclose(lv.interpolation_t.to_dense(), dense.t())
        prev = lv.xyz


def test_joint_geometry_equals_separate():
    cfg = TINY.backbone
    g = torch.Generator().manual_seed(3)
    a, b = torch.randn(2, 128, 3, generator=g) * 0.05, torch.randn(3, 128, 3, generator=g) * 0.05
    for joint, alone in zip(build_geometries(cfg, a, b), (build_geometry(a, cfg), build_geometry(b, cfg))):
        for lj, la in zip(joint.levels, alone.levels):
            assert torch.equal(lj.group_index, la.group_index)
            assert torch.allclose(lj.interpolation.to_dense(), la.interpolation.to_dense())


def test_geometry_refuses_too_few_points():
    with pytest.raises(ValueError, match="at least 32 points"):
        build_geometry(torch.zeros(1, 16, 3), TINY.backbone)


def test_set_abstraction_equals_naive_pointnet2():
    """The split first layer equals an MLP on concatenated [feature, offset] per neighbour."""
    torch.manual_seed(0)
    x = torch.randn(2, 128, 3) * 0.05
    geom = build_geometry(x, TINY.backbone)
    lv = geom.levels[0]
    feats = torch.randn(2, 128, 5)
    sa = SetAbstraction(5, (8, 6))
    b, s, k, _ = lv.group_offset.shape
    grouped = feats.reshape(-1, 5)[lv.group_index].view(b, s, k, 5)
    w = torch.cat([sa.feature_in.weight, sa.offset_in.weight], dim=1)
    act = lambda x: torch.nn.functional.leaky_relu(x, pointnet2.NEGATIVE_SLOPE)  # noqa: E731
    h = act(torch.cat([grouped, lv.group_offset], -1) @ w.t() + sa.feature_in.bias)
    h = act(sa.layers[0](h))
    assert torch.allclose(sa(feats, lv), h.amax(2), atol=1e-5)


def test_feature_propagation_equals_naive_interpolation():
    torch.manual_seed(0)
    x = torch.randn(2, 128, 3) * 0.05
    lv = build_geometry(x, TINY.backbone).levels[0]
    coarse, skip, cond = torch.randn(2, 32, 6), torch.randn(2, 128, 4), torch.randn(2, 5)
    fp = FeaturePropagation(6, 4, (7,), cond_dim=5)
    interp = (lv.interpolation.to_dense() @ coarse.reshape(-1, 6)).view(2, 128, 6)
    w = torch.cat([fp.coarse_in.weight, fp.skip_in.weight], 1)
    h = torch.cat([interp, skip], -1) @ w.t() + fp.coarse_in.bias
    scale, shift = fp.film(cond)[:, None].chunk(2, -1)
    expected = torch.nn.functional.leaky_relu(h * (1 + scale) + shift, pointnet2.NEGATIVE_SLOPE)
    assert torch.allclose(fp(coarse, skip, lv, cond), expected, atol=1e-5)


def test_interpolation_backward_equals_dense_autograd():
    x = torch.randn(2, 128, 3) * 0.05
    lv = build_geometry(x, TINY.backbone).levels[0]
    feats = torch.randn(64, 5, requires_grad=True)
    grad_out = torch.randn(256, 5)
    SparseProduct.apply(lv.interpolation, lv.interpolation_t, feats).backward(grad_out)
    dense = feats.detach().clone().requires_grad_()
    (lv.interpolation.to_dense() @ dense).backward(grad_out)
    assert torch.allclose(feats.grad, dense.grad, atol=1e-5)


# ---------------------------------------------------------------------- adaptation
def test_attention_matches_hand_written_reference():
    torch.manual_seed(0)
    d, heads, dh = 12, 3, 4
    module = CrossAttentionAdapter(d, heads, dh, mlp_hidden=10)
    q_in, kv_in = torch.randn(2, 5, d), torch.randn(2, 7, d)
    out = module(q_in, kv_in)
    expected = torch.empty(2, 5, d)
    for b in range(2):
        per_head = []
        for h in range(heads):
            rows = slice(h * dh, (h + 1) * dh)
            q = q_in[b] @ module.to_q.weight[rows].t()
            k = kv_in[b] @ module.to_k.weight[rows].t()
            v = kv_in[b] @ module.to_v.weight[rows].t()
            scores = q @ k.t() / math.sqrt(dh)
            weights = scores.exp() / scores.exp().sum(-1, keepdim=True)
            per_head.append(weights @ v)
        attended = torch.cat(per_head, -1) @ module.to_out.weight.t() + module.to_out.bias
        hidden = attended @ module.mlp[0].weight.t() + module.mlp[0].bias
        hidden = hidden * torch.sigmoid(hidden)  # Swish
        expected[b] = hidden @ module.mlp[2].weight.t() + module.mlp[2].bias + q_in[b]
    assert torch.allclose(out, expected, atol=1e-5)


def test_attention_is_permutation_invariant_in_the_context():
    torch.manual_seed(1)
    module = CrossAttentionAdapter(8, 2, 4, 8)
    q, kv = torch.randn(1, 3, 8), torch.randn(1, 6, 8)
    assert torch.allclose(module(q, kv), module(q, kv[:, torch.randperm(6)]), atol=1e-6)


# ----------------------------------------------------------- stages and ablations
SWITCHES = {
    "paper": {},
    "no_A_a": {"adapt_target": "none"},
    "pooled_A_a": {"adapt_target": "pooled"},
    "no_A_e": {"adapt_template": "none"},
    "cascaded_I": {"cascade": "independent"},
    "cascaded_II": {"cascade": "unified"},
    "no_text": {"use_text": False},
}


def test_stage_conditions_follow_the_paper():
    cascaded = {s.name: s for s in stage_specs("cascaded")}
    assert cascaded["contact"].target_maps == ()
    assert cascaded["part"].template_maps == ("contact", "part") and cascaded["part"].target_maps == ("contact",)
    assert cascaded["direction"].target_maps == ("contact", "part")
    assert cascaded["part"].map_channels == NUM_PARTS
    assert all(s.target_maps == () for s in stage_specs("independent"))
    (unified,) = stage_specs("unified")
    assert unified.map_channels == 1 + NUM_PARTS + 3


@pytest.mark.parametrize("switch", list(SWITCHES), ids=list(SWITCHES))
def test_every_switch_trains_and_samples(switch, batch):
    model = tiny_model(**SWITCHES[switch])
    terms = model.loss(batch)
    stages = ["unified"] if switch == "cascaded_II" else ["contact", "part", "direction"]
    expected = {f"{m}_recon" for m in ("contact", "part", "direction")} | {f"{s}_diff" for s in stages} | {"total"}
    assert set(terms) == expected
    assert all(v.dim() == 0 and math.isfinite(float(v.detach())) for v in terms.values())
    terms["total"].backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    assert not missing, f"parameters without gradient: {missing[:5]}"
    out = sample(model, batch)
    b, n = batch["target_points"].shape[:2]
    assert out["contact"].shape == (b, n) and out["contact"].dtype == torch.float32
    assert float(out["contact"].min()) >= 0 and float(out["contact"].max()) <= 1
    assert out["part"].shape == (b, n) and out["part"].dtype == torch.int64
    assert out.part_probs.shape == (b, n, NUM_PARTS)
    assert torch.allclose(out.part_probs.sum(-1), torch.ones(b, n), atol=1e-5)
    assert torch.equal(out["part"], out.part_probs.argmax(-1))
    assert out["direction"].shape == (b, n, 3)
    assert torch.allclose(out["direction"].norm(dim=-1), torch.ones(b, n), atol=1e-4)


#: The design switches beyond the paper (ModelConfig.prior, ModelConfig.prediction).
DESIGNS = {
    "prior_x0": {},
    "prior_x0_residual": {"prior": PriorConfig(residual=True)},
    "prior_eps": {"prediction": "epsilon"},
    "no_prior_x0": {"prior": PriorConfig(enabled=False)},
    "paper_design": {"prior": PriorConfig(enabled=False), "prediction": "epsilon"},
}


@pytest.mark.parametrize("design", list(DESIGNS), ids=list(DESIGNS))
def test_every_design_switch_trains_and_samples(design, batch):
    torch.manual_seed(0)
    model = CascadedTransferModel(dataclasses.replace(TINY, **DESIGNS[design]), text_encoder=ENCODER)
    terms = model.loss(batch)
    assert all(math.isfinite(float(v.detach())) for v in terms.values())
    terms["total"].backward()
    assert not [n for n, p in model.named_parameters() if p.grad is None]
    out = sample(model, batch)
    b, n = batch["target_points"].shape[:2]
    assert out["contact"].shape == (b, n) and 0 <= float(out["contact"].min()) <= float(out["contact"].max()) <= 1
    assert torch.allclose(out["direction"].norm(dim=-1), torch.ones(b, n), atol=1e-4)
    assert (model.stages["contact"].prior_channels > 0) == model.config.prior.enabled


def test_x0_prediction_is_the_clean_map_target(batch):
    """With prediction = "sample" the diffusion term is the MSE to x_0, with "epsilon" to the
    noise: the same weights and noise draw give the two losses the paper's relation."""
    torch.manual_seed(0)
    model = CascadedTransferModel(TINY, text_encoder=ENCODER)
    eps_model = CascadedTransferModel(dataclasses.replace(TINY, prediction="epsilon"), text_encoder=ENCODER)
    eps_model.load_state_dict(model.state_dict())
    gen = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    a, b = model(batch, generator=gen()), eps_model(batch, generator=gen())
    assert torch.allclose(a["contact_recon"], b["contact_recon"])  # same template branch
    assert not torch.allclose(a["contact_diff"], b["contact_diff"])  # different regression target


def test_contact_weighted_loss_counts_contact_points_more(batch):
    from cmt_core.diffusion.model import weighted_mse

    g = torch.Generator().manual_seed(0)
    out, target = torch.randn(2, 10, 3, generator=g), torch.randn(2, 10, 3, generator=g)
    assert torch.allclose(weighted_mse(out, target, torch.ones(2, 10)), torch.nn.functional.mse_loss(out, target))
    w = torch.ones(2, 10)
    w[:, 0] = 5.0
    err = (out - target).square().mean(-1)
    assert torch.allclose(weighted_mse(out, target, w), (err * w).sum() / w.sum())
    # the model's diffusion terms change with the weight; the template terms do not
    torch.manual_seed(0)
    plain = CascadedTransferModel(dataclasses.replace(TINY, contact_weight=0.0), text_encoder=ENCODER)
    heavy = CascadedTransferModel(dataclasses.replace(TINY, contact_weight=10.0), text_encoder=ENCODER)
    heavy.load_state_dict(plain.state_dict())
    gen = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    a, b = plain(batch, generator=gen()), heavy(batch, generator=gen())
    assert torch.allclose(a["part_recon"], b["part_recon"]) and not torch.allclose(a["contact_diff"], b["contact_diff"])
    with pytest.raises(ValueError, match="contact_weight"):
        dataclasses.replace(TINY, contact_weight=-1.0)


def test_untrained_residual_model_samples_the_template_copy(batch):
    """With prior.residual the untrained model's x_0 is the carried template maps, so its
    samples are the nearest-template copy: the contact map, the part argmax and the
    direction of the copy, at every target point."""
    from cmt_core.diffusion.prior import carry_maps

    torch.manual_seed(0)
    model = CascadedTransferModel(dataclasses.replace(TINY, prior=PriorConfig(residual=True)), text_encoder=ENCODER).eval()
    assert model.config.residual_prior
    out = sample(model, batch, steps=5)
    idx, w, _ = model._correspondence(batch["template_points"], batch["target_points"])
    copy = carry_maps({m: batch[f"template_{m}"] for m in ("contact", "part", "direction")}, idx, w)
    assert torch.allclose(out["contact"], copy["contact"][..., 0], atol=1e-4)
    assert torch.equal(out["part"], copy["part"].argmax(-1))
    assert torch.allclose(out["direction"], copy["direction"], atol=1e-4)
    # the paper's design has no such start: its untrained samples are not the copy
    torch.manual_seed(0)
    paper = CascadedTransferModel(dataclasses.replace(TINY, prior=PriorConfig(enabled=False), prediction="epsilon"),
                                  text_encoder=ENCODER).eval()
    assert not torch.allclose(sample(paper, batch, steps=5)["contact"], copy["contact"][..., 0], atol=1e-2)


def test_the_prior_reaches_every_target_point(batch):
    """Changing the template's contact at one spot changes the prior channels of the target
    points that lie there, and so the model's output there, without any training."""
    torch.manual_seed(0)
    model = CascadedTransferModel(TINY, text_encoder=ENCODER)
    stage = model.stages["contact"]
    tp, ap = batch["template_points"], batch["target_points"]
    base = {m: batch[f"template_{m}"] for m in ("contact", "part", "direction")}
    corr = model._correspondence(tp, ap)
    changed = dict(base, contact=torch.zeros_like(base["contact"]))
    p0, p1 = stage.prior(base, corr), stage.prior(changed, corr)
    assert p0.shape == (*ap.shape[:2], stage.prior_channels)
    moved = (p0 - p1).abs().amax(-1) > 1e-6
    assert bool(moved.any()) and bool((p1[..., 0] == 0).all())


def test_ablations_change_the_architecture():
    def names(**kw):
        return {n.split(".")[2] for n, _ in tiny_model(**kw).named_parameters()}

    assert "adapt_target" in names() and "adapt_target" not in names(adapt_target="none")
    assert "adapt_template" not in names(adapt_template="none")
    assert "text_proj" not in names(use_text=False)
    assert set(tiny_model(cascade="unified").stages) == {"unified"}


def test_loss_is_recon_plus_lambda_diff(batch):
    model = tiny_model()
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    terms = model(batch, generator=gen())
    parts = sum(v for k, v in terms.items() if k != "total")
    assert torch.allclose(terms["total"], parts, atol=1e-5)
    heavy = CascadedTransferModel(dataclasses.replace(TINY, diff_weight=3.0), text_encoder=ENCODER)
    heavy.load_state_dict(model.state_dict())
    t3 = heavy(batch, generator=gen())
    diff = sum(v for k, v in t3.items() if k.endswith("_diff"))
    recon = sum(v for k, v in t3.items() if k.endswith("_recon"))
    assert torch.allclose(t3["total"], recon + 3.0 * diff, atol=1e-5)


def test_ddpm_sampler_through_the_model(batch):
    out = sample(tiny_model(), batch, sampler="ddpm", steps=4, generator=torch.Generator().manual_seed(0))
    assert out["contact"].shape == batch["target_contact"].shape


def test_sampling_is_deterministic_by_seed(batch):
    model = as_if_trained(tiny_model())
    a = sample(model, batch, generator=torch.Generator().manual_seed(7))
    b = sample(model, batch, generator=torch.Generator().manual_seed(7))
    c = sample(model, batch, generator=torch.Generator().manual_seed(8))
    for key in ("contact", "part", "direction"):
        assert torch.equal(a[key], b[key])
    assert torch.equal(a.part_probs, b.part_probs)
    assert not torch.allclose(a["contact"], c["contact"])


def test_model_init_is_deterministic_by_seed():
    a, b = tiny_model(seed=3).state_dict(), tiny_model(seed=3).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["stages.contact.time_embed.mlp.0.weight"], tiny_model(seed=4).state_dict()["stages.contact.time_embed.mlp.0.weight"])


def test_text_changes_the_output(batch):
    model = as_if_trained(tiny_model())
    n = len(batch["task_text"])
    a = sample(model, batch, texts=["grasp it from the top"] * n, generator=torch.Generator().manual_seed(0))
    b = sample(model, batch, texts=["lift it from below"] * n, generator=torch.Generator().manual_seed(0))
    assert not torch.allclose(a["contact"], b["contact"])
    same = sample(model, batch, texts=["grasp it from the top"] * n, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a["contact"], same["contact"])


def test_without_text_the_text_is_ignored(batch):
    model = tiny_model(use_text=False)
    n = len(batch["task_text"])
    a = sample(model, batch, texts=["grasp it from the top"] * n, generator=torch.Generator().manual_seed(0))
    b = sample(model, batch, texts=None, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a["contact"], b["contact"])


def test_text_embedding_or_texts_give_the_same_result(batch):
    model = tiny_model()
    emb = ENCODER.encode(batch["task_text"])
    a = sample(model, batch, generator=torch.Generator().manual_seed(0))
    b = sample(model, batch, texts=None, text_embedding=emb, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a["direction"], b["direction"])
    with pytest.raises(ValueError, match="task text"):
        sample(model, batch, texts=None)


def test_one_template_for_many_targets(batch):
    model = tiny_model()
    out = model.sample(batch["template_points"][:1], ObjectMaps.from_batch(batch, "template")[:1],
                       batch["target_points"], texts=batch["task_text"][:1], steps=2)
    assert out["contact"].shape == batch["target_contact"].shape
    # the older form, the three template maps as tensors, reads the same and samples the same
    older = model.sample(
        batch["template_points"][:1], batch["template_contact"][:1], batch["template_part"][:1],
        batch["template_direction"][:1], batch["target_points"], texts=batch["task_text"][:1], steps=2,
    )
    assert isinstance(older, ObjectMaps) and older.contact.shape == out.contact.shape
    again = model.sample(batch["template_points"][:1], ObjectMaps.from_batch(batch, "template")[:1],
                         batch["target_points"], texts=batch["task_text"][:1], steps=2,
                         generator=torch.Generator().manual_seed(3))
    older = model.sample(
        batch["template_points"][:1], batch["template_contact"][:1], batch["template_part"][:1],
        batch["template_direction"][:1], batch["target_points"], texts=batch["task_text"][:1], steps=2,
        generator=torch.Generator().manual_seed(3),
    )
    for key in ("contact", "part", "direction"):
        assert torch.equal(older[key], again[key])


def test_allowed_parts_restrict_the_part_map(batch):
    allowed = torch.zeros(NUM_PARTS, dtype=torch.bool)
    allowed[[0, 3, 15]] = True
    out = sample(tiny_model(), batch, allowed_parts=allowed)
    assert set(out["part"].unique().tolist()) <= {0, 3, 15}
    assert float(out.part_probs[..., ~allowed].max()) == 0.0


def test_stop_after_contact_samples_only_the_contact(batch):
    out = sample(tiny_model(), batch, stop_after="contact")
    assert out.names == ("contact",) and out.part_probs is None


def test_geometry_and_template_work_are_done_once_per_call(batch, monkeypatch):
    """FPS runs once per call and f_enc once per stage, whatever the number of steps."""
    calls = {"fps": 0, "template": 0, "denoise": 0}
    fps, enc, den = pointnet2.farthest_point_sample, TransferStage.encode_template, TransferStage.denoise

    def count(name, fn):
        def wrapped(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return wrapped

    monkeypatch.setattr(pointnet2, "farthest_point_sample", count("fps", fps))
    monkeypatch.setattr(TransferStage, "encode_template", count("template", enc))
    monkeypatch.setattr(TransferStage, "denoise", count("denoise", den))
    sample(tiny_model(), batch, steps=5)
    assert calls == {"fps": 1, "template": 3, "denoise": 15}


def test_paper_config_has_the_papers_sizes():
    cfg = ModelConfig.paper()
    assert cfg.num_points == 2048 and len(cfg.backbone.npoints) == 4 and len(cfg.backbone.fp_widths) == 4
    assert cfg.backbone.feature_dim == 512 and cfg.cond_dim == 512 and cfg.time_embed_dim == 128
    assert (cfg.adaptation.heads, cfg.adaptation.head_dim) == (4, 64)
    assert cfg.text.dim == 768 and cfg.scheduler.num_train_timesteps == 1000


def test_config_round_trips_and_rejects_unknown_keys():
    cfg = ModelConfig.paper()
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    assert ModelConfig.from_dict({"preset": "tiny"}) == ModelConfig.tiny()
    assert ModelConfig.from_dict({"preset": "tiny", "ablation": {"cascade": "unified"}}).ablation.cascade == "unified"
    with pytest.raises(ValueError, match="unknown keys"):
        ModelConfig.from_dict({"backbone": {"widths": [1]}})
    with pytest.raises(ValueError, match="not one of"):
        ModelConfig.from_dict({"ablation": {"cascade": "sideways"}})
    with pytest.raises(ValueError, match="one per level"):
        BackboneConfig(npoints=(8, 4), radii=(0.1,))
