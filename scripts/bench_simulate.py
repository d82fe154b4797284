"""Benchmark SimTown generation: scans/s for a built-in sequence, per LiDAR preset (target: >= 30 scans/s
for hdl64 at 1024 azimuth steps, writing included).

    .venv/bin/python scripts/bench_simulate.py [--seq 05] [--frames 200] [--sensor hdl64 vlp16]

Prints a table: the one-off set-up (town, route, traffic, static scene), then the steady frame rate of the
whole generator (movable objects, two ray casts, noise, writing the scan, its static counterpart and their
labels) and of the sensor alone (the casts and noise, nothing written), and the projected time for the whole
sequence. Generates into a temporary folder that is removed afterwards.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from slameval.data.lidar import Lidar
from slameval.data.simtown import builtin_config, generate_sequence
from slameval.data.town import generate_town


def bench(seq: str, sensor: str, frames: int) -> dict[str, float]:
    config = builtin_config(seq, sensor=sensor, frames=frames, static_run=False)
    stamps: list[float] = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as root:
        generate_sequence(config, root, lambda done, total: stamps.append(time.perf_counter()))
    total = time.perf_counter() - start
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    town = generate_town(config.style, config.seed)
    lidar = Lidar(config.sensor, town.static)
    pose = np.eye(4)
    pose[:2, 3] = town.nodes[len(town.nodes) // 2] + 3.0
    pose[2, 3] = town.terrain.base_height(pose[:2, 3])[0] + config.sensor.mount_height_m
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(20):
        lidar.scan(pose, None, rng)
    cast_only = 20 / (time.perf_counter() - t0)
    return {"setup_s": stamps[0] - start, "scans_per_s": steady, "cast_per_s": cast_only, "total_s": total}


def main() -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=fmt)
    parser.add_argument("--seq", default="05", help="built-in SimTown id (default 05)")
    parser.add_argument("--frames", type=int, default=200, help="frames to generate per preset (default 200)")
    parser.add_argument("--sensor", nargs="+", default=["hdl64", "vlp16"], help="presets (default both)")
    args = parser.parse_args()
    table = Table(title=f"SimTown {args.seq}: generation speed ({args.frames} frames)")
    for col in ("sensor", "rays/scan", "set-up (s)", "scans/s (all)", "scans/s (cast only)", "time (s)"):
        table.add_column(col, justify="right")
    for sensor in args.sensor:
        cfg = builtin_config(args.seq, sensor=sensor).sensor
        r = bench(args.seq, sensor, args.frames)
        table.add_row(
            sensor, f"{len(cfg.elevations_deg) * cfg.azimuth_steps:,}", f"{r['setup_s']:.1f}",
            f"{r['scans_per_s']:.1f}", f"{r['cast_per_s']:.1f}", f"{r['total_s']:.1f}",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
