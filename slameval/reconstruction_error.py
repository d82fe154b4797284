"""Moved: slameval.scoring.reconstruction_error (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "slameval.scoring.reconstruction_error")
