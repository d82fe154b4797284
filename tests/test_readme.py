"""The README's examples as a user copies them. The command blocks marked `<!-- readme-test: run -->` run for
real (the first run: SimTown 05's first 100 scans); every other block's `slameval` / `dslr` lines, and the
studies' (docs/results/*/README.md), must name commands that exist, with flags those commands have (each
command's --help), and the scripts they name must exist; every Python block compiles (tests/test_api.py and
tests/test_backends.py run the two that are programs); every relative link of the README, experiments/ and
the studies resolves, anchors included."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RUN_MARK = "<!-- readme-test: run -->"


@dataclass(frozen=True)
class Block:
    line: int  # 1-based line of its first line in the file
    language: str  # "shell" (indented, or fenced as bash / sh / shell / nothing), else the fence's
    text: str
    run: bool  # marked to run for real


def code_blocks(text: str) -> list[Block]:
    """Fenced blocks and indented (4-space, after a blank line) blocks, in order; a run mark applies to the
    next block only."""
    lines = text.splitlines()
    blocks: list[Block] = []
    marked = False
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip() == RUN_MARK:
            marked = True
        elif line.startswith("```"):
            end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
            info = line[3:].strip()
            language = "shell" if info in {"", "bash", "sh", "shell"} else info
            blocks.append(Block(i + 2, language, "\n".join(lines[i + 1 : end]), marked))
            marked, i = False, end
        elif line.startswith("    ") and (i == 0 or not lines[i - 1].strip()):
            end = i
            while end < len(lines) and (lines[end].startswith("    ") or not lines[end].strip()):
                end += 1
            while not lines[end - 1].strip():
                end -= 1
            blocks.append(Block(i + 1, "shell", textwrap.dedent("\n".join(lines[i:end])), marked))
            marked, i = False, end - 1
        elif line.strip():
            marked = False
        i += 1
    return blocks


def shell_commands(block: Block) -> list[list[str]]:
    """Each simple command of a shell block as its words, without environment assignments and redirections."""
    commands: list[list[str]] = []
    for line in block.text.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        command: list[str] = []
        skip = False
        for word in words:
            if skip:
                skip = False
            elif word in {"&&", "||", ";", "|"}:
                commands.append(command)
                command = []
            elif word in {">", ">>", "<", "2>"}:
                skip = True
            elif command or not re.fullmatch(r"\w+=.*", word):
                command.append(word)
        commands.append(command)
    return [command for command in commands if command]


def console_scripts() -> dict[str, str]:
    """pyproject.toml's [project.scripts]: command name -> "module:function"."""
    section = (ROOT / "pyproject.toml").read_text().split("[project.scripts]", 1)[1].split("\n[", 1)[0]
    return dict(re.findall(r'^([\w-]+)\s*=\s*"([\w.:]+)"', section, re.M))


@cache
def help_text(cli: str, path: tuple[str, ...]) -> str:
    """`cli *path --help`, in this process through the console script's entry point."""
    module, function = console_scripts()[cli].split(":")
    main = getattr(importlib.import_module(module), function)
    out = io.StringIO()
    argv, columns = sys.argv, os.environ.get("COLUMNS")
    sys.argv = [cli, *path, "--help"]
    os.environ["COLUMNS"] = "400"  # rich cuts long option names short to fit a narrow terminal
    try:
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
            main()
    finally:
        sys.argv = argv
        if columns is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = columns
    return re.sub(r"\x1b\[[\d;]*m", "", out.getvalue())  # without colours, where a terminal is forced


def subcommands(cli: str, path: tuple[str, ...]) -> set[str]:
    """The commands a (sub)command group lists under "Commands" in its help (rich panels or click's plain
    list); none for a command."""
    section = re.split(r"^\W*Commands\b.*$", help_text(cli, path), maxsplit=1, flags=re.M)
    if len(section) == 1:
        return set()
    return set(re.findall(r"^(?:│ |  )([a-z][\w-]*)(?:\s{2,}|\s*│|$)", section[1], re.M))


def options(cli: str, path: tuple[str, ...]) -> set[str]:
    return set(re.findall(r"(?<![\w-])--?[a-zA-Z][\w-]*", help_text(cli, path)))


def check_command(words: list[str]) -> None:
    """A `slameval` / `dslr` command line: its (sub)command exists and every flag is one of its options."""
    cli = Path(words[0]).name
    path: tuple[str, ...] = ()
    rest = words[1:]
    while rest and (names := subcommands(cli, path)):
        assert rest[0] in names, f"`{shlex.join(words)}`: {cli} {' '.join(path)} has no command {rest[0]!r}"
        path, rest = (*path, rest[0]), rest[1:]
    known = options(cli, path)
    for word in rest:
        flag = word.split("=", 1)[0]
        if flag.startswith("-") and not re.fullmatch(r"-[\d.]+", flag):
            assert flag in known, f"`{shlex.join(words)}`: {cli} {' '.join(path)} has no option {flag}"


def readme_blocks() -> list[Block]:
    return code_blocks(README.read_text())


def checked_command_lines(md: Path) -> int:
    """Checks every shell block of a Markdown file: the scripts it names exist, its `slameval` / `dslr` lines
    parse (check_command). Returns how many such lines it checked."""
    clis = set(console_scripts())
    checked = 0
    for block in code_blocks(md.read_text()):
        if block.language != "shell":
            continue
        for words in shell_commands(block):
            for word in words:
                if re.match(r"(scripts|experiments)/[\w.-]+$", word):
                    assert (ROOT / word).is_file(), f"{md.name} line {block.line}: {word} does not exist"
            if Path(words[0]).name in clis:
                check_command(words)
                checked += 1
    return checked


