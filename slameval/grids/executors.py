"""Where the cells of a grid run: here one after another, in a pool of local processes, or as Ray tasks.

A grid (compare, srt-sweep, dynamism-sweep) is a list of cells, each one call of a module-level function on
picklable arguments: one run, its RunConfig -> its outcome. A cell reads its sequence from a path and
writes its run directory there, so the driver checks (and generates) every sequence before it dispatches
the cells, and hands them absolute paths (evaluate.absolute_paths) that every node resolves alike.
`run_cells` returns each cell's result or its CellFailure, in the cells' order, whichever executor ran them;
given each cell's expected cost, it starts them longest first, so that the grid does not end on one long cell
running alone while the other workers idle:

- local: `jobs` spawned worker processes (spawn, not fork: the driver may already run KISS-ICP's and Open3D's
  thread pools), each running one cell at a time; with one job, the cells run in this process. The workers
  die with the driver, kill -9 included (die_with_parent).
- ray: each cell a Ray task of one CPU, on the cluster at `address`, or on a Ray instance started on this
  machine for the grid and ended with it (its processes die with the driver, kill -9 included). Ray is the
  optional extra `pip install 'slameval[ray]'`, imported only here.

Every cell runs on one thread (torch, Open3D, BLAS: slameval.threads; KISS-ICP and the verification ICP
already do), whichever executor: N workers fill N cores without oversubscribing them.

Given the frames each cell runs, `progress` hears of the frames done across the grid from inside the
cells as they run (task "frames"; local executor and this process), besides the cells done (task "runs").

A cell that raises is a CellFailure with the error in one line; a worker process that dies fails the cells
it and the pool's other workers were running, with what killed it (a signal: a crash in native code, a
kill), and the other cells go on. A worker that dies as it starts (a spawned worker imports the script that
started the grid: one without the `if __name__ == "__main__":` guard starts the grid again there) fails
every cell with its error's own line.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from multiprocessing import get_context
from multiprocessing.process import BaseProcess
from multiprocessing.queues import SimpleQueue
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field

from scanio.errors import InputError
from scanio.progress import Progress
from slameval.threads import limited_threads

ExecutorKind = Literal["local", "ray"]
RAY_INSTALL = "pip install 'slameval[ray]'"
PROGRESS_TASK = "runs"
FRAMES_TASK = "frames"
PROGRESS_PERIOD_S = 0.5  # how often the driver passes on the frames its workers report
# A folder, in the environment of the workers a pool starts, where one that fails as it starts leaves its
# error (the environment is all a worker has of its parent before it imports the parent's main script).
START_ERRORS = "SLAMEVAL_WORKER_START_ERRORS"


def default_jobs() -> int:
    """The number of CPU cores (at least 1)."""
    return os.cpu_count() or 1


class ExecutorConfig(BaseModel):
    """Where a grid's cells run: the `executor` subtree of compare, srt-sweep and dynamism-sweep."""

    kind: ExecutorKind = Field(
        "local",
        description="local = a pool of `jobs` processes on this machine; ray = one Ray task per run, on the "
        f"cluster at `address` or on a Ray instance started for the grid ({RAY_INSTALL}).",
    )
    jobs: int = Field(
        default_factory=default_jobs,
        ge=1,
        description="local: runs at once, one process each (1: one after another in this process). "
        "Default: CPU count.",
    )
    address: str | None = Field(
        None,
        description="ray: the address of a running cluster (`ray start --head` prints it, e.g. "
        "10.0.0.1:6379; auto: the one on this machine). null: $RAY_ADDRESS, else a new Ray instance on "
        "this machine, ended with the grid.",
    )


class CellFailure(BaseModel):
    """A cell that raised, or whose worker died: the error in one line."""

    error: str


