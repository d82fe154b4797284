"""Deprecated alias: slameval.comparison moved to slameval.grids (compare, cells, rows, summary, trials,
grid, compare_table, compare_figures)."""

from slameval.moved import moved_module

__getattr__ = moved_module(
    __name__,
    *(
        f"slameval.grids.{name}"
        for name in (
            "compare",
            "cells",
            "rows",
            "summary",
            "trials",
            "grid",
            "compare_table",
            "compare_figures",
        )
    ),
)
