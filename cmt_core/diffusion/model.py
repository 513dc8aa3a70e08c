"""Cascaded conditional diffusion for contact, part and direction map transfer.

Paper Sec. 3.1 (dual-branch conditional diffusion), Sec. 3.2 and A.1 (the cascade).
Shape letters: B batch, n template points, N target points, J = 16 parts, C the channels of
a stage's map, S_L bottleneck tokens, d their width, T diffusion timesteps.

One **stage** (:class:`TransferStage`) transfers one map (or, for the "unified" ablation,
the 20 concatenated channels):

* template branch: ``h_e = f_enc(x_e, template maps)``, the PointNet++ encoder's bottleneck
  (B, S_L, d); ``A_e(h_e, h_a^t)`` then ``f_dec`` reconstruct the template's own map, which
  gives the reconstruction loss (contact: MSE, Eq. 2; part: NLL over J, Sec. 3.2;
  direction: negative cosine, Sec. 3.2);
* target branch (the denoiser eps_theta, Sec. 3.1):
  ``h_a^t = g_enc(x_a, earlier predicted maps, z_t)``; ``A_a(h_a^t, h_e)`` (Eq. 4); the
  condition vector ``Swish(time_mlp(t) + text_mlp(f_l(l)))`` is added at the bottleneck
  and FiLM-modulates every decoder layer; ``g_dec`` predicts the noise eps (Eq. 3).

The cascade (A.1): stage ``contact`` sees the template contact; stage ``part`` the template
contact + part and the target's predicted contact; stage ``direction`` the template's three
maps and the target's predicted contact + part. Training uses the target's true earlier maps
(teacher forcing); sampling uses the maps the earlier stages just produced. The loss of a
stage is L_recon + lambda L_diff (lambda = ``config.diff_weight``, paper 1); the model's loss
is the sum over stages.

Sampling never needs the template reconstruction: ``A_e`` depends on ``h_a^t`` only to train
the template branch, so :meth:`CascadedTransferModel.sample` runs ``f_enc`` once per stage per
call and the target branch once per denoising step. The point geometry (FPS, neighbour
indices) of each cloud is computed once per call and shared by all stages and steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..maps.kinds import map_kind, modelled_names
from ..maps.object_maps import ObjectMaps
from .adaptation import CrossAttentionAdapter, PooledAdapter
from .config import ModelConfig
from .ddpm import DDPMScheduler
from .embeddings import TimestepEmbedding
from .pointnet2 import PointGeometry, PointNet2UNet, build_geometries, build_geometry
from .prior import carry_maps, correspondence, prior_width
from .samplers import SamplerName, make_sampler
from .text import TextEncoderLike, build_text_encoder

#: a stage is named after the map it diffuses, or "unified" (all maps at once)
StageName = str


@dataclass(frozen=True)
class StageSpec:
    """Which maps a stage reads and writes."""

    name: StageName
    template_maps: tuple[str, ...]  #: template maps given to f_enc (ground truth)
    target_maps: tuple[str, ...]  #: target maps given to g_enc (earlier predictions)
    output_maps: tuple[str, ...]  #: maps this stage diffuses (and reconstructs)

    @property
    def map_channels(self) -> int:
        return sum(map_kind(m).channels for m in self.output_maps)

    @property
    def template_channels(self) -> int:
        return sum(map_kind(m).channels for m in self.template_maps)

    @property
    def target_channels(self) -> int:
        return sum(map_kind(m).channels for m in self.target_maps)


def stage_specs(cascade: str, maps: Sequence[str] | None = None) -> tuple[StageSpec, ...]:
    """The stages of each ``ablation.cascade`` mode, in the order they run, over ``maps``
    (default: the modelled kinds of :mod:`cmt_core.maps.kinds`, in cascade order).

    "cascaded": stage k diffuses map k from the template's maps up to k and the target's
    maps before k; "independent": stage k sees the template's map k only; "unified": one
    stage diffuses every map at once.
    """
    names = tuple(modelled_names() if maps is None else maps)
    if cascade == "cascaded":
        return tuple(StageSpec(m, names[: k + 1], names[:k], (m,)) for k, m in enumerate(names))
    if cascade == "independent":
        return tuple(StageSpec(m, (m,), (), (m,)) for m in names)
    if cascade == "unified":
        return (StageSpec("unified", names, (), names),)
    raise ValueError(f"unknown cascade mode {cascade!r}")


class TransferStage(nn.Module):
    """Template branch (f_enc, A_e, f_dec) and target branch (g_enc, A_a, g_dec) of one map."""

    def __init__(self, config: ModelConfig, spec: StageSpec):
        super().__init__()
        self.spec = spec
        bb = config.backbone
        d = bb.feature_dim
        ab = config.ablation
        ad = config.adaptation
        self.coord_scale = bb.coord_scale
        c = spec.map_channels
        # template branch: input = xyz + template maps; level-0 skip = xyz only, so the
        # reconstruction has to pass through h_e (and A_e) instead of copying its input.
        self.template_net = PointNet2UNet(bb, 3 + spec.template_channels, 3)
        self.template_head = nn.Linear(self.template_net.out_channels, c)
        self.adapt_template = (
            CrossAttentionAdapter(d, ad.heads, ad.head_dim, ad.mlp_hidden) if ab.adapt_template == "attention" else None
        )
        # target branch: input = xyz + earlier predicted maps [+ correspondence prior] + z_t
        self.prior_channels = prior_width(spec.template_maps) if config.prior.enabled else 0
        target_in = 3 + spec.target_channels + self.prior_channels + c
        self.target_net = PointNet2UNet(bb, target_in, target_in, cond_dim=config.cond_dim)
        self.target_head = nn.Linear(self.target_net.out_channels, c)
        self.residual = config.residual_prior
        if self.residual:  # x_0 = carried template maps + a correction that starts at zero
            nn.init.zeros_(self.target_head.weight)
            nn.init.zeros_(self.target_head.bias)
        if ab.adapt_target == "attention":
            self.adapt_target: nn.Module | None = CrossAttentionAdapter(d, ad.heads, ad.head_dim, ad.mlp_hidden)
        elif ab.adapt_target == "pooled":
            self.adapt_target = PooledAdapter(d, ad.mlp_hidden)
        else:
            self.adapt_target = None
        self.time_embed = TimestepEmbedding(config.time_embed_dim, config.cond_dim)
        self.text_proj = (
            nn.Sequential(nn.Linear(config.text.dim, config.cond_dim), nn.SiLU(), nn.Linear(config.cond_dim, config.cond_dim))
            if ab.use_text
            else None
        )
        self.bottleneck_cond = nn.Linear(config.cond_dim, d)

    # ------------------------------------------------------------ template branch
    def template_inputs(self, points: Tensor, maps: Mapping[str, Tensor]) -> Tensor:
        """(B, n, 3 + C_template): scaled xyz and the template's maps."""
        parts = [points / self.coord_scale] + [map_kind(m).as_input(maps[m]) for m in self.spec.template_maps]
        return torch.cat(parts, dim=-1)

    def encode_template(self, geometry: PointGeometry, inputs: Tensor) -> list[Tensor]:
        """f_enc: per-level features; the last, (B, S_L, d), is h_e."""
        return self.template_net.encode(geometry, inputs)

    def reconstruct(self, geometry: PointGeometry, encoded: list[Tensor], h_a: Tensor) -> Tensor:
        """f_dec(A_e(h_e, h_a^t)): (B, n, C) raw outputs (logits for part, see losses)."""
        h_e = encoded[-1]
        h = self.adapt_template(h_e, h_a) if self.adapt_template is not None else h_e
        skip0 = geometry.points / self.coord_scale
        return self.template_head(self.template_net.decode(geometry, encoded, h, skip0))

    # -------------------------------------------------------------- target branch
    def text_condition(self, text: Tensor | None) -> Tensor | None:
        """f_l(l) projected to the condition width: (B, D_text) -> (B, cond_dim), or None."""
        if self.text_proj is None:
            return None
        if text is None:
            raise ValueError("this model uses the task text: pass texts or a text embedding")
        return self.text_proj(text)

    def condition(self, t: Tensor, text_cond: Tensor | None) -> Tensor:
        """Swish(time_mlp(t) + text_cond): (B, cond_dim) from timesteps t (B,)."""
        cond = self.time_embed(t)
        if text_cond is not None:
            cond = cond + text_cond
        return F.silu(cond)

    def target_conditions(self, points: Tensor, maps: Mapping[str, Tensor], prior: Tensor | None = None) -> Tensor:
        """(B, N, 3 + C_earlier [+ C_prior]): scaled xyz, the earlier (predicted) maps and,
        with ``config.prior``, the stage's correspondence prior (see :meth:`prior`).

        Constant over the denoising steps of a stage, so sampling builds it once.
        """
        parts = [points / self.coord_scale] + [map_kind(m).as_input(maps[m]) for m in self.spec.target_maps]
        if self.prior_channels:
            if prior is None or prior.shape[-1] != self.prior_channels:
                raise ValueError(f"stage {self.spec.name!r} needs its {self.prior_channels}-channel correspondence prior")
            parts.append(prior)
        return torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]

    def prior(self, template: Mapping[str, Tensor], corr: tuple[Tensor, Tensor, Tensor] | None) -> Tensor | None:
        """(B, N, C_prior): the stage's template maps carried by ``corr`` (from
        :func:`~cmt_core.diffusion.prior.correspondence`) plus the distance channel."""
        if not self.prior_channels or corr is None:
            return None
        idx, weights, nearest = corr
        carried = carry_maps({m: template[m] for m in self.spec.template_maps}, idx, weights)
        return torch.cat([carried[m] for m in self.spec.template_maps] + [nearest[..., None]], dim=-1)

    def residual_base(self, template: Mapping[str, Tensor], corr: tuple[Tensor, Tensor, Tensor] | None) -> Tensor | None:
        """(B, N, C): the stage's output maps carried from the template, as diffusion
        variables (as :attr:`MapKind.encode` gives them), which the output corrects with
        ``config.prior.residual``; None without it."""
        if not self.residual or corr is None:
            return None
        idx, weights, _ = corr
        carried = carry_maps({m: template[m] for m in self.spec.output_maps}, idx, weights)
        return torch.cat([map_kind(m).carried_as_x0(carried[m]) for m in self.spec.output_maps], dim=-1)

    def target_inputs(self, conditions: Tensor, z_t: Tensor) -> Tensor:
        """(B, N, 3 + C_earlier + C): the conditions and the noisy map z_t."""
        return torch.cat([conditions, z_t], dim=-1)

    def denoise(self, geometry: PointGeometry, inputs: Tensor, h_e: Tensor, cond: Tensor) -> tuple[Tensor, Tensor]:
        """The target branch: (B, N, C) predicted noise eps (``prediction = "epsilon"``) or
        clean map x_0 (``"sample"``), and h_a^t (B, S_L, d)."""
        encoded = self.target_net.encode(geometry, inputs)
        h_a = encoded[-1]
        h = self.adapt_target(h_a, h_e) if self.adapt_target is not None else h_a
        h = h + self.bottleneck_cond(cond)[:, None, :]
        out = self.target_net.decode(geometry, encoded, h, inputs, cond)
        return self.target_head(out), h_a


