"""The command line's conventions, kiss-icp's where it has one: the data path as the positional DATA, the
same short names in every command, several values after a short name as after its long one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import click
import pytest
import typer
from typer.testing import CliRunner

from configtree import MultiValueCommand
from slameval.single_run.rundir import METRICS_FILE

# What each short name means, in every command that has it.
SHORT_NAMES = {
    "-s": "--seq",
    "-n": "--frames",
    "-p": "--preproc",
    "-o": "--out",
    "-c": "--config",
    "-d": "--dataset",
    "-t": "--topic",
}
DATA_COMMANDS = ("run", "compare", "srt-sweep", "dynamism-sweep", "info", "render", "simulate")


def commands(group: click.Group, prefix: str = "") -> dict[str, click.Command]:
    """Every command of `group` by its full name ("config dump")."""
    found: dict[str, click.Command] = {}
    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            found |= commands(command, f"{prefix}{name} ")
        else:
            found[prefix + name] = command
    return found


def all_commands() -> dict[str, click.Command]:
    from dslr.cli import app as dslr_app
    from slameval.cli.app import _register_commands, app

    _register_commands()
    found = commands(typer.main.get_command(app))
    return found | {f"dslr {n}": c for n, c in commands(typer.main.get_command(dslr_app)).items()}


def test_a_short_name_means_the_same_in_every_command() -> None:
    every = all_commands()
    assert {"run", "compare", "report", "config dump", "dslr train"} <= set(every)
    for name, command in every.items():
        options = [p for p in command.params if isinstance(p, click.Option)]
        names = [n for p in options for n in (*p.opts, *p.secondary_opts)]
        assert len(names) == len(set(names)), (name, names)  # no name taken twice
        for p in options:
            for short, long in SHORT_NAMES.items():
                assert (short in p.opts) == (long in p.opts), (name, p.opts)
    assert {"-s", "-n", "-p", "-o", "-c", "-d", "-t"} <= {n for p in every["run"].params for n in p.opts}
    assert "--n-scans" in next(p.opts for p in every["compare"].params if "-n" in p.opts)


def test_every_command_reading_a_data_root_takes_it_positionally() -> None:
    every = all_commands()
    for name in DATA_COMMANDS:
        (argument,) = [p for p in every[name].params if isinstance(p, click.Argument)]
        assert argument.metavar == "DATA", name


@pytest.mark.parametrize("command", DATA_COMMANDS)
def test_data_given_twice_is_refused_before_the_work(command: str, cli, tmp_path: Path) -> None:
    code, _, err = cli(command, str(tmp_path / "a"), "--data", str(tmp_path / "b"))
    assert code == 2 and err == "slameval: error: DATA and --data exclude each other; give one\n"
    assert list(tmp_path.iterdir()) == []


def test_run_data_is_run_with_data(cli, kitti_head: Path, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    code, _, err = cli("run", str(kitti_head), "-s", "00", "-n", "3", "--no-loop-closure", "-o", str(out))
    assert code in (0, None), err
    (run,) = (out / "00").iterdir()
    assert json.loads((run / METRICS_FILE).read_text())["frames"] == 3
    # the long names, --data and kiss-icp's --n-scans, make the same run: reused
    args = ["--data", str(kitti_head), "--seq", "00", "--n-scans", "3", "--no-loop-closure"]
    code, _, err = cli("run", *args, "--out", str(out))
    assert code in (0, None) and "reused the finished run" in err and list((out / "00").iterdir()) == [run]


def test_several_values_follow_a_short_name_as_they_follow_its_long_one() -> None:
    class Command(MultiValueCommand):
        multi_value_options = ("--seq",)

    app = typer.Typer()

    @app.command(cls=Command)
    def show(seq: Annotated[list[str], typer.Option("--seq", "-s")], frames: int = 0) -> None:
        print(" ".join(seq), frames)

    result = CliRunner().invoke(app, ["-s", "00", "05", "--frames", "3", "-s", "07"])
    assert result.exit_code == 0 and result.output == "00 05 07 3\n", result.output


def test_each_dslr_command_is_its_own_module_on_the_config_tree() -> None:
    """dslr.cli.<command>.py per command; every command takes --config FILE and --set PATH=VALUE."""
    every = {n: c for n, c in all_commands().items() if n.startswith("dslr ")}
    assert sorted(every) == ["dslr eval", "dslr eval-seg", "dslr export", "dslr train"]
    for name, command in every.items():
        assert command.callback.__module__ == "dslr.cli." + name.removeprefix("dslr ").replace("-", "_")
        assert {"--config", "--set"} <= {n for p in command.params for n in p.opts}, name
