"""Benchmark the dslr data path on real KITTI scans: range images, Chamfer / EMD, LQI scoring.

Prints one table row per step: median milliseconds per scan over the scans and the numbers each step gives
(rings found, occupied cells, round-trip Chamfer distance in the per-point mean convention, m^2).

    .venv/bin/python scripts/bench_range_image.py [--data ../shared/data/kitti-00-head] [--threads 1]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from dslr.lqi import LQIConfig, LQINet, lqi_score
from dslr.metrics import chamfer_distance, earth_movers_distance
from dslr.range_image import (
    RangeImageConfig,
    fill_holes,
    infer_rings,
    network_window,
    normalise,
    to_points,
    to_range_image,
)

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "kitti-00-head"


def timed(step: Callable[[], object], repeats: int = 3) -> tuple[float, object]:
    """Median wall time in milliseconds over `repeats` calls, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = step()
        times.append(1000 * (time.perf_counter() - start))
    return float(np.median(times)), result


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--data", type=Path, default=DEFAULT_DATA, help="KITTI-layout root (default: %(default)s)"
    )
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    paths = sorted((args.data / "sequences" / "00" / "velodyne").glob("*.bin"))
    if not paths:
        raise SystemExit(f"{args.data}: no sequences/00/velodyne/*.bin")
    config = RangeImageConfig()
    model = LQINet(LQIConfig(threads=args.threads))
    rows: dict[str, list[float]] = {}
    notes: dict[str, list[float]] = {}

    def record(name: str, ms: float, note: float) -> None:
        rows.setdefault(name, []).append(ms)
        notes.setdefault(name, []).append(note)

    for path in paths:
        points = np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3]
        ms, rings = timed(lambda p=points: infer_rings(p, config))
        record("infer_rings (point order)", ms, float(rings.max() + 1))
        ms, (grid, mask) = timed(lambda p=points, r=rings: to_range_image(p, r, config))
        record("to_range_image 64 x 512", ms, float(mask.sum()))
        window, window_mask = network_window(grid, mask, config)
        ms, filled = timed(lambda w=window, m=window_mask: fill_holes(w, m))
        record("fill_holes 40 x 512", ms, float((~window_mask).sum()))
        ms, image = timed(lambda f=filled: normalise(f, config))
        record("normalise", ms, float(np.abs(image).max()))
        cells = to_points(grid, mask)
        ms, chamfer = timed(lambda p=points, c=cells: chamfer_distance(p, c, reduction="mean"))
        record("chamfer raw vs cells (m^2)", ms, chamfer)
        ms, emd = timed(lambda p=points, c=cells: earth_movers_distance(p, c, reduction="mean"), repeats=1)
        record("EMD n=1024 (m per point)", ms, emd)
        ms, score = timed(lambda i=image: lqi_score(model, i[None]))
        record("LQI score, untrained net", ms, float(score[0]))

    print(f"{len(paths)} scans from {args.data}, torch threads {args.threads}")
    print(f"{'step':<30} {'ms/scan':>9} {'value (mean)':>14}")
    for name, times in rows.items():
        print(f"{name:<30} {np.median(times):>9.1f} {np.mean(notes[name]):>14.4g}")


if __name__ == "__main__":
    main()
