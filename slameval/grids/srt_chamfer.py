"""The SRT sweep's x axis: the Chamfer distance a corruption puts between corrupted and clean scans, its
convention (squared nearest-neighbour distances in m², both directions added; dslr.metrics), and the
preprocessors' measured Chamfers read from a `dslr eval --json` report, drawn as marks."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from dslr.metrics import Reduction, chamfer_distance
from scanio.errors import InputError
from scanio.scan import Scan
from slameval.preprocess import PreprocessConfig, make_preprocessor


def chamfer_column(reduction: Reduction) -> str:
    """The CSV column of the Chamfer distance, naming its convention (squared distances, m^2)."""
    return f"chamfer_{reduction}_sq_m2"


def chamfer_label(reduction: Reduction) -> str:
    """The Chamfer convention in words, for axis labels and help texts."""
    how = "mean" if reduction == "mean" else "sum"
    return f"Chamfer distance, corrupted vs clean ({how} of squared NN distances, both directions added; m²)"


def marks_from_dslr_report(report: Any, source: str) -> dict[str, float]:
    """Method name -> mean Chamfer (m^2, convention "mean") from a `dslr eval --json` report's table.

    Those Chamfers are between reconstructed and static network-window points (see dslr.evaluate): the same
    convention as this sweep's default, on the window's cells instead of the raw points. `source` names the
    file in the InputError raised for a report without a table of chamfer_m2 values.
    """
    try:
        return {name: float(row["chamfer_m2"]) for name, row in report["table"].items()}
    except (KeyError, TypeError, AttributeError, ValueError):
        raise InputError(f"{source}: not a `dslr eval --json` report (no table of chamfer_m2)") from None


def mean_corruption_chamfer(
    scans: Iterable[Scan], preprocess: PreprocessConfig, reduction: Reduction
) -> float:
    """Mean over `scans` of chamfer_distance(corrupted points, clean points, reduction, squared), in m^2.

    The corruption is a fresh `make_preprocessor(preprocess)`, so its noise is drawn like a run's (same
    distribution and seed) but is not the very noise the run's frames got.
    """
    corrupt = make_preprocessor(preprocess)
    distances = [chamfer_distance(corrupt(scan).points, scan.points, reduction=reduction) for scan in scans]
    return float(np.mean(distances))
