"""End-to-end transfer speed: seconds per grasp by stage, for 1 and 16 grasps, per hand.

    OMP_NUM_THREADS=1 python benchmarks/bench_transfer.py [--hands shadowhand inspire mano]
        [--num 1 16] [--simulate] [--checkpoint DIR] [--repeats 1]

The demo's setting: the shipped ShadowHand template on the template mug → the novel mug,
"hold the mug by its handle", the shipped model (DDIM-50), robust filter, recovery with the
pipeline's defaults (``--energy physics``: 2 map samples × 3 restarts per returned grasp) and,
in the same process for comparison, the paper's recovery (``--energy paper``: 1 sample × 2
restarts). Each (hand, num) is run once untimed to warm caches (the object's grid SDF, the
text embedding), then timed; the table prints wall seconds per returned grasp per stage and
the process's CPU seconds per grasp (what one core would take).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from cmt_core.transfer import STAGES, TransferConfig, TransferPipeline
from cmt_core.transfer.assets import template_grasp_file
from cmt_core.transfer.demo import DEMO_TASK, demo_objects


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="*", default=["shadowhand", "inspire", "mano"])
    ap.add_argument("--num", nargs="*", type=int, default=[1, 16])
    ap.add_argument("--simulate", action="store_true", help="include the simulation stage (default simulator)")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--energy", nargs="*", default=["physics", "paper"], choices=["physics", "paper"])
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="cmt_bench_transfer_"))
    template_mesh, target_mesh = demo_objects(work)
    pipe = TransferPipeline(checkpoint=args.checkpoint, config=TransferConfig())
    model = pipe.model
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, model {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M "
          f"parameters, N = {pipe.num_points}, checkpoint {pipe.checkpoint_path}")
    stages = [s for s in STAGES if args.simulate or s != "simulation"]
    head = (f"{'energy':<9}{'hand':<12}{'num':>5}" + "".join(f"{s[:9]:>10}" for s in stages)
            + f"{'s/grasp':>10}{'cpu/grasp':>10}{'wall s':>9}")
    print(head)
    template = template_grasp_file("shadowhand")
    configs = {"physics": TransferConfig(), "paper": TransferConfig.paper()}
    for hand in args.hands:
        for num in args.num:
            for energy in args.energy:
                pipe.config = configs[energy]
                pipe.run(template, target_mesh, DEMO_TASK, hand=hand, template_object=template_mesh, num=1)  # warm-up
                best = None
                for _ in range(args.repeats):
                    t, c = time.perf_counter(), time.process_time()
                    r = pipe.run(template, target_mesh, DEMO_TASK, hand=hand, template_object=template_mesh, num=num,
                                 simulate=args.simulate)
                    wall, cpu = time.perf_counter() - t, time.process_time() - c
                    if best is None or wall < best[1]:
                        best = (r, wall, cpu)
                r, wall, cpu = best
                per = {s: r.timings.get(s, 0.0) / num for s in stages}
                print(f"{energy:<9}{hand:<12}{num:>5}" + "".join(f"{per[s]:>10.3f}" for s in stages)
                      + f"{sum(per.values()):>10.3f}{cpu / num:>10.3f}{wall:>9.2f}", flush=True)


if __name__ == "__main__":
    main()
