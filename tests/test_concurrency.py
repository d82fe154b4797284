"""Concurrent writers, killed sweeps and repeatable runs: a published folder is complete or absent, a
killed driver leaves no worker behind, and two identical runs write the same bytes."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import open3d as o3d
import psutil
import pytest
import torch
from threadpoolctl import threadpool_info

from scanio.atomic_files import PARTIAL_MARK, atomic_file, staged_dir
from scanio.kitti import KittiSequence
from simtown.generator import generate_sequence
from slameval.data.sources import open_sequence
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.slam.loops import register
from slameval.slam.odometry import KissIcpOdometry, OdometryConfig
from slameval.threads import limited_threads

FILES_PER_WRITER = 20


def stray_temp_folders(folder: Path) -> list[str]:
    """Names of leftover staging (.partial-*) or moved-aside (.old-*) entries in `folder`."""
    return [p.name for p in folder.iterdir() if PARTIAL_MARK in p.name or ".old-" in p.name]


def write_staged(destination: Path, writer: int) -> None:
    """Publish `destination` holding FILES_PER_WRITER files that all name `writer`, slowly."""
    with staged_dir(destination) as staging:
        for i in range(FILES_PER_WRITER):
            with atomic_file(staging / f"{i}.txt") as tmp:
                tmp.write_text(str(writer))
            time.sleep(0.001)


def assert_one_writer_s_complete_folder(destination: Path) -> None:
    contents = {p.name: p.read_text() for p in destination.iterdir()}
    assert sorted(contents) == sorted(f"{i}.txt" for i in range(FILES_PER_WRITER))
    assert len(set(contents.values())) == 1, "the published folder mixes writers"
    assert stray_temp_folders(destination.parent) == []


def test_a_writer_that_publishes_nothing_removes_the_empty_folders_it_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), staged_dir(out / "05" / "run"):
        raise RuntimeError("the run failed")
    assert not out.exists()
    # Another writer removes OUT/05, empty, after this one made it and before its temp folder: made again.
    real = tempfile.mkdtemp

    def after_removal(*args: object, **kwargs: object) -> str:
        monkeypatch.setattr(tempfile, "mkdtemp", real)
        Path(str(kwargs["dir"])).rmdir()
        return real(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkdtemp", after_removal)
    with staged_dir(out / "05" / "run") as staging:
        (staging / "poses.txt").write_text("1")
    assert (out / "05" / "run" / "poses.txt").read_text() == "1"


def test_concurrent_staged_writers_take_turns_in_threads_and_processes(tmp_path: Path) -> None:
    destination = tmp_path / "out" / "run"
    threads = [threading.Thread(target=write_staged, args=(destination, w)) for w in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert_one_writer_s_complete_folder(destination)

    with ProcessPoolExecutor(max_workers=6, mp_context=get_context("fork")) as pool:
        for future in [pool.submit(write_staged, destination, w) for w in range(12)]:
            future.result()
    assert_one_writer_s_complete_folder(destination)


def test_a_removed_staging_folder_is_an_error_not_recreated(tmp_path: Path) -> None:
    destination = tmp_path / "run"
    with pytest.raises(FileNotFoundError, match="staging folder removed"):
        with staged_dir(destination) as staging:
            (staging / "a.txt").write_text("a")
            shutil.rmtree(staging)
            with atomic_file(staging / "b.txt") as tmp:
                tmp.write_text("b")
    assert not destination.exists() and stray_temp_folders(tmp_path) == []


def slameval_run(data: Path, out: Path) -> subprocess.Popen[str]:
    """`python -m slameval run` on the first 6 real frames, started in the background."""
    command = [sys.executable, "-m", "slameval", "run", "--data", str(data), "--seq", "00"]
    command += ["--out", str(out), "--frames", "6"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_two_identical_runs_started_together_publish_one_complete_run(
    kitti_head, tmp_path, run_folder
) -> None:
    out = tmp_path / "runs"
    racers = [slameval_run(kitti_head, out) for _ in range(2)]
    results = [(racer.wait(timeout=120), " ".join(racer.stderr.read().split())) for racer in racers]
    assert [code for code, _ in results] == [0, 0], results
    # One computed the run; the other waited for it (or came after it) and reused it.
    assert sorted("reused the finished run" in err for _, err in results) == [False, True], results
    run = run_folder(out, "00", "pure-dynamic-first6")
    assert rundir.is_complete(run, rundir.run_files(run.name, ground_truth=True))
    assert stray_temp_folders(run.parent) == []


def ignores_sigint(pid: int) -> bool:
    """Whether process `pid` ignores SIGINT (/proc: the sweep worker initializer has run)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    return False


