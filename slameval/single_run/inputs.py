"""What a run reads: its sequence, checked before any work, and the scans through its preprocessor, one at
a time."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

from scanio.datasets import ScanSequence
from scanio.errors import InputError, counted
from scanio.kitti import MIN_SCAN_POINTS
from scanio.progress import Progress
from scanio.scan import Scan
from slameval.data.sources import open_sequence
from slameval.preprocess import PreprocessConfig, Preprocessor, preprocessor_class
from slameval.single_run.config import RunConfig
from slameval.slam.backend import BUILT_IN
from slameval.slam.registry import installed_backend


def reported_scans(scans: Iterable[Scan], total: int, task: str, progress: Progress) -> Iterator[Scan]:
    """`scans`, telling `progress` of each one the consumer has finished with."""
    progress(task, 0, total)
    for done, scan in enumerate(scans, start=1):
        yield scan
        progress(task, done, total)


def check_names(config: RunConfig, preprocessors: Iterable[PreprocessConfig] = ()) -> None:
    """InputError for a preprocessor (`config`'s and `preprocessors`) or an odometry backend that is not
    known or does not import: checked before any work, a SimTown sequence generated on first use
    included."""
    for preprocess in (config.preprocess, *preprocessors):
        preprocessor_class(preprocess.name)
    if config.slam.odometry.backend not in BUILT_IN:
        installed_backend(config.slam.odometry.backend)


def open_run_sequence(config: RunConfig, progress: Progress | None = None) -> ScanSequence:
    """The sequence `config` reads (its seq, data, dataset, poses and topic; slameval.data.sources), or its
    static counterparts with `config.static_scans` (InputError when it has none); its first `config.frames`
    frames, when SimTown generates it. Its preprocessor and backend are checked first (check_names)."""
    check_names(config)
    sequence = open_sequence(
        config.seq,
        config.data,
        progress,
        dataset=config.dataset,
        poses=config.poses,
        topic=config.topic,
        frames=config.frames,
    )
    if not config.static_scans:
        return sequence
    static = sequence.static()
    if static is None:
        raise InputError(
            f"{sequence.path}: sequence {sequence.seq} has no static counterparts (--static-scans needs "
            "SimTown's velodyne_static/)"
        )
    return static


def run_frames(config: RunConfig, sequence: ScanSequence) -> int:
    """How many frames a run of `config` covers: the sequence's first `config.frames`, or all of them."""
    return len(sequence) if config.frames is None else min(config.frames, len(sequence))


def preprocessed_scans(
    sequence: ScanSequence,
    preprocessor: Preprocessor,
    n: int,
    observe: Callable[[int, Scan, Scan], None] | None = None,
) -> Iterator[Scan]:
    """The first n scans through the preprocessor, one at a time; `observe(i, scan, output)` sees each input
    scan and its output before it is passed on. InputError naming the scan's location and frame when the
    preprocessor fails on it or leaves fewer than MIN_SCAN_POINTS points (an empty scan would silently bend
    the trajectory)."""
    for i in range(n):
        where = f"{sequence.frame_location(i)} (frame {i})"
        raw = sequence[i]
        try:
            scan = preprocessor(raw)
        except InputError as err:
            raise InputError(f"{where}: {err}") from None
        if len(scan) < MIN_SCAN_POINTS:
            raise InputError(
                f"{where}: {preprocessor.name} left {counted(len(scan), 'point')}, fewer than the "
                f"{MIN_SCAN_POINTS} a scan needs for odometry"
            )
        if observe is not None:
            observe(i, raw, scan)
        yield scan
