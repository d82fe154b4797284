"""Moved: slameval.single_run.trajectory_files (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.single_run.trajectory_files")
