"""Moved: slameval.single_run (evaluate, config, results, naming, inputs, recorder); this alias warns
DeprecationWarning."""

from slameval.moved import moved_module

__getattr__ = moved_module(
    __name__,
    *(
        f"slameval.single_run.{name}"
        for name in ("evaluate", "config", "results", "naming", "inputs", "recorder")
    ),
)
