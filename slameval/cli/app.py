"""The typer app and the entry point that turns InputError, ConfigError (and OSError) into one line on stderr,
exit 2, failed runs of a grid (CellsFailed) into their list, exit 1, and a Ctrl-C into one line, exit 130."""

from __future__ import annotations

import importlib
import shlex
import sys
from typing import Annotated

import typer

from configtree import ConfigError
from configtree.flags import version_option
from scanio.errors import InputError
from slameval.executors import CellsFailed
from slameval.slam.backend import BackendFailure
from slameval.version import __version__

app = typer.Typer(
    name="slameval",
    help="Evaluate LiDAR SLAM (KISS-ICP + GTSAM loop closure) on scans cleaned of dynamic objects.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root(version: Annotated[bool, version_option(f"slameval {__version__}")] = False) -> None:
    # A callback keeps `slameval COMMAND` a command group even while only one command is registered.
    pass


# Each module registers its command(s) on `app` when imported; add a new command module here.
COMMAND_MODULES: tuple[str, ...] = (
    "slameval.cli.info",
    "slameval.cli.run",
    "slameval.cli.compare",
    "slameval.cli.simulate",
    "slameval.cli.sweep",
    "slameval.cli.dynamism_sweep",
    "slameval.cli.report",
    "slameval.cli.config",
)


def _register_commands() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(name)


def main() -> None:
    """Console-script entry point."""
    try:
        _register_commands()
        app()
    except (InputError, ConfigError) as err:
        print(f"slameval: error: {err}", file=sys.stderr)
        sys.exit(InputError.exit_code)
    except BackendFailure as err:  # the SLAM system failed, not the input: one line naming it and the frame
        print(f"slameval: error: {err}", file=sys.stderr)
        sys.exit(1)
    except CellsFailed as err:
        print("slameval: error: " + "\n".join(err.lines()), file=sys.stderr)
        sys.exit(CellsFailed.exit_code)
    except OSError as err:  # the machine, not the code: a full disk, a folder removed under a running job
        where = f"{err.filename}: " if err.filename else ""
        print(f"slameval: error: {where}{err.strerror or err}", file=sys.stderr)
        sys.exit(InputError.exit_code)
    except (KeyboardInterrupt, SystemExit) as done:  # typer ends a Ctrl-C with exit 130 and not a word
        if not interrupted(done):
            raise
        print(
            f"slameval: interrupted: `{shlex.join(['slameval', *sys.argv[1:]])}` stopped before it finished; "
            "nothing unfinished was published",
            file=sys.stderr,
        )
        sys.exit(130)


def interrupted(err: BaseException) -> bool:
    """Whether `err` was raised while handling a KeyboardInterrupt (Ctrl-C), directly or further down."""
    cause: BaseException | None = err
    while cause is not None and not isinstance(cause, KeyboardInterrupt):
        cause = cause.__cause__ or cause.__context__
    return cause is not None
