"""Moved: slameval.scoring.cleaned_map (this alias warns DeprecationWarning)."""

from slameval.moved import forward

__getattr__ = forward(__name__, "slameval.scoring.cleaned_map")
