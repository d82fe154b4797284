"""Moved: slameval.scoring.reconstruction_error (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "slameval.scoring.reconstruction_error")
