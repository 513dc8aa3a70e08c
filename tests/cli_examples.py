"""Which files a documented ``cmt`` command reads and writes (the README's and --help's examples)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: files an example says are the user's own (a scan, a URDF, another project's data)
USERS_OWN = {
    "scan.obj": "cmt transfer: your own scan, in millimetres",
    "my_scan.stl": "cmt synthesize: your own mesh",
    "my_meshes": "cmt data build --meshes: your own meshes",
    "DexGraspNet/data/dataset/sem-Bottle-437678d4bc6be981c8724d5673a063a6.npy": "cmt import: DexGraspNet's data",
    "DexGraspBench/output/example_shadow/graspdata": "cmt import: DexGraspBench's output",
    "DexGraspBench": "cmt import: a DexGraspBench checkout",
}
#: options whose value is read (a file or folder that must be there)
INPUT_OPTIONS = {"--template", "--template-object", "--object", "--grasps", "--maps", "--urdf", "--config",
                 "--data", "--val-data", "--checkpoint", "--meshes", "--ablations", "--protocol-config",
                 "--reference", "--ycb", "--root"}
#: options of the same name that are no file in one command
NOT_INPUTS = {("show", "--grasps")}
#: options that take several values
MANY = {"--data", "--val-data", "--hands"}
#: commands whose positional arguments are files read
POSITIONAL_FILES = {"show": 2, "import": 2}


def words(example: str) -> list[str]:
    argv = shlex.split(example)
    while argv and re.fullmatch(r"[A-Z_]+=\S*", argv[0]):  # OMP_NUM_THREADS=1 cmt ...
        argv = argv[1:]
    return argv


def cmt_argv(example: str) -> list[str] | None:
    argv = words(example)
    if argv[:1] == ["cmt"]:
        return argv[1:]
    if "cmt_core.cli.train" in argv:  # torchrun -m cmt_core.cli.train ...
        return ["train", *argv[argv.index("cmt_core.cli.train") + 1:]]
    return None


def reads_and_writes(argv: list[str]) -> tuple[list[str], list[str]]:
    reads, writes = [], []
    positional = []
    i = 1
    while i < len(argv):
        a = argv[i]
        if a.startswith("--"):
            values = []
            j = i + 1
            while j < len(argv) and not argv[j].startswith("--") and (not values or a in MANY):
                values.append(argv[j])
                j += 1
            if a in INPUT_OPTIONS and (argv[0], a) not in NOT_INPUTS:
                reads += [v for v in values if not (a == "--align" and v in ("auto", "none"))]
            if a == "--out":
                writes += values
                if argv[0] == "transfer":  # the sampled maps go next to the grasp file
                    writes += [str(Path(v).with_suffix("")) + ".maps.npz" for v in values]
            i = j
        else:
            positional.append(a)
            i += 1
    n = POSITIONAL_FILES.get(argv[0], 0)
    files = [p for p in positional if "/" in p or "." in p]  # not sub-actions such as 'build'
    reads += files[:n]
    if argv[:2] == ["data", "merge"]:
        reads += positional[1:]
    return reads, writes


def unmet_reads(commands: list[str]) -> list[str]:
    """The files the commands read that do not ship, are not written by any of the commands
    and are not the user's own (:data:`USERS_OWN`)."""
    written: list[str] = []
    for c in commands:
        written += reads_and_writes(cmt_argv(c))[1]
    missing = []
    for c in commands:
        for path in reads_and_writes(cmt_argv(c))[0]:
            if path in USERS_OWN or (ROOT / path).exists():
                continue
            if any(path == w or path.startswith(w.rstrip("/") + "/") for w in written):
                continue
            missing.append(f"{path} ({c})")
    return missing