class CellsFailed(Exception):
    """Some cells of a grid failed (the others finished and are reused by a rerun); exit code 1."""

    exit_code = 1

    def __init__(self, failures: Sequence[str], total: int) -> None:
        self.failures = list(failures)
        self.total = total
        super().__init__(f"{len(self.failures)} of {total} runs failed: " + "; ".join(self.failures))

    def lines(self) -> list[str]:
        """What failed, one line per cell, under a line that says how many."""
        if len(self.failures) == self.total:
            head = f"all {self.total} runs failed"
        else:
            head = (
                f"{len(self.failures)} of {self.total} runs failed (the others finished; a rerun reuses them)"
            )
        return [head, *(f"  {failure}" for failure in self.failures)]


def failure(err: BaseException) -> CellFailure:
    """A cell's exception as a CellFailure: an InputError's message (it names the file), else the type too."""
    if isinstance(err, InputError):
        return CellFailure(error=str(err))
    text = " ".join(str(err).split())
    return CellFailure(error=f"{type(err).__name__}: {text}" if text else type(err).__name__)


FramesDone = Callable[[int], None]


def run_cell(
    function: Callable[..., Any], args: tuple[Any, ...], frames_done: FramesDone | None = None
) -> Any:
    """function(*args) on one thread, or its CellFailure when it raises; with `frames_done`, the function is
    given a `progress` keyword whose reports' counts it hears."""
    with limited_threads(1):
        try:
            if frames_done is None:
                return function(*args)
            return function(*args, progress=lambda task, done, total, status="": frames_done(done))
        except Exception as err:
            return failure(err)


_frames_queue: SimpleQueue | None = None  # a worker's: where its cells' frame counts go to the driver
_started = False  # a worker's, once its initializer ran: it imported its driver's main script without error


def _worker_cell(function: Callable[..., Any], args: tuple[Any, ...], index: int) -> Any:
    """run_cell in a worker process, the frames it reports sent to the driver as (index, done)."""
    queue = _frames_queue
    return run_cell(function, args, None if queue is None else lambda done: queue.put((index, done)))


Report = Callable[[int, Any], None]


def run_cells(
    function: Callable[..., Any],
    cells: Sequence[tuple[Any, ...]],
    config: ExecutorConfig,
    report: Report | None = None,
    progress: Progress | None = None,
    costs: Sequence[float] | None = None,
    frames: Sequence[int] | None = None,
) -> list[Any]:
    """function(*cell) for every cell, on the executor `config` names: the results (or CellFailure) in the
    cells' order. `report(index, result)` is called in this process as each cell finishes, `progress` hears
    of the cells done (task "runs"). `costs` (one per cell, any unit): the cells start in decreasing cost,
    ties in the cells' order; None: in the cells' order. `frames` (one per cell): the frames each runs; then
    `function` takes a `progress` keyword (a Progress), and `progress` hears of the frames done across the
    grid (task "frames"; not from Ray tasks, whose frames count as each finishes).

    InputError (exit 2) for `--executor ray` without Ray installed. An exception here or Ctrl-C ends the
    workers (local) or cancels the tasks (ray) at once; cells already finished stay published as runs."""
    ray = _import_ray() if config.kind == "ray" else None
    results: dict[int, Any] = {}
    counted: dict[int, int] = {}  # the frames done by each cell started
    count_frames = progress is not None and frames is not None

    def frames_done(index: int, done: int) -> None:
        if progress is not None and frames is not None:
            counted[index] = min(done, frames[index])
            progress(FRAMES_TASK, sum(counted.values()), sum(frames))

    def finished(index: int, result: Any) -> None:
        results[index] = result
        if report is not None:
            report(index, result)
        if progress is not None:
            progress(PROGRESS_TASK, len(results), len(cells))
        if frames is not None:
            frames_done(index, frames[index])

    order = start_order(len(cells), costs)
    if progress is not None and cells:
        progress(PROGRESS_TASK, 0, len(cells))
        if frames is not None:
            progress(FRAMES_TASK, 0, sum(frames))
    if ray is not None:
        _ray_cells(ray, function, cells, order, config.address, finished)
    elif min(config.jobs, len(cells)) <= 1:
        for index in order:
            here = (lambda done, index=index: frames_done(index, done)) if count_frames else None
            finished(index, run_cell(function, cells[index], here))
    else:
        jobs = min(config.jobs, len(cells))
        _local_cells(function, cells, order, jobs, finished, frames_done if count_frames else None)
    return [results[index] for index in range(len(cells))]


