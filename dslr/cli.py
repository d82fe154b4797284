"""The `dslr` command line: train the models, evaluate reconstruction."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="dslr",
    help="Train and evaluate the DSLR models (autoencoder, pair discriminator, U-Net, LQI).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def main() -> None:
    """Console-script entry point."""
    app()
