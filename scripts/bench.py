"""slameval's speed on this machine in one run: prints a table with the ratios and writes JSON (--json).

    .venv/bin/python scripts/bench.py --seq 05 [--data ROOT] [--frames 200] [--scans 40]
        [--preproc pure-dynamic dslr-seg] [--simulate-frames 100] [--memory-frames 50 200] [--json PATH]

The sequence must exist in the data root (`slameval simulate --seq 05 --frames 200`; the default root is
$SLAMEVAL_DATA or the per-user cache). Every row gives a wall rate and the CPU time per item
(time.process_time: this process, all its threads), the number to compare when other jobs share the cores;
torch runs on one thread and KISS-ICP on its default one, so the CPU time is one core's.

- simulate:        SimTown generation of `--simulate-frames` hdl64 frames with the sweep, writing included
                   (bench_simulate.py compares presets and the instantaneous sensor);
- kiss-icp alone:  read each scan, `KissICP.register_frame`, nothing else;
- run <preproc>:   `slameval.single_run.evaluate` on the first `--frames` frames, all of `slameval run` but
                   the Chamfer scoring; its time against the first --preproc (goal: dslr-seg <= 1.3x
                   pure-dynamic; detect-delete:model, Detect & Delete with the U-Net, <= 1.5x: NAME:model
                   is a preprocessor with Model-Seg);
- networks:        the DSLR autoencoder (as the preprocessors load it, packed: dslr.packed; and the same
                   weights as the eager torch network, revision 2's, for the ratio) on one 40 x 512 window
                   image, the U-Net on the image of the rows it sees (every beam: 64 x 512), and the U-Net
                   on a scan (`dslr.infer.segment`: projection, network, a mark per point);
- preprocessors:   dslr-seg (GT-Seg, the default composition), dslr-seg (Model-Seg), dslr, detect-delete
                   (Model-Seg) and the points -> window-image projection alone, per scan on `--scans` scans
                   read beforehand (goal: dslr-seg GT-Seg <= 10 ms on one core); with `--data` a real KITTI
                   root (../shared/data/kitti-00-16 --seq 00), these are real 125k-point scans;
- chamfer:         `dslr.metrics.chamfer_distance` of a scan against its static counterpart;
- memory:          peak RSS and the tracemalloc peak of `run` on two lengths, each in a fresh process (flat:
                   scans are streamed), and this process's peak RSS;
- backends:        each odometry backend (bench_backends.py) on the first `--backend-frames` scans, read
                   beforehand: frames/s through slameval's interface and the pipeline's own, and their
                   ratio (goal: the wrapper <= 1.2x the pipeline's own time); `--backend-frames 0` skips it;
- grid speed-up:   bench_grid.py's grid (SimTown 05 and 00, `--grid-frames` frames each, x pure-dynamic,
                   detect-delete, dslr and dslr-seg: 8 runs) with 1 and with 2 local workers: wall times,
                   the speed-up, and whether the metrics agree (goal >= 1.8x on 2 cores); `--grid-frames 0`
                   skips it (bench_grid.py adds Ray).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import torch
from bench_backends import backend_rows
from bench_grid import PREPROCESSORS, grid_rows
from bench_simulate import bench as bench_simulate
from rich.console import Console
from rich.table import Table

from dslr.infer import load_model, reconstruct_image, segment, segment_image, window_image
from dslr.metrics import chamfer_distance
from dslr.range_image import RangeImageConfig
from scanio.atomic_files import atomic_file
from slameval.data.sources import open_sequence
from slameval.preprocess import PreprocessConfig, make_preprocessor
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.slam import SlamConfig
from slameval.slam.odometry import KissIcpOdometry


class Clock:
    """Wall time and process CPU time (all threads) since construction, seconds."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def elapsed(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall, time.process_time() - self.cpu


def row(items: int, wall: float, cpu: float) -> dict[str, float]:
    """A measurement of `items` items: per second (wall) and CPU milliseconds per item."""
    return {
        "items": items,
        "per_s": items / wall,
        "cpu_ms": 1000 * cpu / items,
        "wall_ms": 1000 * wall / items,
    }


def per_item(step: Callable[[object], object], items: list, rounds: int = 3) -> dict[str, float]:
    """`step` over every item, once untimed (caches, lazy imports), then `rounds` times: the fastest round by
    CPU time, so that a neighbour's burst on a shared machine counts as little as possible."""
    step(items[0])
    best = None
    for _ in range(rounds):
        clock = Clock()
        for item in items:
            step(item)
        wall, cpu = clock.elapsed()
        if best is None or cpu < best[1]:
            best = (wall, cpu)
    return row(len(items), *best)


def kiss_icp_alone(seq: str, data: Path | None, n: int) -> dict[str, float]:
    """Reading each scan and registering it with KISS-ICP (the pipeline's settings, deskewing as the sequence
    needs it), nothing else."""
    sequence = open_sequence(seq, data)
    odometry = SlamConfig().odometry
    odometry.data.deskew = sequence.motion_distorted
    odometry = KissIcpOdometry(odometry)
    clock = Clock()
    for i in range(n):
        scan = sequence[i]
        odometry.register(scan)
    return row(n, *clock.elapsed())