def start_order(n: int, costs: Sequence[float] | None) -> list[int]:
    """The indices of n cells in the order they start: decreasing cost, ties (and costs None) in index order.
    Longest first is the classic list schedule (LPT): the last cells to start are the short ones, so the
    workers finish close together."""
    if costs is None:
        return list(range(n))
    if len(costs) != n:
        raise ValueError(f"{len(costs)} costs for {n} cells")
    return sorted(range(n), key=lambda index: -costs[index])


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Worker initializer: the worker ends when `parent`, the pid of the process that started it, ends.

    Linux: the kernel kills the worker at the parent's death (prctl PR_SET_PDEATHSIG, SIGKILL), even while it
    computes in C++; strictly at the death of the parent's thread that started it (the one running
    run_cells, alive until the pool is done). The check after it catches a parent that died before this ran.
    Elsewhere a thread polls the parent pid every second. Ctrl-C is ignored here: the parent receives it and
    ends its workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform == "linux":
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    else:
        threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()
    if os.getppid() != parent:
        os._exit(1)


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


def _start_worker(parent: int, queue: SimpleQueue | None) -> None:
    """Worker initializer: die_with_parent, and the queue its cells' frame counts go to (None: none)."""
    global _frames_queue, _started
    die_with_parent(parent)
    _frames_queue, _started = queue, True