def weighted_mse(output: Tensor, target: Tensor, weights: Tensor) -> Tensor:
    """Squared error of (B, N, C) ``output`` against ``target``, averaged over channels, then
    over points with ``weights`` (B, N): all-ones weights give ``F.mse_loss``."""
    err = (output - target).square().mean(-1)
    return (err * weights).sum() / weights.sum()


class CascadedTransferModel(nn.Module):
    """Contact -> part -> direction map transfer from a template to a target (Sec. 3).

    ``CascadedTransferModel(config, text_encoder=None)``. The text encoder is not part of the
    weights; when none is given and texts are passed, the one ``config.text`` names is built
    on first use (offline). ``forward(batch)`` (alias ``loss``) returns the loss terms;
    :meth:`sample` generates target maps.
    """

    def __init__(self, config: ModelConfig | None = None, text_encoder: TextEncoderLike | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        self.specs = stage_specs(self.config.ablation.cascade)
        #: the maps the stages read and write, in cascade order (fixed when the model is built)
        self.map_names: tuple[str, ...] = tuple(dict.fromkeys(m for s in self.specs for m in s.template_maps))
        self.stages = nn.ModuleDict({spec.name: TransferStage(self.config, spec) for spec in self.specs})
        self.noise = DDPMScheduler(self.config.scheduler)
        self._text_encoder = None
        if text_encoder is not None:
            self.text_encoder = text_encoder

    # ------------------------------------------------------------------ text
    @property
    def text_encoder(self) -> TextEncoderLike:
        if self._text_encoder is None:
            self._text_encoder = build_text_encoder(self.config.text)
        return self._text_encoder

    @text_encoder.setter
    def text_encoder(self, encoder: TextEncoderLike) -> None:
        if encoder.dim != self.config.text.dim:
            raise ValueError(
                f"text encoder gives {encoder.dim}-d embeddings, the model expects "
                f"{self.config.text.dim} (config.text.dim)"
            )
        self._text_encoder = encoder

    def encode_text(self, texts: Sequence[str]) -> Tensor:
        """texts (B,) -> (B, D_text) on the model's device, through the (cached) encoder."""
        return self.text_encoder.encode(list(texts)).to(self.device)

    def _text(self, batch_size: int, text_embedding: Tensor | None, texts: Sequence[str] | None) -> Tensor | None:
        if not self.config.ablation.use_text:
            return None
        if text_embedding is None:
            if texts is None:
                raise ValueError("this model uses the task text: pass `texts` or `text_embedding`")
            if isinstance(texts, str):
                texts = [texts]
            text_embedding = self.encode_text(texts)
        text_embedding = text_embedding.to(self.device, torch.float32)
        if text_embedding.dim() == 1:
            text_embedding = text_embedding[None]
        if text_embedding.shape[-1] != self.config.text.dim:
            raise ValueError(f"text embedding has width {text_embedding.shape[-1]}, expected {self.config.text.dim}")
        if text_embedding.shape[0] == 1 and batch_size > 1:
            text_embedding = text_embedding.expand(batch_size, -1)
        if text_embedding.shape[0] != batch_size:
            raise ValueError(f"{text_embedding.shape[0]} text embeddings for a batch of {batch_size}")
        return text_embedding

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def _correspondence(self, tp: Tensor, ap: Tensor) -> tuple[Tensor, Tensor, Tensor] | None:
        """Nearest template points of every target point, shared by the stages (or None
        without the prior). A template batch of 1 serves every target."""
        if not self.config.prior.enabled:
            return None
        if tp.shape[0] == 1 and ap.shape[0] > 1:
            tp = tp.expand(ap.shape[0], -1, -1)
        return correspondence(tp, ap, self.config.prior.neighbours)

    def _as_epsilon(self, output: Tensor, z: Tensor, t: int) -> Tensor:
        """The target branch's output as the noise estimate the samplers take."""
        if self.config.prediction == "epsilon":
            return output
        abar = self.noise.schedule.abar(int(t))
        return (z - abar ** 0.5 * output) / max(1.0 - abar, 1e-12) ** 0.5

    def geometry(self, points: Tensor) -> PointGeometry:
        """Backbone geometry of (B, N, 3) points (FPS + grouping), reusable across calls."""
        return build_geometry(points, self.config.backbone)

    # ------------------------------------------------------------------ training
    def forward(
        self,
        batch: Mapping[str, object],
        text_embedding: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> dict[str, Tensor]:
        """Loss terms of a batch (see :mod:`cmt_core.diffusion.data` for its keys).

        Returns ``{"<map>_recon", "<stage>_diff", ..., "total"}``, scalars; ``total`` is
        sum over stages of L_recon + lambda L_diff. Timesteps and noise come from
        ``generator`` (or torch's global generator).
        """
        dev = self.device
        tp = batch["template_points"].to(dev, torch.float32)
        ap = batch["target_points"].to(dev, torch.float32)
        b = tp.shape[0]
        template = {m: batch[f"template_{m}"].to(dev) for m in self.map_names}
        target = {m: batch[f"target_{m}"].to(dev) for m in self.map_names}
        if text_embedding is None and "text_embedding" in batch:
            text_embedding = batch["text_embedding"]  # type: ignore[assignment]
        text = self._text(b, text_embedding, batch.get("task_text"))  # type: ignore[arg-type]
        geom_e, geom_a = build_geometries(self.config.backbone, tp, ap)
        corr = self._correspondence(tp, ap)
        weights = 1.0 + self.config.contact_weight * target["contact"].to(tp.dtype)  # (B, N)
        terms: dict[str, Tensor] = {}
        total = tp.new_zeros(())
        lam = self.config.diff_weight
        for spec in self.specs:
            stage: TransferStage = self.stages[spec.name]  # type: ignore[assignment]
            encoded = stage.encode_template(geom_e, stage.template_inputs(tp, template))
            x0 = torch.cat([map_kind(m).encode(target[m]) for m in spec.output_maps], dim=-1)
            t = torch.randint(0, self.noise.num_train_timesteps, (b,), device=dev, generator=generator)
            eps = torch.randn(x0.shape, device=dev, generator=generator)
            z_t = self.noise.add_noise(x0, eps, t)
            inputs = stage.target_inputs(stage.target_conditions(ap, target, stage.prior(template, corr)), z_t)
            cond = stage.condition(t, stage.text_condition(text))
            out, h_a = stage.denoise(geom_a, inputs, encoded[-1], cond)
            base = stage.residual_base(template, corr)
            if base is not None:
                out = out + base
            diff = weighted_mse(out, x0 if self.config.prediction == "sample" else eps, weights)
            recon_out = stage.reconstruct(geom_e, encoded, h_a)
            recon = tp.new_zeros(())
            start = 0
            for m in spec.output_maps:
                kind = map_kind(m)
                width = kind.channels
                term = kind.recon_loss(recon_out[..., start : start + width], template[m])
                terms[f"{m}_recon"] = term
                recon = recon + term
                start += width
            terms[f"{spec.name}_diff"] = diff
            total = total + recon + lam * diff
        terms["total"] = total
        return terms

    def loss(self, batch: Mapping[str, object], text_embedding: Tensor | None = None) -> dict[str, Tensor]:
        """Same as calling the model: the loss terms of ``batch``."""
        return self(batch, text_embedding)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample(
        self,
        template_points: Tensor,
        template_maps: ObjectMaps | Tensor,
        target_points: Tensor,
        *older: Tensor,
        text_embedding: Tensor | None = None,
        texts: Sequence[str] | str | None = None,
        sampler: SamplerName = "ddim",
        steps: int | None = None,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        allowed_parts: Tensor | None = None,
        stop_after: str | None = None,
        progress: bool = False,
    ) -> ObjectMaps:
        """Transfer the template's maps onto the target.

        template_points (B|1, n, 3) metres; template_maps an :class:`ObjectMaps` of B|1 grasps
        on those n points holding the maps the stages read (contact (B|1, n) in [0, 1], part
        (B|1, n) int64 in [0, J), direction (B|1, n, 3) unit); target_points (B, N, 3) metres;
        a template batch of 1 is shared by all B targets. (The older form, the three template
        maps as tensors between the two clouds, is still read.)
        Text: ``text_embedding`` (B|1, D_text) or ``texts`` (B|1 strings).
        ``sampler``: "ddpm" (``steps`` default T, the paper's) or "ddim" (default 50).
        ``generator``: a ``torch.Generator`` on the model's device; the same seed gives the
        same maps. ``allowed_parts``: (J,) or (B, J) bool, restricts the part argmax.
        ``stop_after``: a map name; the later stages are skipped ("contact" samples only the
        contact map; the unified ablation always samples all maps at once). ``progress``: a
        bar over the denoising steps on stderr (when it is a terminal).

        Returns the sampled maps, (B, N ...), with the part probabilities (B, N, J) as the
        extra ``part_probs`` when the part map was sampled.
        """
        if older:
            if isinstance(template_maps, ObjectMaps) or len(older) != 2:
                raise TypeError("sample(template_points, template_maps, target_points, ...) takes the template's "
                                "maps as one ObjectMaps")
            loose = (template_maps, target_points, older[0])
            if template_maps.dim() == 1:  # one unbatched template
                loose = tuple(x[None] for x in loose)
            template_maps = ObjectMaps(*loose)
            target_points = older[1]
        was_training = self.training
        self.eval()
        try:
            request = _SampleRequest(sampler, steps, eta, generator, allowed_parts, stop_after, progress)
            return self._sample(template_points, template_maps, target_points,
                                self._text(_batch_of(target_points), text_embedding, texts), request)
        finally:
            self.train(was_training)

    def _stages_until(self, stop_after: str | None) -> tuple[StageSpec, ...]:
        """The stages that run when sampling stops after map ``stop_after`` (None: all)."""
        if stop_after is None or self.specs[0].name == "unified":
            return self.specs
        names = [s.name for s in self.specs]
        if stop_after not in names:
            raise ValueError(f"stop_after must be one of {', '.join(names)}, got {stop_after!r}")
        return self.specs[: names.index(stop_after) + 1]

    def _sample(self, tp: Tensor, tmaps: ObjectMaps, ap: Tensor, text: Tensor | None,
                request: "_SampleRequest") -> ObjectMaps:
        from ..progress import progress_bar

        dev = self.device
        tp, ap = tp.to(dev, torch.float32), ap.to(dev, torch.float32)
        if tp.dim() == 2:
            tp = tp[None]
        if ap.dim() == 2:
            ap = ap[None]
        b = ap.shape[0]
        if tp.shape[0] not in (1, b):
            raise ValueError(f"template batch {tp.shape[0]} does not match target batch {b} (use 1 or {b})")
        missing = [m for m in self.map_names if tmaps[m] is None]
        if missing:
            raise ValueError(f"the template maps lack {', '.join(missing)}, which this model reads")
        template = {m: tmaps[m].to(dev) for m in self.map_names}
        for name, value in template.items():
            if value.shape[:2] != tp.shape[:2]:
                raise ValueError(f"template {name} map has shape {tuple(value.shape)}, points {tuple(tp.shape)}")
        geom_e, geom_a = build_geometries(self.config.backbone, tp, ap)
        corr = self._correspondence(tp, ap)
        # the prior reads the template per target; a template batch of 1 serves all B
        template_b = {m: v.expand(b, *v.shape[1:]) for m, v in template.items()} if tp.shape[0] != b else template
        stages = self._stages_until(request.stop_after)
        n_steps = len(request.scheduler(self.config.scheduler).timesteps)
        predicted: dict[str, Tensor] = {}
        extras: dict[str, Tensor] = {}
        with progress_bar(len(stages) * n_steps, "sample maps", "step", enabled=request.progress) as bar:
            for spec in stages:
                stage: TransferStage = self.stages[spec.name]  # type: ignore[assignment]
                h_e = stage.encode_template(geom_e, stage.template_inputs(tp, template))[-1]
                if h_e.shape[0] != b:
                    h_e = h_e.expand(b, -1, -1)
                z = self._denoise_stage(stage, geom_a, ap, h_e, predicted, template_b, corr, text, request, bar)
                start = 0
                for m in spec.output_maps:
                    kind = map_kind(m)
                    predicted[m], more = kind.decode(z[..., start : start + kind.channels], request.allowed_parts)
                    extras.update(more)
                    start += kind.channels
        return ObjectMaps(**predicted, extras=extras)

    def _denoise_stage(self, stage: "TransferStage", geom_a: PointGeometry, ap: Tensor, h_e: Tensor,
                       predicted: Mapping[str, Tensor], template_b: Mapping[str, Tensor], corr, text: Tensor | None,
                       request: "_SampleRequest", bar) -> Tensor:
        """The stage's map as a diffusion variable (B, N, C), denoised from pure noise."""
        b, dev = ap.shape[0], ap.device
        scheduler = request.scheduler(self.config.scheduler)
        z = torch.randn((b, ap.shape[1], stage.spec.map_channels), device=dev, generator=request.generator)
        conditions = stage.target_conditions(ap, predicted, stage.prior(template_b, corr))  # fixed over the steps
        text_cond = stage.text_condition(text)  # fixed over the steps
        base = stage.residual_base(template_b, corr)
        for t in scheduler.timesteps:
            t_batch = torch.full((b,), int(t), device=dev, dtype=torch.long)
            cond = stage.condition(t_batch, text_cond)
            out_t, _ = stage.denoise(geom_a, stage.target_inputs(conditions, z), h_e, cond)
            if base is not None:
                out_t = out_t + base
            z = scheduler.step(self._as_epsilon(out_t, z, t), t, z, generator=request.generator).prev_sample
            bar.update()
        return z


@dataclass(frozen=True)
class _SampleRequest:
    """How :meth:`CascadedTransferModel.sample` samples (see its arguments)."""

    sampler: SamplerName
    steps: int | None
    eta: float
    generator: torch.Generator | None
    allowed_parts: Tensor | None
    stop_after: str | None
    progress: bool

    def scheduler(self, config):
        return make_sampler(self.sampler, config, self.steps, self.eta)


def _batch_of(target_points: Tensor) -> int:
    return int(target_points.shape[0]) if target_points.dim() == 3 else 1
