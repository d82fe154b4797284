"""The `slameval` command line: one module per command, all registered on one typer app."""

from slameval.cli.app import app, main

__all__ = ["app", "main"]
