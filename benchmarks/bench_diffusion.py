"""Speed of the cascaded diffusion model: training steps and sampling, on CPU by default.

Not a test: it prints figures. Measures, for the CPU default config (or --config):

* training: seconds per optimizer step (forward + backward + Adam, all three stages and
  both branches, geometry included) at batch 8 and 16 with 1024 and 2048 points;
* sampling: seconds per full cascaded sample (contact -> part -> direction) with DDIM-50
  and DDPM-1000 at batch 1 and 8, total and per map (= per target).

Wall-clock times are the median of ``--repeats`` runs after a warm-up; process CPU time is
printed too, because on a shared machine wall time includes waiting for the CPU. On an
oversubscribed machine torch's default thread pool stalls badly; compare with
``--threads 1``.

    python benchmarks/bench_diffusion.py                 # everything (DDPM-1000 takes long)
    python benchmarks/bench_diffusion.py --quick         # batch 8 / 1024 points, DDIM only
    python benchmarks/bench_diffusion.py --json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from cmt_core.diffusion.config import ModelConfig  # noqa: E402
from cmt_core.diffusion.data import collate_map_pairs  # noqa: E402
from cmt_core.diffusion.model import CascadedTransferModel  # noqa: E402
from cmt_core.diffusion.synthetic import synthetic_map_pair  # noqa: E402
from cmt_core.diffusion.text import HashingTextEncoder  # noqa: E402
from cmt_core.diffusion.training import make_optimizer  # noqa: E402


def _batch(batch_size: int, num_points: int):
    return collate_map_pairs([synthetic_map_pair(i, num_points) for i in range(batch_size)])


def _timed(fn, repeats: int, warmup: int = 1):
    for _ in range(warmup):
        fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus)


def bench_training(config: ModelConfig, batch_size: int, num_points: int, repeats: int) -> dict:
    cfg = dataclasses.replace(config, num_points=num_points)
    torch.manual_seed(0)
    model = CascadedTransferModel(cfg, text_encoder=HashingTextEncoder(cfg.text.dim))
    opt = make_optimizer(model, 2e-4)
    batch = _batch(batch_size, num_points)
    text = model.encode_text(batch["task_text"])  # cached in training; not part of a step

    def step():
        terms = model(batch, text)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    wall, cpu = _timed(step, repeats, warmup=2)
    return {"batch": batch_size, "points": num_points, "s_per_step": wall, "steps_per_s": 1 / wall, "cpu_s_per_step": cpu}


def bench_sampling(config: ModelConfig, sampler: str, steps: int, batch_size: int, repeats: int) -> dict:
    torch.manual_seed(0)
    model = CascadedTransferModel(config, text_encoder=HashingTextEncoder(config.text.dim)).eval()
    batch = _batch(batch_size, config.num_points)
    args = [batch[k] for k in ("template_points", "template_contact", "template_part", "template_direction", "target_points")]
    text = model.encode_text(batch["task_text"])

    def run():
        model.sample(*args, text_embedding=text, sampler=sampler, steps=steps, generator=torch.Generator().manual_seed(0))

    wall, cpu = _timed(run, repeats, warmup=1 if steps <= 100 else 0)
    return {
        "sampler": f"{sampler.upper()}-{steps}",
        "batch": batch_size,
        "points": config.num_points,
        "s_per_call": wall,
        "s_per_map": wall / batch_size,
        "cpu_s_per_map": cpu / batch_size,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", help="JSON/TOML model config (default: the CPU default ModelConfig())")
    p.add_argument("--quick", action="store_true", help="batch 8 / 1024 points training and DDIM-50 only")
    p.add_argument("--no-ddpm", action="store_true", help="skip DDPM-1000 (slow: 3000 network calls)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, help="torch intra-op threads (default: torch's choice)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    config = ModelConfig.from_file(args.config) if args.config else ModelConfig()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    header = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "load_average_1min": load,
        "params_M": sum(p.numel() for p in CascadedTransferModel(config, text_encoder=HashingTextEncoder(config.text.dim)).parameters()) / 1e6,
    }
    train_cases = [(8, 1024)] if args.quick else [(8, 1024), (16, 1024), (8, 2048), (16, 2048)]
    sample_cases = [("ddim", 50, 1), ("ddim", 50, 8)]
    if not (args.quick or args.no_ddpm):
        sample_cases += [("ddpm", config.scheduler.num_train_timesteps, 1), ("ddpm", config.scheduler.num_train_timesteps, 8)]
    results = {"machine": header, "training": [], "sampling": []}
    if not args.json:
        print(f"cmt diffusion benchmark: torch {header['torch']}, {header['threads']} threads, "
              f"{header['cpus']} CPUs, load {load:.1f}, model {header['params_M']:.2f} M params")
        print("training (forward + backward + Adam, 3 stages x 2 branches):")
    for b, n in train_cases:
        r = bench_training(config, b, n, args.repeats)
        results["training"].append(r)
        if not args.json:
            print(f"  batch {b:2d}, {n:4d} points: {r['s_per_step']:.3f} s/step ({r['steps_per_s']:.2f} steps/s), cpu {r['cpu_s_per_step']:.3f} s")
    if not args.json:
        print(f"sampling ({config.num_points} points, contact -> part -> direction):")
    for sampler, steps, b in sample_cases:
        r = bench_sampling(config, sampler, steps, b, 1 if sampler == "ddpm" else max(1, args.repeats // 2))
        results["sampling"].append(r)
        if not args.json:
            print(f"  {r['sampler']:>9} batch {b}: {r['s_per_call']:.3f} s/call, {r['s_per_map']:.3f} s/map, cpu {r['cpu_s_per_map']:.3f} s/map")
    if args.json:
        print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
