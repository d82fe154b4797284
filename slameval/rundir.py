"""Moved: slameval.single_run.rundir (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.single_run.rundir")
