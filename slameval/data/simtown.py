"""Moved: simtown.catalogue, simtown.drive and simtown.generator (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "simtown.catalogue", "simtown.drive", "simtown.generator")
