"""Where a sequence comes from: the scan sources slameval reads (SimTown, generated on first use, then
scanio's KITTI, folder and bag readers), picked by --data or named by --dataset."""

from __future__ import annotations

from pathlib import Path

from scanio.datasets import FILE_READERS, DatasetRegistry, ScanSequence, SourceRequest
from scanio.progress import Progress
from simtown.catalogue import SimTownConfig, static_run_id
from simtown.generator import generate_sequence
from simtown.reader import check_generation_root, simtown_reader, written_from
from slameval.data.location import data_root
from slameval.errors import warn
from slameval.output_folder import require_writable_folder


def dataset_registry() -> DatasetRegistry:
    """The scan sources slameval reads, in the order --data is matched against them: SimTown's roots
    first (so that built-in ids are generated or explained), then scanio.datasets.FILE_READERS."""
    return DatasetRegistry([simtown_reader(data_root, warn), *FILE_READERS])


def open_sequence(
    seq: str,
    data: Path | None = None,
    progress: Progress | None = None,
    *,
    dataset: str | None = None,
    poses: Path | None = None,
    topic: str | None = None,
    frames: int | None = None,
) -> ScanSequence:
    """The sequence a run reads: from the reader named `dataset`, or from the first one that claims `data`
    (dataset_registry). `seq` chooses the sequence of a SimTown or KITTI root; a folder of scans or a bag is
    one sequence, named after itself, and ignores it. `poses` (a KITTI or TUM file of LiDAR poses) and
    `topic` (a bag's PointCloud2 topic) are for folders and bags; InputError for either elsewhere, for an
    unknown dataset and for a path no reader claims. `frames`: the first frames the caller reads (None:
    all), what a SimTown sequence generated on first use holds."""
    request = SourceRequest(path=data, seq=seq, poses=poses, topic=topic, frames=frames)
    return dataset_registry().open(request, dataset, progress)[1]


def write_simtown(
    config: SimTownConfig, root: Path, force: bool = False, progress: Progress | None = None
) -> list[str]:
    """Write the SimTown sequence `config` describes (and its static run, if the config has one) under root,
    unless this generator version already wrote it there from the same config (force: write anyway).
    Returns the sequence ids written ([] when kept). InputError when root holds anything SimTown did not
    write, or cannot be written."""
    check_generation_root(root)
    require_writable_folder(root, "--data")
    wanted = [config.seq] + ([static_run_id(config.seq)] if config.static_run else [])
    if not force and all(written_from(root, w, config) for w in wanted):
        return []
    return generate_sequence(config, root, progress, extend=not force)
