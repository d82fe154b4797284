"""Moved: simtown.lidar (this alias warns DeprecationWarning)."""

from slameval.moved import moved_module

__getattr__ = moved_module(__name__, "simtown.lidar")
