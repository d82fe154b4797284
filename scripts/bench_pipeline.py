"""Benchmark the whole `slameval run` pipeline against KISS-ICP alone on the same scans, and its memory.

Speed (one process, the same scans from disk, the same odometry settings), as wall frames/s and as CPU
milliseconds per frame (all threads; the honest number when other jobs share the cores):
- kiss-icp alone: read each scan, `KissICP.register_frame` (the kiss-icp package directly);
- pipeline:       `slameval.evaluate.evaluate` with each --preproc (default pure-dynamic and dslr-seg, GT-Seg,
                  shipped weights): read, preprocess, KISS-ICP, local maps + loop closure, pose graph,
                  metrics, pose files, trajectory.png, all of `slameval run`; and each one's time against
                  pure-dynamic's (targets: >= 20 frames/s pure-dynamic, >= 10 frames/s dslr-seg).
Memory: the pipeline on the first N1 and the first N2 frames, each in a fresh process: peak RSS (MB) and the
tracemalloc peak of Python/NumPy allocations (MB). Flat means scans are streamed, not held.

    .venv/bin/python scripts/bench_pipeline.py --seq 05 [--data ROOT] [--frames 200] [--memory-frames 50 200]
        [--preproc pure-dynamic dslr-seg]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch
from kiss_icp.kiss_icp import KissICP

from slameval.data.sources import open_sequence
from slameval.evaluate import RunConfig, evaluate
from slameval.preprocess import PreprocessConfig
from slameval.slam import SlamConfig
from slameval.slam.odometry import kiss_config

TARGET_FPS = {"pure-dynamic": 20.0, "dslr-seg": 10.0}


class Clock:
    """Wall time and process CPU time (all threads) since construction, seconds."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def elapsed(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall, time.process_time() - self.cpu


def kiss_icp_alone(seq: str, data: Path | None, n: int, config: SlamConfig) -> tuple[float, float]:
    """(wall s, CPU s) of reading each scan and registering it with KISS-ICP, nothing else."""
    sequence = open_sequence(seq, data)
    kiss = KissICP(kiss_config(config.odometry))
    no_times = np.empty(0)
    clock = Clock()
    for i in range(n):
        kiss.register_frame(np.asarray(sequence[i].points, np.float64), no_times)
    return clock.elapsed()


def pipeline(seq: str, data: Path | None, n: int, out: Path, preproc: str) -> tuple[float, float]:
    """(wall s, CPU s) of one forced `run` of the first n frames, end to end (files and figure included).
    The Chamfer distance to the static ground truth is left out: it is scoring, not the pipeline."""
    clock = Clock()
    preprocess = PreprocessConfig(name=preproc)
    evaluate(
        RunConfig(seq=seq, data=data, out=out, frames=n, force=True, chamfer_frames=0, preprocess=preprocess)
    )
    return clock.elapsed()


def memory_child(seq: str, data: Path | None, n: int) -> None:
    """Run the pipeline on the first n frames under tracemalloc; print peak RSS and traced peak as JSON."""
    tracemalloc.start()
    with tempfile.TemporaryDirectory() as out:
        evaluate(RunConfig(seq=seq, data=data, out=Path(out), frames=n, force=True))
    _, traced_peak = tracemalloc.get_traced_memory()
    rss_peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"frames": n, "rss_peak_mb": rss_peak_mb, "traced_peak_mb": traced_peak / 2**20}))


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("--seq", default="05", help="sequence id (default 05, SimTown's loop demo)")
    parser.add_argument("--data", type=Path, default=None, help="KITTI-layout root (default: SimTown data)")
    parser.add_argument("--frames", type=int, default=200, help="frames for the speed runs (default 200)")
    parser.add_argument(
        "--memory-frames", type=int, nargs=2, default=(50, 200), help="two lengths (default 50 200)"
    )
    parser.add_argument(
        "--preproc",
        nargs="+",
        default=["pure-dynamic", "dslr-seg"],
        help="preprocessors to time (first: the base)",
    )
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.child is not None:
        memory_child(args.seq, args.data, args.child)
        return

    sequence = open_sequence(args.seq, args.data)
    n = min(args.frames, len(sequence))
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as out:
        timings = {"kiss-icp alone": kiss_icp_alone(args.seq, args.data, n, SlamConfig())}
        for preproc in args.preproc:
            timings[f"run {preproc}"] = pipeline(args.seq, args.data, n, Path(out), preproc)
    targets = ", ".join(f"{name} >= {fps:.0f}" for name, fps in TARGET_FPS.items())
    print(
        f"sequence {args.seq}: {n} frames, {len(sequence[0])} points in the first scan; "
        f"{os.cpu_count()} cores, load average {load:.1f} at start; targets (frames/s): {targets}"
    )
    base = f"run {args.preproc[0]}"
    print(f"{'run':<24}{'frames/s':>10}{'CPU ms/frame':>14}{'time vs KISS-ICP':>18}{'time vs ' + base:>28}")
    kiss_wall = timings["kiss-icp alone"][0]
    for name, (wall, cpu) in timings.items():
        print(
            f"{name:<24}{n / wall:>10.1f}{1000 * cpu / n:>14.1f}{wall / kiss_wall:>18.2f}"
            f"{wall / timings[base][0]:>28.2f}"
        )

    print(f"\n{'frames':>8}{'peak RSS MB':>13}{'traced peak MB':>16}")
    for frames in args.memory_frames:
        cmd = [sys.executable, __file__, "--seq", args.seq, "--child", str(frames)]
        if args.data is not None:
            cmd += ["--data", str(args.data)]
        stdout = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        child = json.loads(stdout.splitlines()[-1])
        print(f"{child['frames']:>8d}{child['rss_peak_mb']:>13.0f}{child['traced_peak_mb']:>16.1f}")


if __name__ == "__main__":
    main()
