"""The one summary of a grid's trials, shared by compare and the sweeps: each score's mean and sd over the
trials, a compare cell from its trials and the reference's (slameval.grids.paired_stats), and where a curve
of means first crosses a threshold."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from pydantic import BaseModel

from slameval.grids.cells import AVERAGED, REFERENCE_LABEL, REFERENCE_VERDICT, CompareCell
from slameval.grids.paired_stats import Spread, paired_comparison, spread
from slameval.grids.rows import CompareRow


def field_spreads(trials: Sequence[BaseModel], fields: Iterable[str]) -> dict[str, Spread | None]:
    """Each field's mean and sample sd over `trials` (None where a trial has no value)."""
    spreads = {}
    for field in fields:
        values = [getattr(t, field) for t in trials]
        spreads[field] = None if any(v is None for v in values) else spread([float(v) for v in values])
    return spreads


def summarise(
    sequence: str,
    seeds: Sequence[int] | None,
    trials: Sequence[CompareRow],
    reference: Sequence[CompareRow] | None,
) -> CompareCell:
    """A cell from its trials (in seed order; its traffic_seeds are theirs) and the reference's trials on the
    same seeds (None: this is the reference). A cell with a failed trial has no scores (its sequence's S% /
    SD% / MD% stay) and the verdict "failed (K of N runs)"; one whose reference failed is not compared."""
    failed = sum(t.error is not None for t in trials)
    wrong = [t.wrong_closures for t in trials]
    ate = [t.ate_m for t in trials]
    paired = None
    reference_failed = reference is not None and any(r.error is not None for r in reference)
    if reference is not None and not failed and not reference_failed:
        reference_ate = [r.ate_m for r in reference]
        if None not in ate and None not in reference_ate:
            paired = paired_comparison(ate, reference_ate)  # type: ignore[arg-type]
    if failed:
        decided = f"failed ({failed} of {len(trials)} runs)"
    elif reference is None:
        decided = REFERENCE_VERDICT
    elif reference_failed:
        decided = f"no decision ({REFERENCE_LABEL} failed)"
    elif paired is None:
        decided = "no decision (no ground truth)"
    else:
        decided = paired.verdict
    ran = [t for t in trials if t.run]
    return CompareCell(
        sequence=sequence,
        backend=trials[0].backend,
        run=ran[0].run if ran else "",
        label=trials[0].label,
        traffic_seeds=None if seeds is None else [t.traffic_seed for t in trials],  # type: ignore[misc]
        frames=ran[0].frames if ran else None,
        values=field_spreads(trials, AVERAGED),
        wrong_closures=None if None in wrong else sum(wrong),  # type: ignore[arg-type]
        versus_reference=paired,
        verdict=decided,
    )


def first_crossing(x: Sequence[float], y: Sequence[float], threshold: float) -> float | None:
    """The x at which y first exceeds `threshold`, walking the points in the order given.

    Linear interpolation between the last point at or below the threshold and the first one above it;
    x[0] if the first point is already above; None if no point is above.
    """
    for i, (xi, yi) in enumerate(zip(x, y, strict=True)):
        if yi > threshold:
            if i == 0:
                return float(xi)
            x0, y0 = x[i - 1], y[i - 1]
            return float(x0 + (threshold - y0) * (xi - x0) / (yi - y0))
    return None
