"""The comparison as text: compare.md's Markdown table (mean ± sd per cell, the ratio and difference
intervals, the verdicts), the note on N and the method below it, and the runs that failed."""

from __future__ import annotations

from collections.abc import Sequence

from slameval.grids.cells import AVERAGED, REFERENCE_LABEL, CompareCell
from slameval.grids.paired_stats import Spread, method_text
from slameval.grids.rows import CompareRow, failure_text

_WRONG_AFTER = list(AVERAGED).index("loop_closures") + 1  # the Markdown table's wrong-closures column


def mean_sd_text(value: Spread | None, digits: int) -> str:
    """'mean ± sd' with `digits` decimals ('mean' for one trial, '-' for no value)."""
    if value is None:
        return "-"
    if value.sd is None:
        return f"{value.mean:.{digits}f}"
    return f"{value.mean:.{digits}f} ± {value.sd:.{digits}f}"


def interval_text(estimate: float, interval: tuple[float, float] | None, fmt: str) -> str:
    """'estimate [low, high]' in format `fmt` (the estimate alone without an interval)."""
    text = format(estimate, fmt)
    return text if interval is None else f"{text} [{format(interval[0], fmt)}, {format(interval[1], fmt)}]"


def table_note(cells: Sequence[CompareCell]) -> str:
    """What the table's numbers are: N and the seeds, mean ± sd, the comparison method and verdict rule."""
    seeds = sorted({tuple(c.traffic_seeds) for c in cells if c.traffic_seeds is not None})
    if seeds:
        trials = "; ".join(f"N = {len(s)} traffic seeds ({' '.join(map(str, s))})" for s in seeds)
        spread_text = "cells: mean ± sample sd over the seeds; closures: mean, wrong: total"
    else:
        trials = "N = 1: one run per cell (no traffic seeds, so no interval; give --traffic-seeds or --seeds)"
        spread_text = "cells: the run's values"
    return f"{trials}; {spread_text}. Against {REFERENCE_LABEL}: {method_text()}."


def markdown_table(cells: Sequence[CompareCell], rows: Sequence[CompareRow] = ()) -> str:
    """The cells as a GitHub-flavoured Markdown table (numbers right-aligned, '-' for no value), the note
    below it (table_note) and, when trials among `rows` failed, the list of them with their errors."""
    averaged = [h for h, _ in AVERAGED.values()]
    headers = ["seq", "backend", "preprocessor", "N", *averaged[:_WRONG_AFTER], "wrong"]
    headers += averaged[_WRONG_AFTER:]
    headers += [
        f"ATE ratio vs {REFERENCE_LABEL} [95% CI]",
        "ATE diff. (m) [95% CI]",
        "Wilcoxon p",
        "verdict",
    ]
    left = {0, 1, 2, len(headers) - 1}  # seq, backend, preprocessor, verdict
    aligns = [":---" if i in left else "---:" for i in range(len(headers))]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(aligns) + "|"]
    for cell in cells:
        paired = cell.versus_reference
        values = [mean_sd_text(cell.values[field], digits) for field, (_, digits) in AVERAGED.items()]
        compared = ["-", "-", "-"]
        if paired is not None:
            compared = [
                interval_text(paired.ratio, paired.ratio_ci, ".3f"),
                interval_text(paired.difference, paired.difference_ci, "+.3f"),
                f"{paired.wilcoxon_p:.3g}",
            ]
        wrong = "-" if cell.wrong_closures is None else str(cell.wrong_closures)
        row = [cell.sequence, cell.backend, cell.label, str(cell.n), *values[:_WRONG_AFTER], wrong]
        row += values[_WRONG_AFTER:]
        row += [*compared, cell.verdict]
        lines.append("| " + " | ".join(row) + " |")
    text = "\n".join(lines) + "\n\n" + table_note(cells) + "\n"
    failed = [f"- {failure_text(row)}\n" for row in rows if row.error is not None]
    if failed:
        text += f"\n**{len(failed)} of {len(rows)} runs failed** (a rerun recomputes them):\n\n"
        text += "".join(failed)
    return text
