"""Paired comparison of any two rows of `slameval compare` tables (not only against Pure-Dynamic).

    .venv/bin/python scripts/paired_rows.py runs/seeded-slam/compare-runs.csv runs/other/compare-runs.csv \
        --candidate "DSLR-Seg (GT-Seg), full-resolution" --reference "DSLR-Seg (GT-Seg)"

Reads the per-run CSVs (compare-runs.csv) named, pairs the candidate's and the reference's runs by
sequence and traffic seed, and prints per sequence and over all pairs the ATE ratio (geometric mean) and
difference with their 95 % percentile-bootstrap intervals, the Wilcoxon signed-rank p and the verdict,
with the rule `slameval compare` uses (slameval.paired_stats).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from slameval.paired_stats import method_text, paired_comparison


def read_runs(paths: list[Path]) -> dict[tuple[str, str, str], float]:
    """(label, base sequence, traffic seed) -> ATE (m) of every scored run in the CSVs (later files win)."""
    runs = {}
    for path in paths:
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                if row.get("ate_m"):
                    seed = row["traffic_seed"]
                    seq = row["sequence"].removesuffix(f"-t{seed}") if seed else row["sequence"]
                    runs[(row["label"], seq, seed)] = float(row["ate_m"])
    return runs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("csv", nargs="+", type=Path, help="compare-runs.csv files")
    parser.add_argument("--candidate", required=True, help="row label, as in the table")
    parser.add_argument("--reference", required=True, help="row label, as in the table")
    args = parser.parse_args()
    runs = read_runs(args.csv)
    pairs: dict[str, list[tuple[float, float]]] = {}
    for (label, seq, seed), ate in sorted(runs.items()):
        if label == args.candidate and (args.reference, seq, seed) in runs:
            pairs.setdefault(seq, []).append((ate, runs[(args.reference, seq, seed)]))
    if not pairs:
        print(
            f"no runs of both {args.candidate!r} and {args.reference!r} on one sequence and seed",
            file=sys.stderr,
        )
        return 2
    print(f"{args.candidate} against {args.reference}")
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
