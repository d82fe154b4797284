"""The executors of the grids: a failed cell is recorded and the others finish, the same metrics on every
executor (local processes, this process, a local Ray instance), Ray missing is one line and exit 2."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import torch

from slameval import executors
from slameval.comparison import CompareConfig, run_comparison
from slameval.executors import CellFailure, ExecutorConfig, run_cells, start_order
from slameval.preprocess import PreprocessConfig, preprocessor_class
from slameval.rundir import METRICS_FILE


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
    assert isinstance(results[1], CellFailure) and "a worker process died" in results[1].error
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
    assert (out / "compare.md").read_text() == stdout
    assert "**2 of 4 runs failed**" in stdout and "- 05-t1 Pure-Dynamic: " in stdout
    assert "000003.bin: NaN/inf coordinates" in stdout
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