def _start_pool(jobs: int, queue: SimpleQueue | None) -> ProcessPoolExecutor:
    context = get_context("spawn")
    return ProcessPoolExecutor(jobs, context, initializer=_start_worker, initargs=(os.getpid(), queue))


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the cells not started and end the running ones now (shutdown alone waits for them)."""
    workers = list((pool._processes or {}).values())  # no public handle before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        worker.terminate()
    for worker in workers:
        worker.join()


@contextmanager
def _environment(name: str, value: str) -> Iterator[None]:
    """The environment variable `name` is `value` within the block (for the processes started there)."""
    before = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if before is None:
            del os.environ[name]
        else:
            os.environ[name] = before


def _leave_start_error(err: BaseException, folder: str | None) -> None:
    """In a pool worker still starting, whose import of its driver's main script started a grid that failed:
    leave the error's own line (its first paragraph), with the remedy, in its driver's `folder` (None: this
    process is no worker of a pool)."""
    if folder is None or _started:
        return
    first = " ".join(str(err).strip().split("\n\n")[0].split())
    line = (
        f"{type(err).__name__}: {first} (each worker imports the script that started the grid, which "
        'started it again: put the script\'s work under `if __name__ == "__main__":`)'
    )
    (Path(folder) / str(os.getpid())).write_text(line)


CRASH_SIGNALS = {signal.SIGSEGV, signal.SIGBUS, signal.SIGILL, signal.SIGFPE, signal.SIGABRT}


def _death(workers: Sequence[BaseProcess], notes: Path, beside: int) -> tuple[str, bool]:
    """Why a broken pool's cells failed, from its ended `workers`' exit codes and the start errors they left
    in `notes`, and whether a worker died as it started (then every new one would)."""
    started = sorted(notes.iterdir())
    if started:
        return f"a worker process died as it started: {started[0].read_text()}", True
    codes = [w.exitcode for w in workers if w.exitcode not in (None, 0, -signal.SIGTERM)]
    code = codes[0] if codes else -signal.SIGTERM  # SIGTERM is how the pool ends the other workers
    if code > 0:
        cause = (
            f"exit code {code} outside a run: as it started, importing the script that started the grid or "
            "slameval, or from native code; its error is on stderr"
        )
    else:
        name = signal.Signals(-code).name
        cause = f"{name}: a crash in native code" if -code in CRASH_SIGNALS else f"{name}: killed"
    return (
        f"a worker process died ({cause}) while this run or one of the {beside} beside it ran; "
        "a rerun recomputes it"
    ), False


def _pass_on_frames(queue: SimpleQueue | None, frames_done: Callable[[int, int], None] | None) -> None:
    """Hand the (index, done) the workers reported since the last call to `frames_done`."""
    while queue is not None and frames_done is not None and not queue.empty():
        frames_done(*queue.get())


def _local_cells(
    function: Callable[..., Any],
    cells: Sequence[tuple[Any, ...]],
    order: Sequence[int],
    jobs: int,
    finished: Report,
    frames_done: Callable[[int, int], None] | None = None,
) -> None:
    """The cells on `jobs` worker processes, started in `order`. At most `jobs` cells are submitted at a
    time, so the cells in flight are the ones running: those a dead worker took down with the pool, failed;
    a new pool goes on, unless a worker died as it started (then every cell fails). `frames_done(index,
    done)` hears of the frames the cells report, every PROGRESS_PERIOD_S."""
    waiting = deque(order)
    context = get_context("spawn")
    inherited = os.environ.get(START_ERRORS)
    with tempfile.TemporaryDirectory(prefix="slameval-workers-") as notes, _environment(START_ERRORS, notes):
        queue = None if frames_done is None else context.SimpleQueue()
        pool = _start_pool(jobs, queue)
        try:
            running: dict[Future[Any], int] = {}
            while waiting or running:
                while waiting and len(running) < jobs:
                    index = waiting.popleft()
                    running[pool.submit(_worker_cell, function, cells[index], index)] = index
                done, _ = wait(running, timeout=PROGRESS_PERIOD_S, return_when=FIRST_COMPLETED)
                _pass_on_frames(queue, frames_done)
                if any(isinstance(future.exception(), BrokenProcessPool) for future in done):
                    wait(running)  # the pool is broken: every cell in flight ends with it
                    workers = list((pool._processes or {}).values())
                    pool.shutdown()
                    death, at_start = _death(workers, Path(notes), len(running) - 1)
                    for future, index in running.items():
                        error = future.exception()
                        if isinstance(error, BrokenProcessPool):
                            finished(index, CellFailure(error=death))
                        else:
                            finished(index, future.result() if error is None else failure(error))
                    running.clear()
                    if at_start:
                        while waiting:
                            finished(waiting.popleft(), CellFailure(error=death))
                        return
                    queue = None if frames_done is None else context.SimpleQueue()
                    pool = _start_pool(jobs, queue)
                    continue
                for future in done:
                    index = running.pop(future)
                    error = future.exception()  # a result that does not pickle, say
                    finished(index, future.result() if error is None else failure(error))
        except BaseException as err:
            _stop_workers(pool)
            _leave_start_error(err, inherited)
            raise
        pool.shutdown()


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise InputError(f"--executor ray: Ray is not installed; install it with {RAY_INSTALL}") from None
    return ray


def _ray_cells(
    ray: Any,
    function: Callable[..., Any],
    cells: Sequence[tuple[Any, ...]],
    order: Sequence[int],
    address: str | None,
    finished: Report,
) -> None:
    """The cells as tasks of one CPU each on `ray` (the module), submitted in `order` (Ray starts queued
    tasks of equal resources in submission order); no retry: a failed cell is reported, not rerun."""
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        tasks = {task.remote(function, cells[index]): index for index in order}
        pending = list(tasks)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayError as err:  # the worker died, or Ray lost the task
                        result = failure(err)
                    finished(tasks[ref], result)
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