def command_line(process: psutil.Process) -> str:
    """The process's command line; '' once it has exited (the driver's short-lived git calls, say)."""
    try:
        return " ".join(process.cmdline())
    except psutil.Error:
        return ""


def alive(processes: list[psutil.Process]) -> list[psutil.Process]:
    living = []
    for process in processes:
        try:
            if process.status() != psutil.STATUS_ZOMBIE:
                living.append(process)
        except psutil.NoSuchProcess:
            pass
    return living


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_a_sweep_killed_with_sigkill_leaves_no_worker_behind(kitti_head, tmp_path) -> None:
    out = tmp_path / "runs"
    command = [sys.executable, "-m", "slameval", "srt-sweep", "--data", str(kitti_head), "--seq", "00"]
    command += ["--jobs", "2", "--frames", "6", "--out", str(out), "--levels", *"0.05 0.1 0.2 0.3".split()]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    driver = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    children: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            children = psutil.Process(driver.pid).children()
            workers = [c for c in children if "spawn_main" in command_line(c)]
            if len(workers) == 2 and all(ignores_sigint(w.pid) for w in workers):
                break
            time.sleep(0.02)
        else:
            pytest.fail(f"the sweep's two workers did not start: {children}")
        assert any("resource_tracker" in command_line(c) for c in children)

        driver.kill()
        driver.wait()
        # The kernel ends them at once; on a machine loaded by other jobs a worker still running its
        # initializer, or the resource tracker cleaning up, can take seconds to be scheduled (5 s was exceeded
        # once at load 5).
        deadline = time.monotonic() + 30
        while alive(children) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert alive(children) == [], "workers or the resource tracker outlived the killed sweep"
    finally:
        for process in alive(children):
            process.kill()
        if driver.poll() is None:
            driver.kill()


def finished_runs(out: Path) -> list[Path]:
    """The metrics.json of each published run under OUT/SEQ/ (not of a .NAME.partial-* being written)."""
    return [p for p in out.glob(f"*/*/{rundir.METRICS_FILE}") if not p.parent.name.startswith(".")]


def descendants(pid: int) -> list[psutil.Process]:
    """The process's children, theirs, and so on (what is alive now)."""
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
@pytest.mark.parametrize(
    ("executor", "deadline_s"),
    # Ray's task workers end with its raylet at once; its dashboard and runtime-env agents notice the raylet's
    # death at once too, then wait 60 s (Ray's timeout) trying to report it to the dead GCS before they exit.
    # Both deadlines are generous: on a loaded 2-core machine importing and starting Ray took minutes.
    [(["--jobs", "2"], 60), (["--executor", "ray"], 180)],
    ids=["local", "ray"],
)
def test_a_killed_compare_leaves_nothing_running_and_a_rerun_computes_only_what_is_missing(
    simtown_root, tmp_path, cli, executor, deadline_s
) -> None:
    out = tmp_path / "runs"
    args = ["compare", "--seq", "05", "05-t1", "--preproc", "detect-delete", "--no-loop-closure"]
    args += ["--data", str(simtown_root), "--out", str(out)]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    command = [sys.executable, "-m", "slameval", *args, *executor]
    log = tmp_path / "driver.log"  # what a driver that ends on its own said, for the failure message
    with log.open("wb") as sink:
        driver = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, env=env)
    seen: dict[int, psutil.Process] = {}
    names: set[str] = set()  # the command lines seen, read while the processes live
    try:
        deadline = time.monotonic() + 900
        while not finished_runs(out):
            if driver.poll() is not None or time.monotonic() > deadline:
                said = log.read_text()[-3000:]
                pytest.fail(f"no run finished; the driver (exit {driver.poll()}) said: {said}")
            seen |= {p.pid: p for p in descendants(driver.pid)}
            names |= {command_line(p) for p in seen.values()}
            time.sleep(0.05)
        seen |= {p.pid: p for p in descendants(driver.pid)}
        names |= {command_line(p) for p in seen.values()}
        driver.kill()
        driver.wait()
        finished = {p: p.stat().st_mtime_ns for p in finished_runs(out)}
        assert 1 <= len(finished) < 4
        assert any("ray::" in name or "spawn_main" in name for name in names)
        deadline = time.monotonic() + deadline_s
        while alive(list(seen.values())) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [command_line(p) for p in alive(list(seen.values()))]
        assert left == [], "processes outlived the killed driver"
    finally:
        for process in alive(list(seen.values())):
            process.kill()
        if driver.poll() is None:
            driver.kill()

    code, _, err = cli(*args, "--jobs", "2")
    assert code == 0, err
    done = finished_runs(out)
    assert len(done) == 4 and {p: p.stat().st_mtime_ns for p in finished} == finished