def run_pipeline(seq: str, data: Path | None, n: int, out: Path, preproc: str) -> dict[str, float]:
    """One forced `run` of the first n frames, end to end (files and figure included), no Chamfer scoring."""
    clock = Clock()
    name, _, seg = preproc.partition(":")
    preprocess = PreprocessConfig(name=name, seg=seg or "gt")
    evaluate(
        RunConfig(seq=seq, data=data, out=out, frames=n, force=True, chamfer_frames=0, preprocess=preprocess)
    )
    return row(n, *clock.elapsed())


def memory_child(seq: str, data: Path | None, n: int) -> None:
    """`run` on the first n frames under tracemalloc; prints peak RSS and traced peak (MB) as JSON."""
    tracemalloc.start()
    with tempfile.TemporaryDirectory() as out:
        evaluate(RunConfig(seq=seq, data=data, out=Path(out), frames=n, force=True, chamfer_frames=0))
    _, traced_peak = tracemalloc.get_traced_memory()
    rss_peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"frames": n, "rss_peak_mb": rss_peak_mb, "traced_peak_mb": traced_peak / 2**20}))


def memory(seq: str, data: Path | None, frames: list[int]) -> list[dict[str, float]]:
    results = []
    for n in frames:
        cmd = [sys.executable, __file__, "--seq", seq, "--child", str(n)]
        if data is not None:
            cmd += ["--data", str(data)]
        stdout = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        results.append(json.loads(stdout.splitlines()[-1]))
    return results


EAGER_AUTOENCODER = "network: DSLR autoencoder, eager"


