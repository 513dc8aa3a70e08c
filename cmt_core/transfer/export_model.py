"""Copy a trained checkpoint's weights and config into a release folder (the shipped model).

    python -m cmt_core.transfer.export_model RUN_DIR cmt_core/assets/model

``RUN_DIR`` is a ``cmt train --out`` folder (its newest checkpoint is used) or a checkpoint
folder. Only ``model.safetensors`` and ``config.json`` are copied (no optimizer state), plus
``validation.json``: the run's validation history from ``metrics.jsonl``. The folder is
assembled under a temporary name and renamed, so a reader never sees half of it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path


def export_checkpoint(run: str | Path, dest: str | Path) -> Path:
    from ..diffusion.checkpoint import CONFIG, WEIGHTS, load_checkpoint, resolve_checkpoint
    from ..io import atomic_directory, file_mode

    src = resolve_checkpoint(run)
    load_checkpoint(src)  # refuse a corrupt or mismatched checkpoint before shipping it
    dest = Path(dest)
    history = []
    metrics = Path(run) / "metrics.jsonl"
    if metrics.is_file():
        for line in metrics.read_text(encoding="utf-8").splitlines():
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue
            if any(k.startswith("val") for k in entry):
                history.append(entry)
    with atomic_directory(dest) as tmp:
        for name in (WEIGHTS, CONFIG):
            shutil.copyfile(src / name, tmp / name)
            os.chmod(tmp / name, file_mode())
        (tmp / "validation.json").write_text(json.dumps({"checkpoint": src.name, "validation": history}, indent=1) + "\n")
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cmt_core.transfer.export_model", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="cmt train --out folder, or a checkpoint folder")
    p.add_argument("dest", help="release folder (e.g. cmt_core/assets/model)")
    args = p.parse_args(argv)
    out = export_checkpoint(args.run, args.dest)
    size = sum(f.stat().st_size for f in out.iterdir()) / 1e6
    print(f"exported {out} ({size:.1f} MB)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
