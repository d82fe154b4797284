"""DSLR / DSLR-Seg inference speed per scan on this CPU; prints a table (target: DSLR <= 15 ms per scan).

Usage: .venv/bin/python scripts/bench_dslr.py [--scan PATH.bin] [--repeats N]

Times, per scan, the networks alone on a (1, 3, 40, 512) image (DSLR autoencoder; DSLR-Seg = U-Net +
autoencoder + composition) and the whole path from points to points (ring inference, range image, hole
filling, networks, back to points), with 1 and 2 torch threads. Uses the shipped weights (dslr/weights/);
without them, networks of the shipped configuration with random weights (the speed is the same). The scan is
a KITTI frame from ../shared/data/kitti-00-head when present, else a synthetic 64-beam wall.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from dslr.infer import (
    WEIGHTS_DIR,
    WindowImage,
    compose,
    load_model,
    reconstruct_image,
    segment_image,
    window_image,
)
from dslr.models import Autoencoder, UNet
from dslr.range_image import RangeImageConfig, denormalise
from dslr.train import TrainConfig

KITTI_HEAD = Path(__file__).resolve().parents[2] / "shared/data/kitti-00-head"
KITTI_SCAN = KITTI_HEAD / "sequences/00/velodyne/000000.bin"


def _networks() -> tuple[torch.nn.Module, torch.nn.Module, str]:
    if (WEIGHTS_DIR / "dslr.pt").exists() and (WEIGHTS_DIR / "seg.pt").exists():
        return load_model("dslr"), load_model("seg"), "shipped weights"
    config = TrainConfig()
    return Autoencoder(config.autoencoder).eval(), UNet(config.unet).eval(), "random weights, shipped config"


def _scan(path: Path | None) -> tuple[np.ndarray, str]:
    path = path or KITTI_SCAN
    if path.exists():
        return np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3], str(path.name)
    elevation = np.radians(RangeImageConfig.for_sensor("hdl64").elevations_deg())[:, None]
    azimuth = np.linspace(-np.pi, np.pi, 1024, endpoint=False)[None, :]
    ones = np.ones_like(elevation * azimuth)
    xyz = np.stack([20 * np.cos(azimuth) * ones, 20 * np.sin(azimuth) * ones, 20 * np.tan(elevation) * ones])
    return xyz.reshape(3, -1).T.astype(np.float32), "synthetic wall"


def _ms(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scan", type=Path, default=None, help="a KITTI .bin (default: KITTI 00 frame 0)")
    parser.add_argument("--repeats", type=int, default=30, help="timed runs per row")
    args = parser.parse_args()
    ae, unet, source = _networks()
    points, scan_name = _scan(args.scan)
    config = RangeImageConfig.for_sensor("hdl64")
    win = window_image(points, None, config)

    def dslr_points() -> np.ndarray:
        w = window_image(points, None, config)
        return denormalise(reconstruct_image(ae, w.image)[0].numpy(), config)[w.valid]

    def seg_points() -> np.ndarray:
        w: WindowImage = window_image(points, None, config)
        out = compose(reconstruct_image(ae, w.image), w.image, segment_image(unet, w.image))
        return denormalise(out[0].numpy(), config)[w.valid]

    rows = [
        ("range image (points -> 40 x 512 window)", lambda: window_image(points, None, config)),
        ("DSLR network (1 x 3 x 40 x 512)", lambda: reconstruct_image(ae, win.image)),
        (
            "DSLR-Seg networks (U-Net + DSLR + compose)",
            lambda: compose(reconstruct_image(ae, win.image), win.image, segment_image(unet, win.image)),
        ),
        ("DSLR points -> points", dslr_points),
        ("DSLR-Seg points -> points", seg_points),
    ]
    table = Table(title=f"DSLR inference per scan ({scan_name}, {len(points)} points; {source})")
    table.add_column("step")
    for threads in (1, 2):
        table.add_column(f"ms, {threads} thread{'s' * (threads > 1)}", justify="right")
    results = {}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        for name, fn in rows:
            results[name, threads] = _ms(fn, args.repeats)
    for name, _ in rows:
        table.add_row(name, *(f"{results[name, t]:.1f}" for t in (1, 2)))
    Console().print(table)
    Console().print("target: DSLR <= 15 ms per scan (paper: 11 ms on a GTX 1080Ti)")


if __name__ == "__main__":
    main()
