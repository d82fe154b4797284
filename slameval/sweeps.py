"""Deprecated alias: slameval.sweeps moved to slameval.grids.srt_sweep, slameval.grids.srt_chamfer,
slameval.grids.summary."""

from slameval.moved import moved_module

__getattr__ = moved_module(
    __name__, "slameval.grids.srt_sweep", "slameval.grids.srt_chamfer", "slameval.grids.summary"
)
