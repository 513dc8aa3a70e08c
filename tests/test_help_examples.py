"""Every example of every ``cmt COMMAND --help`` runs as written from a fresh clone.

Each example line must parse with the real parser, and every file or folder it reads must
ship with the repository, be written by an earlier example (any command's ``--out``, or
folders under one), or be one of the user's own files named in ``cli_examples.USERS_OWN``. The
quick examples are run as written, from a folder where the repository's paths resolve.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

import pytest
from cli_examples import ROOT, cmt_argv, reads_and_writes, unmet_reads


def help_examples() -> list[tuple[str, str]]:
    """(command, example) for every example line of every sub-command's --help."""
    from cmt_core.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, sp in sub.choices.items():
        text = (sp.epilog or "").split("example:", 1)[-1]
        for line in text.splitlines():
            line = re.split(r"\s+#", line, maxsplit=1)[0].strip()
            for part in re.split(r"\s*(?:&&|;|&)\s*", line):
                if part and part != "wait":
                    out.append((name, part))
    return out


EXAMPLES = help_examples()


def test_there_are_examples():
    assert len(EXAMPLES) >= 25
    assert {name for name, _ in EXAMPLES} >= {"demo", "transfer", "recover", "maps", "show", "evaluate", "synthesize"}


@pytest.mark.parametrize("command,example", EXAMPLES, ids=[e for _, e in EXAMPLES])
def test_help_example_parses(command, example):
    from cmt_core.cli import build_parser

    argv = cmt_argv(example)
    assert argv is not None, f"{command} --help: an example that is no cmt command: {example}"
    try:
        build_parser().parse_args(argv)
    except SystemExit as exc:
        pytest.fail(f"`cmt {command} --help` example does not parse ({exc.code}): {example}")


def test_help_examples_read_only_files_that_exist_or_an_example_writes():
    missing = unmet_reads([e for _, e in EXAMPLES])
    assert not missing, "help examples name files that neither ship nor are written by an example:\n" + "\n".join(missing)


QUICK = [
    "cmt simulators --json",
    "cmt maps --grasps cmt_core/assets/templates/mug_hold_handle_shadowhand.json --out out/mug_maps.npz",
    "cmt show cmt_core/assets/templates/mug_hold_handle_shadowhand.json --grasps 1 --out out/pictures",
    "cmt evaluate --grasps cmt_core/assets/templates/mug_hold_handle_inspire.json --simulator geometry "
    "--out out/mug_eval.json",
]


def test_quick_help_examples_run_as_written(tmp_path):
    """From a folder holding the repository's paths (as a fresh clone is), in order."""
    assert all(any(q == e for _, e in EXAMPLES) for q in QUICK), "QUICK lists an example --help no longer has"
    for name in ("cmt_core", "configs", "examples"):
        (tmp_path / name).symlink_to(ROOT / name)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for example in QUICK:
        proc = subprocess.run([sys.executable, "-m", "cmt_core.cli", *cmt_argv(example)], cwd=tmp_path,
                              capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 0, f"{example}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr
        for path in reads_and_writes(cmt_argv(example))[1]:
            assert (tmp_path / path).exists(), f"{example} did not write {path}"


def test_help_cites_only_the_projects_own_documents():
    from cmt_core.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        text = sp.format_help()
        assert "DESIGN" not in text and "../shared" not in text, f"cmt {name} --help cites a file outside the project"
        for doc in re.findall(r"docs/[\w.-]+\.md", text):
            assert (ROOT / doc).is_file(), f"cmt {name} --help cites {doc}, which does not exist"


def test_help_examples_use_current_flag_names():
    """A flag kept only as an older name (hidden from --help, e.g. ``cmt eval-model --steps``,
    now ``--sampler-steps``) appears in no example."""
    from cmt_core.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    hidden = {name: {o for a in sp._actions if a.help == argparse.SUPPRESS for o in a.option_strings}
              for name, sp in sub.choices.items()}
    assert "--steps" in hidden["eval-model"] and "--sampler-steps" not in hidden["eval-model"]
    for command, example in EXAMPLES:
        used = {w.split("=", 1)[0] for w in cmt_argv(example) if w.startswith("--")}
        assert not used & hidden[command], f"`cmt {command} --help` example uses an older flag name: {example}"
