"""Benchmark one comparison grid on each executor: wall time, speed-up, and whether the metrics agree.

The grid: sequences x preprocessors (default SimTown 05 and 00, their first 100 frames, x pure-dynamic,
detect-delete, dslr and dslr-seg with GT-Seg: 8 runs, loop closure on), run by
`slameval.grids.compare.run_comparison` into a fresh output folder per executor, so that every run is
computed: local with 1 job (the runs one after another in this process), local with --jobs worker
processes, and Ray on a local instance (started and ended by the grid: its start-up counts). Each run is on
one thread whichever executor (slameval.grids.executors). Prints one row per executor: wall seconds, the
speed-up against local 1 job, and whether every run's metrics (ATE, odometry ATE, drift, RPE, closures,
Chamfer, S/SD/MD%) equal local 1 job's exactly. Goal: >= 1.8x with 2 workers on 2 cores. Writes the numbers as
JSON with --json.

Two more columns tell the executor's losses from the machine's: "runs (s)", the runs' own times summed
(metrics.json `seconds`: reading, preprocessing and SLAM, not the scoring), and "at equal speed", the
speed-up x this executor's runs (s) / local 1 job's: the speed-up had the runs been as fast in both
measurements. On a shared virtual machine the runs' speed drifts by 20 % from one minute to the next (and a
run may be slower beside another, sharing caches), which moves the wall-clock speed-up by as much; what
this column lacks of the number of workers is the executor's own loss: the workers' start-up (importing
torch, Open3D and the rest, about 5 s each), the driver's serial work and workers idle at the end. The grid
starts its runs longest first (slameval.grids.executors).

The sequences are generated once (only their first --frames frames) under --data, by default a folder in
the system's temp folder.

    .venv/bin/python scripts/bench_grid.py [--seq 05 00] [--frames 100] [--preproc ...] [--jobs 2]
        [--executors local-1 local-N ray] [--data ROOT] [--json grid.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from simtown.catalogue import builtin_config
from simtown.generator import generate_sequence
from simtown.reader import written_from
from slameval.grids.compare import CompareConfig, Comparison, run_comparison
from slameval.single_run.rundir import run_dir_path

PREPROCESSORS = ("pure-dynamic", "detect-delete", "dslr", "dslr-seg")
TARGET_SPEEDUP = 1.8


def generate(root: Path, seqs: list[str], frames: int) -> None:
    """The first `frames` frames of each built-in SimTown sequence under root, unless already there."""
    for seq in seqs:
        config = builtin_config(seq, frames=frames)
        if not written_from(root, config.seq, config):
            generate_sequence(config, root)


def runs_seconds(comparison: Comparison, out: Path) -> float:
    """The summed own time (metrics.json `seconds`) of the comparison's runs, seconds."""
    return sum(
        json.loads((run_dir_path(out, row.sequence, row.run) / "metrics.json").read_text())["seconds"]
        for row in comparison.rows
        if row.error is None
    )


def executor_config(name: str, jobs: int) -> dict[str, object]:
    """The executor subtree of one benchmarked executor."""
    if name == "ray":
        return {"kind": "ray"}
    return {"kind": "local", "jobs": 1 if name == "local-1" else jobs}


def grid_rows(
    seqs: list[str], frames: int, preprocessors: list[str], jobs: int, executors: list[str], data: Path | None
) -> list[dict[str, object]]:
    """One row per executor (local-1, local-N, ray): runs, failed, wall_s, speedup against the first
    executor, runs_s (the runs' own times summed), equal_speed (speedup x runs_s / the first executor's
    runs_s), same_metrics (every run's metrics equal to the first executor's). Each executor computes
    every run into a fresh folder; the sequences' first `frames` frames are generated under `data` (default
    a folder in the system's temp folder) unless there."""
    data = data or Path(tempfile.gettempdir()) / f"slameval-bench-grid-{frames}"
    generate(data, seqs, frames)
    rows: list[dict[str, object]] = []
    reference = None
    with tempfile.TemporaryDirectory() as scratch:
        for name in executors:
            executor = executor_config(name, jobs)
            out = Path(scratch) / name
            config = CompareConfig(
                seqs=seqs,
                preprocessors=preprocessors,
                executor=executor,
                run={"data": data, "frames": frames, "out": out},
            )
            start = time.perf_counter()
            comparison = run_comparison(config)
            wall = time.perf_counter() - start
            metrics = [row.model_dump() for row in comparison.rows]
            reference = metrics if reference is None else reference
            runs_s = runs_seconds(comparison, out)
            wall_ratio = rows[0]["wall_s"] / wall if rows else 1.0  # type: ignore[operator]
            rows.append(
                {
                    "executor": name.replace("-N", f"-{jobs}"),
                    "runs": len(metrics),
                    "failed": len(comparison.failures),
                    "wall_s": wall,
                    "speedup": wall_ratio,
                    "runs_s": runs_s,
                    "equal_speed": wall_ratio * runs_s / rows[0]["runs_s"] if rows else 1.0,  # type: ignore[operator]
                    "same_metrics": metrics == reference,
                }
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seq", nargs="+", default=["05", "00"], help="built-in SimTown ids")
    parser.add_argument("--frames", type=int, default=100, help="frames of each sequence")
    parser.add_argument("--preproc", nargs="+", default=list(PREPROCESSORS))
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="workers of local-N")
    parser.add_argument("--executors", nargs="+", default=["local-1", "local-N", "ray"])
    parser.add_argument("--data", type=Path, default=None, help="data root (default: a temp folder)")
    parser.add_argument("--json", type=Path, default=None, help="write the numbers here")
    args = parser.parse_args()

    rows = grid_rows(args.seq, args.frames, args.preproc, args.jobs, args.executors, args.data)
    print(
        f"grid: {' '.join(args.seq)} x {' '.join(args.preproc)}, first {args.frames} frames; "
        f"{os.cpu_count()} cores ({platform.processor() or platform.machine()}), "
        f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())} at the end"
    )
    header = f"{'executor':<10} {'runs':>4} {'failed':>6} {'wall (s)':>9} {'speed-up':>9}"
    print(f"{header} {'runs (s)':>9} {'at equal speed':>15}  metrics as {rows[0]['executor']}")
    for row in rows:
        print(
            f"{row['executor']:<10} {row['runs']:>4} {row['failed']:>6} {row['wall_s']:>9.1f} "
            f"{row['speedup']:>8.2f}x {row['runs_s']:>9.1f} {row['equal_speed']:>14.2f}x  "
            f"{'same' if row['same_metrics'] else 'DIFFERENT'}"
        )
    print(f"goal: >= {TARGET_SPEEDUP}x with 2 workers on 2 cores")
    if args.json is not None:
        args.json.write_text(
            json.dumps({"frames": args.frames, "seqs": args.seq, "rows": rows}, indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
