"""The executors of the grids: a failed cell is recorded and the others finish, the same metrics on every
executor (local processes, this process, a local Ray instance), Ray missing is one line and exit 2."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import torch

from scanio.progress import Progress
from slameval.grids import executors
from slameval.grids.compare import CompareConfig, run_comparison
from slameval.grids.executors import CellFailure, CellsFailed, ExecutorConfig, run_cells, start_order
from slameval.preprocess import PreprocessConfig, preprocessor_class
from slameval.single_run.rundir import METRICS_FILE


def reciprocal(x: float | str) -> tuple[float, int]:
    """A cell: 1 / x and the torch threads it ran on; 'crash' kills its process, as a segfault would."""
    if x == "crash":
        os.kill(os.getpid(), signal.SIGKILL)
    return 1 / x, torch.get_num_threads()  # type: ignore[operator]


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_cell_that_raises_is_a_failure_and_the_others_run_on_one_thread(jobs: int) -> None:
    reported: list[int] = []
    threads = torch.get_num_threads()
    results = run_cells(
        reciprocal, [(4,), (0,), (2,)], ExecutorConfig(jobs=jobs), lambda i, _: reported.append(i)
    )
    assert results[0] == (0.25, 1) and results[2] == (0.5, 1)
    assert results[1] == CellFailure(error="ZeroDivisionError: division by zero")
    assert sorted(reported) == [0, 1, 2]
    assert torch.get_num_threads() == threads  # this process's own, restored after the cells (jobs 1)


def identity(x: int) -> int:
    return x


class SubmissionRecorder(ThreadPoolExecutor):
    """A pool of threads standing in for the process pool, noting which cell each submit carries."""

    submitted: list[int] = []

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def]
        SubmissionRecorder.submitted.append(args[1][0])  # run_cell(function, cell)
        return super().submit(fn, *args, **kwargs)


COSTS = [1.0, 5.0, 3.0, 4.0, 2.0, 6.0, 3.0]
LONGEST_FIRST = [5, 1, 3, 2, 6, 4, 0]  # decreasing cost, the tie (2 and 6) in the cells' order


def test_cells_start_longest_first_and_return_in_the_cells_order(monkeypatch) -> None:
    reported: list[int] = []
    results = run_cells(
        identity,
        [(i,) for i in range(7)],
        ExecutorConfig(jobs=1),
        lambda i, _: reported.append(i),
        costs=COSTS,
    )
    assert results == list(range(7)) and reported == LONGEST_FIRST
    # the pool is handed the cells in that order too, whenever the workers finish
    SubmissionRecorder.submitted = []
    monkeypatch.setattr(executors, "_start_pool", SubmissionRecorder)
    assert run_cells(identity, [(i,) for i in range(7)], ExecutorConfig(jobs=2), costs=COSTS) == list(
        range(7)
    )
    assert SubmissionRecorder.submitted == LONGEST_FIRST


def test_results_keep_the_cells_order_on_worker_processes() -> None:
    results = run_cells(reciprocal, [(4,), (1,), (2,)], ExecutorConfig(jobs=2), costs=[1.0, 3.0, 2.0])
    assert results == [(0.25, 1), (1.0, 1), (0.5, 1)]


def test_start_order_without_costs_is_the_cells_order_and_wrong_lengths_raise() -> None:
    assert start_order(3, None) == [0, 1, 2]
    assert start_order(3, [0.0, 2.0, 1.0]) == [1, 2, 0]
    with pytest.raises(ValueError, match="2 costs for 3 cells"):
        start_order(3, [1.0, 2.0])


def test_a_grid_expects_network_preprocessors_to_take_longest() -> None:
    def cost(**settings: object) -> float:
        config = PreprocessConfig(**settings)
        return preprocessor_class(config.name).relative_cost(config)

    assert cost(name="pure-dynamic") == cost(name="detect-delete", seg="gt") == 1.0
    assert (
        cost(name="detect-delete", seg="model") == cost(name="dslr") == cost(name="dslr-seg", seg="gt") > 1.0
    )
    assert cost(name="dslr-seg", seg="model") > cost(name="dslr")


def test_a_worker_that_dies_fails_its_cell_and_the_grid_goes_on() -> None:
    cells = [(4,), ("crash",), (2,), (1,), (5,)]
    results = run_cells(reciprocal, cells, ExecutorConfig(jobs=2))
    assert (
        isinstance(results[1], CellFailure) and "a worker process died (SIGKILL: killed)" in results[1].error
    )
    # a cell running beside the crash is failed with it (which one crashed is unknown); later ones run
    for value, result in zip([0.25, None, 0.5, 1.0, 0.2], results, strict=True):
        died = isinstance(result, CellFailure) and "worker process died" in result.error
        assert result == (value, 1) or died
    assert results[-1] == (0.2, 1)


def test_executor_ray_without_ray_exits_2_saying_how_to_install(simtown_root, tmp_path, cli, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    args = ["compare", "--seq", "05", "--data", str(simtown_root), "--out", str(tmp_path), "--frames", "3"]
    code, _, err = cli(*args, "--executor", "ray")
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "Ray is not installed; install it with pip install 'slameval[ray]'" in err


def poison(scan: Path) -> None:
    """Make a .bin scan all NaN, its size kept: the sequence opens, and a run reading the scan fails."""
    scan.write_bytes(b"\xff" * scan.stat().st_size)


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_run_on_a_bad_scan_fails_alone_and_compare_exits_1(simtown_root, tmp_path, cli) -> None:
    data = tmp_path / "data"
    shutil.copytree(simtown_root, data)
    poison(data / "sequences" / "05-t1" / "velodyne" / "000003.bin")
    out = tmp_path / "runs"
    args = ["compare", "--seq", "05", "05-t1", "--preproc", "detect-delete", "--frames", "6"]
    code, stdout, err = cli(*args, "--data", str(data), "--out", str(out), "--no-loop-closure", "--jobs", "2")
    assert code == 1, err
    assert "2 of 4 runs failed" in err and "Traceback" not in err
    markdown = (out / "compare.md").read_text()
    assert "**2 of 4 runs failed**" in markdown and "- 05-t1 Pure-Dynamic [kiss-icp]: " in markdown
    assert "000003.bin: NaN/inf coordinates" in markdown and "000003.bin: NaN/inf coordinates" in err
    assert stdout.count("failed (1 of 1 runs)") == 2
    cells = read_csv(out / "compare.csv")
    assert [(c["sequence"], c["verdict"]) for c in cells] == [
        ("05", "reference"),
        ("05", "no decision (1 trial)"),
        ("05-t1", "failed (1 of 1 runs)"),
        ("05-t1", "failed (1 of 1 runs)"),
    ]
    assert cells[1]["ate_m"] != "" and cells[2]["ate_m"] == ""
    runs = read_csv(out / "compare-runs.csv")
    assert [bool(r["error"]) for r in runs] == [False, False, True, True]
    assert len(list(out.glob(f"*/*/{METRICS_FILE}"))) == 2


def test_the_metrics_are_the_same_on_every_executor(simtown_root, tmp_path) -> None:
    run = {"seq": "05", "data": simtown_root, "frames": 8, "slam": {"loops": {"enabled": False}}}
    rows = {}
    for name, executor in [("here", {"jobs": 1}), ("local", {"jobs": 2}), ("ray", {"kind": "ray"})]:
        config = CompareConfig(
            seqs=["05"],
            preprocessors=["detect-delete", "dslr-seg"],  # dslr-seg: torch, whose sums depend on threads
            executor=executor,
            run={**run, "out": tmp_path / name},
        )
        comparison = run_comparison(config)
        assert comparison.failures == []
        rows[name] = [row.model_dump() for row in comparison.rows]
    assert len(rows["here"]) == 3
    assert rows["local"] == rows["here"] and rows["ray"] == rows["here"]


def test_a_sweep_with_a_failed_trial_finishes_the_others_writes_no_sweep_and_exits_1(
    simtown_root, tmp_path, cli
) -> None:
    data = tmp_path / "data"
    shutil.copytree(simtown_root, data)
    poison(data / "sequences" / "05-t1" / "velodyne" / "000001.bin")
    out = tmp_path / "runs"
    args = ["srt-sweep", "--seq", "05", "--traffic-seeds", "0", "1", "--levels", "0.3", "--frames", "4"]
    args += ["--chamfer-frames", "2", "--no-loop-closure", "--data", str(data), "--out", str(out)]
    code, _, err = cli(*args, "--jobs", "2")
    assert code == 1 and "Traceback" not in err
    assert "2 of 4 runs failed" in err and "sigma_m 0, traffic seed 1: " in err and "000001.bin" in err
    assert "sigma_m 0.3, traffic seed 1: " in err
    assert not list(out.glob("05/sweep-*"))
    assert len(list(out.glob(f"05/*/{METRICS_FILE}"))) == 2  # the traffic seed 0 trials, reused by a rerun


UNGUARDED = """
import slameval

