"""`slameval config dump`: the full default config tree of a command as YAML, each field under its help."""

from __future__ import annotations

from typing import Annotated, Literal

import typer
from pydantic import BaseModel

from configtree import TreeSources, build_tree, dump_yaml
from scanio.errors import InputError
from slameval.cli.app import app
from slameval.cli.options import SlamevalCommand
from slameval.grids.compare import CompareConfig
from slameval.grids.dynamism_sweep import DynamismSweepConfig
from slameval.grids.srt_sweep import SweepConfig
from slameval.report import ReportConfig
from slameval.single_run.config import RunConfig

TREES: dict[str, type[BaseModel]] = {
    "run": RunConfig,
    "compare": CompareConfig,
    "srt-sweep": SweepConfig,
    "dynamism-sweep": DynamismSweepConfig,
    "report": ReportConfig,
}
# Where --preproc goes in each tree: one name (run) or a list of names.
PREPROC_FIELDS: dict[str, str] = {
    "run": "preprocess.name",
    "compare": "preprocessors",
    "dynamism-sweep": "preprocessors",
}

config_app = typer.Typer(help="Config trees: what `--config FILE` reads.", no_args_is_help=True)
app.add_typer(config_app, name="config")


@config_app.command(cls=SlamevalCommand)
def dump(
    command: Annotated[
        Literal["run", "compare", "srt-sweep", "dynamism-sweep", "report"],
        typer.Argument(help="The command whose config tree to write."),
    ] = "run",
    preproc: Annotated[
        list[str] | None,
        typer.Option(
            "--preproc", "-p", help="Preprocessor(s) of the tree (run: one name).", show_default=False
        ),
    ] = None,
    set_fields: Annotated[
        list[str] | None,
        typer.Option("--set", help="PATH=VALUE, several space-separated: fields to set.", show_default=False),
    ] = None,
) -> None:
    """Write COMMAND's full config tree with its defaults to stdout as YAML, each field under its help
    (`slameval config dump > run.yaml; slameval run --config run.yaml` runs the defaults)."""
    flags = []
    if preproc:
        if command not in PREPROC_FIELDS or command == "run" and len(preproc) > 1:
            takes = "one preprocessor name" if command == "run" else "no preprocessor names"
            raise InputError(f"--preproc {' '.join(preproc)}: `{command}` takes {takes}")
        value = preproc[0] if command == "run" else list(preproc)
        flags.append((f"--preproc {' '.join(preproc)}", PREPROC_FIELDS[command], value))
    tree = build_tree(TREES[command], TreeSources(flags=flags, sets=list(set_fields or [])))
    print(dump_yaml(tree), end="")
