"""The typer app of the `dslr` command line, and the entry point that turns bad input into one line on
stderr and exit code 2."""

from __future__ import annotations

import logging
import sys
from typing import Annotated

import typer

from configtree import ConfigError
from configtree.flags import version_option
from dslr import __version__
from dslr.cli.options import OptionError
from dslr.infer import WeightsError
from dslr.lqi import LQIError
from dslr.range_image import RangeImageError
from scanio.errors import InputError

app = typer.Typer(
    name="dslr",
    help="Train and evaluate the DSLR models (autoencoder, pair discriminator, U-Net, LQI).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root(version: Annotated[bool, version_option(f"dslr {__version__}")] = False) -> None:
    pass


def main() -> None:
    """Console-script entry point: bad input (a missing, unreadable or malformed file, an output that cannot
    be written) is one line on stderr naming the file, and exit code 2; a warning is one line too."""
    logging.basicConfig(format="dslr: warning: %(message)s", level=logging.WARNING)
    try:
        app()
    except (InputError, WeightsError, RangeImageError, LQIError, OptionError, ConfigError) as err:
        _fail(str(err))
    except OSError as err:  # reading the data or writing an output went wrong during the work
        _fail(f"{err.filename}: {err.strerror}" if err.filename else str(err))


def _fail(message: str) -> None:
    print(f"dslr: error: {message}", file=sys.stderr)
    sys.exit(2)