def test_the_readme_s_command_lines_name_commands_and_flags_that_exist() -> None:
    assert checked_command_lines(README) >= 30  # 38 now: a parser change cannot skip them all unseen


def test_the_studies_command_lines_name_commands_and_flags_that_exist() -> None:
    studies = sorted((ROOT / "docs/results").glob("*/README.md"))
    assert sum(checked_command_lines(md) for md in studies) >= 20  # 29 now


def test_the_check_refuses_an_unknown_command_and_a_renamed_flag() -> None:
    with pytest.raises(AssertionError, match="has no command 'runn'"):
        check_command(["slameval", "runn", "--seq", "05"])
    with pytest.raises(AssertionError, match="has no option --frame"):
        check_command(["slameval", "run", "--seq", "05", "--frame", "100"])
    with pytest.raises(AssertionError, match="has no option --weights-dirr"):
        check_command(["dslr", "eval", "--weights-dirr", "w"])
    check_command(["slameval", "config", "dump", "srt-sweep"])


def test_the_block_parser_reads_fences_indented_blocks_and_marks() -> None:
    text = "intro\n\n<!-- readme-test: run -->\n\n    a --x \\\n        1\n    b\n\ntext\n\n"
    text += "```python\nx = 1\n```\n\n```text\nnot a command\n```\n"
    blocks = code_blocks(text)
    assert [(b.line, b.language, b.run) for b in blocks] == [
        (5, "shell", True),
        (12, "python", False),
        (16, "text", False),
    ]
    assert shell_commands(blocks[0]) == [["a", "--x", "1"], ["b"]]
    assert shell_commands(Block(1, "shell", "A=1 slameval config dump > run.yaml  # c", False)) == [
        ["slameval", "config", "dump"]
    ]


def test_the_readme_s_python_blocks_compile() -> None:
    blocks = [block for block in readme_blocks() if block.language == "python"]
    assert len(blocks) >= 3
    for block in blocks:
        compile(block.text, f"README.md:{block.line}", "exec")


def test_the_first_run_block_runs_as_written_and_writes_what_the_readme_lists(tmp_path: Path) -> None:
    (runnable,) = [block for block in readme_blocks() if block.run]
    shims = tmp_path / "bin"
    shims.mkdir()
    for cli, target in console_scripts().items():
        module, function = target.split(":")
        code = f"import sys; from {module} import {function}; sys.argv[0] = {cli!r}; {function}()"
        (shims / cli).write_text(
            f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -c {shlex.quote(code)} "$@"\n'
        )
        (shims / cli).chmod(0o755)
    env = {
        **os.environ,
        "PATH": f"{shims}{os.pathsep}{os.environ['PATH']}",
        "PYTHONPATH": str(ROOT),
        "SLAMEVAL_DATA": str(tmp_path / "data"),
        "MPLBACKEND": "Agg",
    }
    work = tmp_path / "work"
    work.mkdir()
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", runnable.text],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    (run,) = (work / "runs/05").glob("pure-dynamic-first100-*")
    trajectories = {
        f"{run.name}_{t}_{f}.txt"
        for t in ("poses", "odometry", "gt")
        for f in ("kitti", "kitti_lidar", "tum")
    }
    listed = {"metrics.json", "config.json", "loop_closures.csv", "trajectory.png", "ape-distance.png"}
    listed |= {"ape.zip", "rpe.zip", "map.ply"}
    assert {p.name for p in run.iterdir()} == trajectories | listed
    section = README.read_text().split("## A first run", 1)[1].split("\n## ", 1)[0]
    for name in [
        *listed,
        "kitti-segments.png",
        "_poses_kitti.txt",
        "_poses_kitti_lidar.txt",
        "_poses_tum.txt",
    ]:
        assert f"{name}`" in section, f"the README's first run does not list {name}"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["frames"] == 100 and 0.0 < metrics["slam"]["ate_m"] < 1.0
    # a 62 m drive: KITTI's shortest segment is 100 m, so no segment figure, as the README says
    assert metrics["slam"]["path_length_m"] < 100.0
    assert "kitti-segments.png" in json.dumps(metrics["figures_left_out"])


def heading_anchors(markdown: str) -> set[str]:
    """GitHub's anchors of a Markdown file's headings."""
    headings = re.findall(r"^#+ (.+)$", re.sub(r"```.*?```", "", markdown, flags=re.S), re.M)
    return {re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-") for heading in headings}


def test_every_relative_link_of_the_readme_and_the_studies_resolves() -> None:
    files = [README, ROOT / "experiments/README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    broken = []
    for md in files:
        for target in re.findall(r"\]\(([^)\s]+)\)", md.read_text()):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            linked = (md.parent / path).resolve() if path else md
            if not linked.exists():
                broken.append(f"{md.relative_to(ROOT)}: {target}")
            elif anchor and anchor not in heading_anchors(linked.read_text()):
                broken.append(f"{md.relative_to(ROOT)}: {target} (no such heading)")
    assert not broken, broken


def test_every_study_folder_has_a_readme_indexed_in_docs_results() -> None:
    results = ROOT / "docs/results"
    index = (results / "README.md").read_text()
    studies = sorted(p.name for p in results.iterdir() if p.is_dir())
    assert len(studies) >= 10
    for study in studies:
        assert (results / study / "README.md").is_file(), study
        assert f"]({study}/README.md)" in index, f"docs/results/README.md does not index {study}"
    assert not [p.name for p in results.iterdir() if p.is_file() and p.name != "README.md"]
