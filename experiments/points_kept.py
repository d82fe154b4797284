"""How many points each DSLR-Seg composition returns on the scans of a KITTI-layout root (default: the five
real SemanticKITTI frames), with GT-Seg and with Model-Seg:

    .venv/bin/python experiments/points_kept.py --data ../shared/data/semantickitti-frames --seq 00 08
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scanio.kitti import KittiSequence
from slameval.preprocess import PreprocessConfig, make_preprocessor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/semantickitti-frames"))
    parser.add_argument("--seq", nargs="+", default=["00", "08"])
    args = parser.parse_args()
    print("| composition | seg | frame | input points | output points | kept % |")
    print("|:---|:---|:---|---:|---:|---:|")
    for composition in ("range-image", "full-resolution"):
        for seg in ("gt", "model"):
            config = PreprocessConfig(name="dslr-seg", seg=seg, composition=composition, sensor="hdl64")
            preprocessor = make_preprocessor(config)
            for seq in args.seq:
                sequence = KittiSequence(args.data, seq)
                for i, scan in enumerate(sequence):
                    kept = len(preprocessor(scan).points)
                    n = len(scan.points)
                    print(f"| {composition} | {seg} | {seq}/{i:06d} | {n} | {kept} | {100 * kept / n:.1f} |")


if __name__ == "__main__":
    main()