def dslr_rows(seq: str, data: Path | None, n_scans: int) -> dict[str, dict[str, float]]:
    """The networks on one window image, and the DSLR preprocessors per scan on scans read beforehand."""
    sequence = open_sequence(seq, data)
    step = max(1, len(sequence) // n_scans)
    scans = [sequence[i] for i in range(0, len(sequence), step)][:n_scans]
    config = RangeImageConfig.for_sensor("hdl64")
    images = [window_image(scan.points, scan.rings, config).image for scan in scans]
    autoencoder, unet = load_model("dslr"), load_model("seg")
    unet_config = config.all_rows() if unet.config.rows == "all" else config
    unet_images = [window_image(scan.points, scan.rings, unet_config).image for scan in scans]
    rows_seen = f"{unet_config.window_rows} x {unet_config.cols}"
    eager = load_model("dslr", packed=False)
    rows = {
        "network: DSLR autoencoder": per_item(lambda image: reconstruct_image(autoencoder, image), images),
        EAGER_AUTOENCODER: per_item(lambda image: reconstruct_image(eager, image), images),
        f"network: U-Net (Model-Seg), {rows_seen}": per_item(lambda im: segment_image(unet, im), unet_images),
        "U-Net on a scan: points -> marks": per_item(lambda scan: segment(scan.points, scan.rings), scans),
        "projection: points -> window image": per_item(
            lambda scan: window_image(scan.points, scan.rings, config), scans
        ),
    }
    for label, settings in (
        ("preprocessor: dslr-seg (GT-Seg)", {"name": "dslr-seg", "seg": "gt"}),
        ("preprocessor: dslr-seg (Model-Seg)", {"name": "dslr-seg", "seg": "model"}),
        ("preprocessor: dslr", {"name": "dslr"}),
        ("preprocessor: detect-delete (Model-Seg)", {"name": "detect-delete", "seg": "model"}),
    ):
        if settings.get("seg") == "gt" and scans[0].labels is None:
            continue  # GT-Seg needs labels (real KITTI odometry scans have none)
        rows[label] = per_item(make_preprocessor(PreprocessConfig(**settings)), scans)
    static = sequence.static()
    if static is not None:
        pairs = [(scan.points, static[i * step].points) for i, scan in enumerate(scans)]
        rows["chamfer: scan vs static counterpart"] = per_item(
            lambda pair: chamfer_distance(*pair, reduction="mean"), pairs
        )
    return rows


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (else what platform says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def print_table(report: dict, base: str) -> None:
    table = Table(title=f"slameval bench, {report['date']}, {report['cpu']} ({report['cores']} cores)")
    for column in ("measurement", "items", "per s (wall)", "CPU ms / item", "ratio"):
        table.add_column(column, justify="left" if column == "measurement" else "right")
    results = report["results"]
    pipeline = results["pipeline"]
    for name, r in results["speed"].items():
        ratio = ""
        if name in pipeline:
            wall, cpu = (r[k] / pipeline[base][k] for k in ("wall_ms", "cpu_ms"))
            ratio = f"{wall:.2f}x {base} (wall), {cpu:.2f}x (CPU)"
        elif name == "kiss-icp alone":
            ratio = "1.00x (the pipelines' reference)"
        elif name == "network: DSLR autoencoder" and EAGER_AUTOENCODER in results["speed"]:
            wall = r["wall_ms"] / results["speed"][EAGER_AUTOENCODER]["wall_ms"]
            ratio = f"{wall:.2f}x the eager network (wall)"
        table.add_row(name, str(r["items"]), f"{r['per_s']:.1f}", f"{r['cpu_ms']:.2f}", ratio)
    for row in results["grid"] or []:
        table.add_row(
            f"grid: {row['runs']} runs, {row['executor']}",
            str(row["runs"]),
            f"{row['runs'] / row['wall_s']:.2f}",
            "",
            f"{row['speedup']:.2f}x local-1 (wall; {row['equal_speed']:.2f}x at equal run speed), metrics "
            f"{'same' if row['same_metrics'] else 'DIFFERENT'}",
        )
    for m in results["memory"]:
        table.add_row(
            f"memory: run, {m['frames']} frames",
            str(m["frames"]),
            "",
            "",
            f"peak RSS {m['rss_peak_mb']:.0f} MB, traced {m['traced_peak_mb']:.1f} MB",
        )
    for backend, r in (results.get("backends") or {}).items():
        ratio = (
            "in this process"
            if r["wrapper_ratio"] is None
            else (f"{r['wrapper_ratio']:.2f}x the pipeline's own time ({r['own_per_s']:.2f} frames/s)")
        )
        table.add_row(f"backend: {backend}", str(r["frames"]), f"{r['per_s']:.2f}", "", ratio)
    table.add_row("memory: this process", "", "", "", f"peak RSS {results['peak_rss_mb']:.0f} MB")
    Console(width=150).print(table)
    print(
        f"load average {report['load_average_start']:.1f} at start; torch threads {report['torch_threads']}"
    )


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("--seq", default="05", help="sequence id (default 05, SimTown's loop demo)")
    parser.add_argument("--data", type=Path, default=None, help="KITTI-layout root (default: SimTown data)")
    parser.add_argument("--frames", type=int, default=200, help="frames for the pipeline runs (default 200)")
    parser.add_argument("--scans", type=int, default=40, help="scans for the per-scan rows (default 40)")
    parser.add_argument(
        "--preproc",
        nargs="+",
        default=["pure-dynamic", "dslr-seg"],
        help="pipelines to time (first: base); NAME:model for Model-Seg (detect-delete:model)",
    )
    parser.add_argument(
        "--simulate-frames", type=int, default=100, help="SimTown frames (default 100; 0: skip)"
    )
    parser.add_argument(
        "--memory-frames", type=int, nargs="*", default=[50, 200], help="run lengths (default 50 200)"
    )
    parser.add_argument(
        "--grid-frames", type=int, default=100, help="frames per run of the grid rows (default 100; 0: skip)"
    )
    parser.add_argument(
        "--backend-frames", type=int, default=100, help="scans per odometry backend (default 100; 0: skip)"
    )
    parser.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.child is not None:
        memory_child(args.seq, args.data, args.child)
        return

    load = os.getloadavg()[0]
    n = min(args.frames, len(open_sequence(args.seq, args.data)))
    speed: dict[str, dict[str, float]] = {}
    if args.simulate_frames > 0:
        simulated = bench_simulate(args.seq, "hdl64", args.simulate_frames, True)
        speed["simulate (hdl64, sweep)"] = {
            "items": args.simulate_frames,
            "per_s": simulated["scans_per_s"],
            "cpu_ms": simulated["cpu_ms"],
            "wall_ms": 1000 / simulated["scans_per_s"],
        }
    speed["kiss-icp alone"] = kiss_icp_alone(args.seq, args.data, n)
    pipeline = {}
    with tempfile.TemporaryDirectory() as out:
        for preproc in args.preproc:
            # untimed first: imports, the networks' loading and the readers' caches are paid once per process
            run_pipeline(args.seq, args.data, min(n, 3), Path(out) / "warm-up", preproc)
            pipeline[f"run {preproc}"] = run_pipeline(args.seq, args.data, n, Path(out), preproc)
    speed.update(pipeline)
    speed.update(dslr_rows(args.seq, args.data, args.scans))
    grid = None
    if args.grid_frames > 0:
        grid = grid_rows(["05", "00"], args.grid_frames, list(PREPROCESSORS), 2, ["local-1", "local-N"], None)
    backends = backend_rows(args.seq, args.data, args.backend_frames) if args.backend_frames > 0 else None
    results = {
        "speed": speed,
        "backends": backends,
        "pipeline": pipeline,
        "grid": grid,
        "memory": memory(args.seq, args.data, args.memory_frames),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    report = {
        "date": datetime.date.today().isoformat(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_start": load,
        "torch_threads": torch.get_num_threads(),
        "sequence": args.seq,
        "frames": n,
        "results": results,
    }
    print_table(report, f"run {args.preproc[0]}")
    if args.json is not None:
        with atomic_file(args.json) as temp:
            temp.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
