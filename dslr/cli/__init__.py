"""The `dslr` command line: one module per command (train, eval, eval-seg, export), all registered on one
typer app (dslr.cli.app), their shared options and rules in dslr.cli.options."""

import importlib

from dslr.cli.app import app, main

# Each module registers its command on `app` when imported, in the order `dslr --help` lists them.
COMMAND_MODULES = ("dslr.cli.train", "dslr.cli.eval", "dslr.cli.eval_seg", "dslr.cli.export")
for _module in COMMAND_MODULES:
    importlib.import_module(_module)

__all__ = ["app", "main"]
