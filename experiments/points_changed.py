"""The share of each scan's points every cleaning preprocessor removes or replaces, on any scan source.

A point counts as kept when the preprocessor's output holds it unchanged (the same x, y, z, bit for bit);
the others were removed (detect-delete) or replaced by the network's reconstruction (dslr, dslr-seg). Prints
one Markdown row per source, preprocessor and segmentation: scans, mean input points, and the share changed
per scan (median, min, max); detect-delete's is the share the segmentation marks dynamic.

    .venv/bin/python experiments/points_changed.py ../shared/data/kitti-00-16:00 \\
        ../shared/data/kitti-raw-pcd-22/pcd [--seg model] [--every 1]

A source is a path the scan sources read (a KITTI root as ROOT:SEQ, a folder of scans, a bag); --seg gt needs
labels.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from slameval.data.sources import open_sequence
from slameval.preprocess import PreprocessConfig, make_preprocessor

PREPROCESSORS = ("detect-delete", "dslr", "dslr-seg")


def changed_share(points_in: np.ndarray, points_out: np.ndarray) -> float:
    """The share of the input points (N, 3) not found unchanged among the output points (M, 3)."""
    as_rows = lambda p: np.ascontiguousarray(p[:, :3], dtype=np.float32).view("V12").ravel()  # noqa: E731
    return float(1.0 - np.isin(as_rows(points_in), as_rows(points_out)).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sources", nargs="+", help="scan sources: a folder or bag, or ROOT:SEQ for KITTI")
    parser.add_argument(
        "--seg", default="model", choices=("gt", "model"), help="segmentation (default: model)"
    )
    parser.add_argument("--every", type=int, default=1, help="use every N-th scan (default 1)")
    args = parser.parse_args()
    print("| source | preprocessor | seg | scans | points in (mean) | changed % median (min-max) |")
    print("|:---|:---|:---|---:|---:|---:|")
    for source in args.sources:
        path, _, seq = source.partition(":")
        sequence = open_sequence(seq or "00", Path(path))
        scans = [sequence[i] for i in range(0, len(sequence), args.every)]
        for name in PREPROCESSORS:
            config = PreprocessConfig(name=name, seg=args.seg, sensor=sequence.sensor_preset)
            preprocessor = make_preprocessor(config)
            shares = np.array([changed_share(s.points, preprocessor(s).points) for s in scans])
            points = np.mean([len(s.points) for s in scans])
            print(
                f"| {source} | {name} | {args.seg} | {len(scans)} | {points:,.0f} | "
                f"{100 * np.median(shares):.2f} ({100 * shares.min():.2f}-{100 * shares.max():.2f}) |"
            )


if __name__ == "__main__":
    main()
