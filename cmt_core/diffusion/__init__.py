"""Cascaded conditional diffusion for contact / part / direction map transfer (paper Sec. 3.1-3.2).

Public API::

    from cmt_core.diffusion import CascadedTransferModel, ModelConfig, load_checkpoint
    model = CascadedTransferModel(ModelConfig())          # CPU-sized; ModelConfig.paper()
    terms = model.loss(batch)                             # dict of loss terms + "total"
    maps = model.sample(template_points, template_contact, template_part,
                        template_direction, target_points, texts=["pour water"],
                        sampler="ddim", steps=50, generator=torch.Generator().manual_seed(0))
    # maps["contact"] (B, N), maps["part"] (B, N) int64, maps["part_probs"] (B, N, 16),
    # maps["direction"] (B, N, 3)

Module map: ``config`` (dataclasses), ``pointnet2`` (backbone), ``adaptation`` (A_a, A_e),
``embeddings`` (timestep), ``text`` (f_l), ``maps`` (map <-> diffusion variable),
``model`` (stages and cascade), ``schedule`` / ``ddpm`` / ``ddim`` / ``samplers`` (noise
process and samplers, apart from the model), ``data`` (map pairs), ``checkpoint``,
``training`` (loop, DDP). Heavy optional pieces (transformers, safetensors) load lazily.
"""

from __future__ import annotations

from .checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from .config import (
    AblationConfig,
    AdaptationConfig,
    BackboneConfig,
    ModelConfig,
    SchedulerConfig,
    TextConfig,
)
from .data import (
    InMemoryMapPairs,
    MapPairDataset,
    MapPairError,
    collate_map_pairs,
    make_map_pair,
    write_map_pair,
)
from .ddim import DDIMScheduler
from .ddpm import DDPMScheduler
from .model import CascadedTransferModel
from .samplers import make_sampler
from .text import HashingTextEncoder, TextEncoderLike, TransformersTextEncoder, build_text_encoder
from .training import TrainConfig, TrainResult, contact_error, train

__all__ = [
    "AblationConfig",
    "AdaptationConfig",
    "BackboneConfig",
    "CascadedTransferModel",
    "Checkpoint",
    "DDIMScheduler",
    "DDPMScheduler",
    "HashingTextEncoder",
    "InMemoryMapPairs",
    "MapPairDataset",
    "MapPairError",
    "ModelConfig",
    "SchedulerConfig",
    "TextConfig",
    "TextEncoderLike",
    "TrainConfig",
    "TrainResult",
    "TransformersTextEncoder",
    "build_text_encoder",
    "collate_map_pairs",
    "contact_error",
    "load_checkpoint",
    "make_map_pair",
    "make_sampler",
    "save_checkpoint",
    "train",
    "write_map_pair",
]