def test_two_identical_runs_write_byte_identical_poses(kitti_head, tmp_path) -> None:
    runs = [evaluate(RunConfig(seq="00", data=kitti_head, out=tmp_path / name)).path for name in "ab"]
    run = runs[0].name
    files = (
        *rundir.trajectory_files(run, "poses"),
        *rundir.trajectory_files(run, "odometry"),
        rundir.CLOSURES_FILE,
    )
    for name in files:
        assert (runs[0] / name).read_bytes() == (runs[1] / name).read_bytes(), name
    # KISS-ICP keeps a process's first thread count: asking for another is an error, not silently ignored.
    with pytest.raises(ValueError, match="num_threads=0: KISS-ICP runs with num_threads=1"):
        KissIcpOdometry(OdometryConfig(registration={"max_num_threads": 0}))


def test_a_run_writes_the_same_bytes_on_one_and_two_threads(simtown_root, tmp_path) -> None:
    """dslr-seg with the U-Net: torch's networks (and Open3D, BLAS) on RunConfig.threads, recorded in
    config.json; the poses and the map do not depend on it (they differed by 8e-8 m)."""
    runs = []
    for threads in (1, 2):
        config = RunConfig(
            seq="05",
            data=simtown_root,
            out=tmp_path / f"threads-{threads}",
            frames=6,
            chamfer_frames=2,
            threads=threads,
            preprocess={"name": "dslr-seg", "seg": "model"},
            slam={"loops": {"enabled": False}},
        )
        runs.append(evaluate(config).path)
        assert rundir.read_json(runs[-1] / rundir.CONFIG_FILE)["config"]["threads"] == threads
    assert runs[0].name == runs[1].name  # the thread count is not part of the run's identity
    for name in (*rundir.trajectory_files(runs[0].name, "poses"), rundir.MAP_FILE):
        assert (runs[0] / name).read_bytes() == (runs[1] / name).read_bytes(), name


def test_the_thread_limit_holds_within_its_block() -> None:
    before = torch.get_num_threads(), o3d.utility.get_max_threads()
    with limited_threads(1):
        assert (torch.get_num_threads(), o3d.utility.get_max_threads()) == (1, 1)
        assert {pool["num_threads"] for pool in threadpool_info()} == {1}
    assert (torch.get_num_threads(), o3d.utility.get_max_threads()) == before


def test_verification_icp_on_one_thread_repeats_exactly(kitti_head) -> None:
    # On all cores, Open3D's ICP sums in a varying order: 5 tries on 2 cores gave 2 different results.
    sequence = KittiSequence(kitti_head, "00")
    source, target = sequence[0].points[::4], sequence[3].points[::4]
    threads = o3d.utility.get_max_threads()
    results = {register(source, target, np.eye(4), 0.5, 1.0, 50, 1).transform.tobytes() for _ in range(5)}
    assert len(results) == 1
    assert o3d.utility.get_max_threads() == threads  # the limit holds only within the call


def test_two_readers_of_a_missing_builtin_sequence_generate_it_once(tmp_path, monkeypatch) -> None:
    """The second reader waits for the first one's generation, then reads it (no second generation
    replacing the folder under the first)."""
    generated: list[str] = []

    def generate(config, root, progress):
        generated.append(config.seq)
        time.sleep(0.5)  # the other reader arrives while this one writes
        return generate_sequence(config, root, progress)

    monkeypatch.setattr("simtown.reader.generate_sequence", generate)
    monkeypatch.setenv("SLAMEVAL_DATA", str(tmp_path))
    lengths: list[int] = []
    readers = [
        threading.Thread(target=lambda: lengths.append(len(open_sequence("05", frames=3)))) for _ in range(2)
    ]
    for reader in readers:
        reader.start()
    for reader in readers:
        reader.join()
    assert generated == ["05"] and lengths == [3, 3]
