"""The README's commands and code still run as written.

Every `cmt ...` line of its shell blocks must parse with the real CLI parser (subcommands,
flags and choices as they are today), every script or config it names must exist, and
every import in its Python blocks must resolve.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import re
import shlex
from pathlib import Path

import pytest
from repo_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def shell_commands() -> list[str]:
    """Each shell command of the bash/console blocks, continuation lines joined, comments dropped."""
    commands = []
    for prompt_only, block in [(False, b) for b in blocks("bash")] + [(True, b) for b in blocks("console")]:
        text = re.sub(r"\\\n\s*", " ", block)
        for line in text.splitlines():
            line = line.strip()
            if prompt_only:  # a console block: only "$ " lines are commands, the rest is output
                if not line.startswith("$ "):
                    continue
                line = line[2:]
            line = re.split(r"\s+#", line, maxsplit=1)[0].strip()
            for part in re.split(r"\s*(?:&&|;|&)\s*", line):
                if part:
                    commands.append(part)
    return commands


CMT = [c for c in shell_commands() if c.startswith("cmt ")]


def test_readme_has_commands_to_check():
    assert len(CMT) >= 10


@pytest.mark.parametrize("command", CMT)
def test_cmt_command_parses(command):
    from cmt_core.cli import build_parser

    argv = shlex.split(command)[1:]
    try:
        build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse reports a bad flag or choice this way
        pytest.fail(f"README command does not parse ({exc.code}): {command}")


@pytest.mark.parametrize("command", [c for c in shell_commands() if not c.startswith("cmt ")])
def test_named_files_exist(command):
    for word in shlex.split(command):
        if re.fullmatch(r"(scripts|benchmarks|configs|examples|tools)/[\w./-]+\.(py|sh|toml)", word):
            assert (ROOT / word).is_file(), f"README names {word}, which does not exist"
        if word.startswith("cmt_core.") and "-m" in command:
            assert importlib.util.find_spec(word) is not None, f"README runs the missing module {word}"


@pytest.mark.parametrize("block", blocks("python"), ids=lambda b: b.split("\n", 1)[0][:40])
def test_python_imports_resolve(block):
    for module, names in re.findall(r"^from ([\w.]+) import (.+)$", block, flags=re.M):
        mod = importlib.import_module(module)
        for name in (n.strip() for n in names.split(",")):
            assert hasattr(mod, name), f"{module} has no {name}"
    compile(block, "README", "exec")


def test_readme_stays_a_short_guide():
    lines = README.count("\n")
    assert lines <= 300, f"README has {lines} lines; detailed figures belong in docs/"


def test_readme_commands_read_files_that_ship_or_a_readme_command_writes():
    """A reader following the README from a fresh clone has every file a command reads."""
    from cli_examples import unmet_reads

    missing = unmet_reads(CMT)
    assert not missing, "README commands read files that neither ship nor are written before:\n" + "\n".join(missing)


def test_python_example_paths_ship():
    for block in blocks("python"):
        for path in re.findall(r'"([\w./-]+\.(?:json|ply|obj|npz))"', block):
            if path.startswith("out/"):
                continue  # what the example writes
            assert (ROOT / path).is_file(), f"the README's Python example reads {path}, which does not ship"


def test_readme_quotes_what_the_figures_script_wrote():
    """The demo figures are produced by scripts/readme_figures.py, never typed."""
    figures = load_script("scripts/readme_figures.py")
    doc = json.loads(figures.FIGURES.read_text())
    assert set(doc["hands"]) == set(figures.HANDS)
    assert figures.readme_block(README) == figures.render(doc), (
        "the README's demo block differs from docs/readme_figures.json; run python scripts/readme_figures.py")


def test_readme_benchmark_table_is_the_committed_run():
    """The benchmark table is rendered by scripts/readme_bench.py from a committed cmt bench run."""
    bench = load_script("scripts/readme_bench.py")
    block = bench.readme_block(README)
    assert block is not None, "the README has no benchmark block"
    m = re.search(r"`(benchmarks/results/[\w-]+)/report\.md`", block)
    assert m, "the benchmark block names no committed results folder"
    results = ROOT / m.group(1)
    assert (results / "report.md").is_file()
    doc = json.loads((results / "tables.json").read_text())
    assert block == bench.render(doc, results), (
        f"the README's benchmark block differs from {m.group(1)}/tables.json; run python scripts/readme_bench.py")
    for hand in bench.HANDS:
        assert bench.HANDS[hand] in block.splitlines()[3], f"{hand} missing from the benchmark table"


def test_no_design_notes_or_outside_paths_cited():
    """The project documents its own formats under docs/; nothing points outside the repository."""
    for text, where in [(README, "README.md")] + [(p.read_text(), str(p.relative_to(ROOT)))
                                                    for p in sorted((ROOT / "docs").glob("*.md"))]:
        assert "DESIGN.md" not in text and "../shared" not in text, f"{where} cites a file outside the project"
