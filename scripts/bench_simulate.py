"""Benchmark SimTown generation: scans/s for a built-in sequence, per LiDAR preset, with the sweeping sensor
(the default) and with instantaneous scans (--no-motion-distortion), measured in the same run, and their ratio
(target: >= 30 scans/s for hdl64 at 1024 azimuth steps with the sweep, writing included).

    .venv/bin/python scripts/bench_simulate.py [--seq 05] [--frames 200] [--sensor hdl64 vlp16]

Prints a table: the one-off set-up (town, route, traffic, static scene), then the steady frame rate of the
whole generator (movable objects, two ray casts, noise, writing the scan, its static counterpart and their
labels) with its CPU time per scan (all threads), and of the sensor alone (the static cast and noise, nothing
written). Generates into a temporary folder that is removed afterwards. The machine's load average is
printed too: on a shared machine scans/s falls with it, the CPU time per scan does not.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from simtown.catalogue import builtin_config
from simtown.generator import generate_sequence
from simtown.lidar import Lidar
from simtown.town import generate_town


def bench(seq: str, sensor: str, frames: int, motion_distortion: bool) -> dict[str, float]:
    config = builtin_config(
        seq, sensor=sensor, frames=frames, static_run=False, motion_distortion=motion_distortion
    )
    stamps: list[tuple[float, float]] = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as root:
        generate_sequence(
            config, root, lambda *report: stamps.append((time.perf_counter(), time.process_time()))
        )
    total = time.perf_counter() - start
    steady = (len(stamps) - 1) / (stamps[-1][0] - stamps[0][0])
    cpu_ms = 1000 * (stamps[-1][1] - stamps[0][1]) / (len(stamps) - 1)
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
    return {
        "setup_s": stamps[0][0] - start,
        "scans_per_s": steady,
        "cpu_ms": cpu_ms,
        "cast_per_s": cast_only,
        "total_s": total,
    }


def main() -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=fmt)
    parser.add_argument("--seq", default="05", help="built-in SimTown id (default 05)")
    parser.add_argument("--frames", type=int, default=200, help="frames to generate per preset (default 200)")
    parser.add_argument("--sensor", nargs="+", default=["hdl64", "vlp16"], help="presets (default both)")
    args = parser.parse_args()
    table = Table(title=f"SimTown {args.seq}: generation speed ({args.frames} frames)")
    cols = (
        "sensor",
        "sweep",
        "rays/scan",
        "set-up (s)",
        "scans/s (all)",
        "CPU ms/scan (all)",
        "scans/s (cast only)",
        "time (s)",
        "sweep / instantaneous",
    )
    for col in cols:
        table.add_column(col, justify="right")
    for sensor in args.sensor:
        cfg = builtin_config(args.seq, sensor=sensor).sensor
        results = {sweep: bench(args.seq, sensor, args.frames, sweep) for sweep in (True, False)}
        for sweep, r in results.items():
            ratio = r["scans_per_s"] / results[False]["scans_per_s"]
            table.add_row(
                sensor,
                "yes" if sweep else "no",
                f"{len(cfg.elevations_deg) * cfg.azimuth_steps:,}",
                f"{r['setup_s']:.1f}",
                f"{r['scans_per_s']:.1f}",
                f"{r['cpu_ms']:.0f}",
                f"{r['cast_per_s']:.1f}",
                f"{r['total_s']:.1f}",
                f"{ratio:.2f}x" if sweep else "",
            )
    Console().print(table)
    load = os.getloadavg()[0]
    print(
        f"{os.cpu_count()} CPUs, load average {load:.1f} (other processes share them: scans/s falls with it)"
    )


if __name__ == "__main__":
    main()