run = {{"data": {data!r}, "frames": 3, "slam": {{"loops": {{"enabled": False}}}}}}
slameval.compare(seqs=["05"], preprocessors=["detect-delete"], run=run, executor={{"jobs": 2}})
print("compared")
"""


def test_a_script_without_the_main_guard_fails_every_run_naming_the_spawn_error(simtown_root, tmp_path):
    (tmp_path / "unguarded.py").write_text(UNGUARDED.format(data=str(simtown_root)))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    done = subprocess.run(
        [sys.executable, "unguarded.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 1 and "compared" not in done.stdout
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("slameval.grids.executors.CellsFailed: 2 of 2 runs failed: 05 Pure-Dynamic")
    assert (
        "a worker process died as it started: RuntimeError: An attempt has been made to start a new process "
        "before the current process has finished its bootstrapping phase. (each worker imports the script"
    ) in last
    assert "native code" not in last and 'if __name__ == "__main__":' in last


def test_a_grid_whose_every_run_failed_raises(simtown_root, tmp_path) -> None:
    data = tmp_path / "data"
    shutil.copytree(simtown_root, data)
    poison(data / "sequences" / "05" / "velodyne" / "000001.bin")
    config = CompareConfig(
        seqs=["05"],
        preprocessors=["detect-delete"],
        executor={"jobs": 1},
        run={"data": data, "frames": 3, "out": tmp_path / "runs", "slam": {"loops": {"enabled": False}}},
    )
    with pytest.raises(CellsFailed, match="2 of 2 runs failed: 05 Pure-Dynamic .*000001.bin") as raised:
        run_comparison(config)
    assert raised.value.lines()[0] == "all 2 runs failed"
    assert "**2 of 2 runs failed**" in (tmp_path / "runs/compare.md").read_text()  # the tables still say so


def frames_of(n: int, progress: Progress) -> int:
    """A cell of n frames, each reported as it is done."""
    for done in range(1, n + 1):
        progress("05 pure-dynamic", done, n)
    return n


@pytest.mark.parametrize("jobs", [1, 2])
def test_progress_hears_the_frames_done_inside_the_cells(jobs: int) -> None:
    heard: list[tuple[int, int | None]] = []

    def record(task: str, done: int, total: int | None, status: str = "") -> None:
        if task == "frames":
            heard.append((done, total))

    cells = [(3,), (5,), (2,)]
    results = run_cells(frames_of, cells, ExecutorConfig(jobs=jobs), progress=record, frames=[3, 5, 2])
    assert results == [3, 5, 2]
    assert heard[0] == (0, 10) and heard[-1] == (10, 10) and {total for _, total in heard} == {10}
    done = [d for d, _ in heard]
    assert done == sorted(done)
    # counts within a cell, not only whole cells (0 3 5 2 and their sums)
    assert set(done) - {0, 2, 3, 5, 7, 8, 10}
