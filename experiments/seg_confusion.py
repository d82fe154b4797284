"""What the U-Net marks, class by class, on labelled scans: for each SemanticKITTI class, its points, the
share of them the U-Net marks dynamic, and its share of all marked points (so the false positives show as
the static classes it marks: vegetation, trunks, poles, buildings ...). Prints a Markdown table.

    .venv/bin/python experiments/seg_confusion.py --data ../shared/data/semantickitti-mini --seq 00 08 \\
        [--weights runs/seg-weights/seed0/seg.pt]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dslr.infer import segment
from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask, semantic_class
from slameval.data.class_colours import CLASS_COLOURS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/semantickitti-mini"))
    parser.add_argument("--seq", nargs="+", default=["00", "08"])
    parser.add_argument("--weights", type=Path, default=None, help="seg.pt (default: the shipped U-Net)")
    args = parser.parse_args()
    points: dict[int, int] = {}
    marked: dict[int, int] = {}
    movable_classes: set[int] = set()
    for seq in args.seq:
        sequence = KittiSequence(args.data, seq)
        for scan in sequence:
            found = segment(scan.points, None, sequence.sensor_preset, args.weights)
            classes = semantic_class(scan.labels)
            movable_classes |= set(np.unique(classes[dynamic_mask(scan.labels, "movable")]).tolist())
            for c, n in zip(*np.unique(classes, return_counts=True), strict=True):
                points[int(c)] = points.get(int(c), 0) + int(n)
            for c, n in zip(*np.unique(classes[found], return_counts=True), strict=True):
                marked[int(c)] = marked.get(int(c), 0) + int(n)
    total_marked = sum(marked.values())
    print(f"{total_marked:,} points marked\n")
    print("| class | movable | points | marked % of the class | share of all marked % |")
    print("|:---|:---|---:|---:|---:|")
    for c in sorted(points, key=lambda c: -marked.get(c, 0)):
        name = CLASS_COLOURS.get(c, (str(c),))[0]
        share = 100 * marked.get(c, 0) / max(total_marked, 1)
        print(
            f"| {name} ({c}) | {'yes' if c in movable_classes else ''} | {points[c]:,} | "
            f"{100 * marked.get(c, 0) / points[c]:.1f} | {share:.1f} |"
        )


if __name__ == "__main__":
    main()
