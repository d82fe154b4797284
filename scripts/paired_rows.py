"""Paired comparison of any two rows of `slameval compare` tables (not only against Pure-Dynamic).

    .venv/bin/python scripts/paired_rows.py runs/a/compare-runs.csv runs/b/compare-runs.csv \
        --candidate "DSLR-Seg (GT-Seg)" --candidate-run full-resolution \
        --reference "DSLR-Seg (GT-Seg)" --reference-run range-image

Reads the per-run CSVs (compare-runs.csv) named, pairs the candidate's and the reference's runs by
sequence and traffic seed, and prints per sequence and over all pairs the ATE ratio (geometric mean) and
difference with their 95 % percentile-bootstrap intervals, the Wilcoxon signed-rank p and the verdict,
with the rule `slameval compare` uses (slameval.grids.paired_stats).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from slameval.grids.paired_stats import method_text, paired_comparison


def read_runs(paths: list[Path], label: str, run: str) -> dict[tuple[str, str], float]:
    """(base sequence, traffic seed) -> ATE (m) of the scored runs in the CSVs whose label is `label` and
    whose run name contains `run` (later files win)."""
    runs = {}
    for path in paths:
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                if row.get("ate_m") and row["label"] == label and run in row["run"]:
                    seed = row["traffic_seed"]
                    seq = row["sequence"].removesuffix(f"-t{seed}") if seed else row["sequence"]
                    runs[(seq, seed)] = float(row["ate_m"])
    return runs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("csv", nargs="+", type=Path, help="compare-runs.csv files")
    parser.add_argument("--candidate", required=True, help="row label, as in the table")
    parser.add_argument("--candidate-run", default="", help="text the candidate's run names contain")
    parser.add_argument("--reference", required=True, help="row label, as in the table")
    parser.add_argument("--reference-run", default="", help="text the reference's run names contain")
    args = parser.parse_args()
    candidate = read_runs(args.csv, args.candidate, args.candidate_run)
    reference = read_runs(args.csv, args.reference, args.reference_run)
    pairs: dict[str, list[tuple[float, float]]] = {}
    for (seq, seed), ate in sorted(candidate.items()):
        if (seq, seed) in reference:
            pairs.setdefault(seq, []).append((ate, reference[(seq, seed)]))
    if not pairs:
        print(
            f"no runs of both {args.candidate!r} and {args.reference!r} on one sequence and seed",
            file=sys.stderr,
        )
        return 2
    print(f"{args.candidate} {args.candidate_run} against {args.reference} {args.reference_run}")
    columns = ["seq", "N", "ATE candidate (m)", "ATE reference (m)", "ratio [95% CI]", "diff. (m) [95% CI]"]
    print("| " + " | ".join([*columns, "Wilcoxon p", "verdict"]) + " |")
    print("|:---|---:|---:|---:|---:|---:|---:|:---|")
    groups = {**pairs, **({"all": [p for ps in pairs.values() for p in ps]} if len(pairs) > 1 else {})}
    for seq, ps in groups.items():
        cand, ref = [p[0] for p in ps], [p[1] for p in ps]
        c = paired_comparison(cand, ref)
        ratio_ci = "" if c.ratio_ci is None else f" [{c.ratio_ci[0]:.3f}, {c.ratio_ci[1]:.3f}]"
        diff_ci = (
            "" if c.difference_ci is None else f" [{c.difference_ci[0]:+.4f}, {c.difference_ci[1]:+.4f}]"
        )
        print(
            f"| {seq} | {c.n} | {sum(cand) / len(cand):.4f} | {sum(ref) / len(ref):.4f} | "
            f"{c.ratio:.3f}{ratio_ci} | {c.difference:+.4f}{diff_ci} | {c.wilcoxon_p:.3g} | {c.verdict} |"
        )
    print()
    print(method_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
