"""Which reader opens a scan source: readers registered by name, matched against a path in order.

A reader says what it reads (`claims`), opens it (`open`) and which of the source options it takes
(`accepts`: "poses", "topic"). A registry is built explicitly by whoever uses it (slameval adds SimTown to
scanio's readers in slameval.data.sources); nothing registers itself on import.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from scanio.datasets.sequence import ScanSequence
from scanio.errors import InputError
from scanio.progress import Progress


@dataclass(frozen=True)
class SourceRequest:
    """What the command line says about a source: `path` (--data; None: the default root), `seq` (the
    sequence inside a KITTI root; a single-sequence source ignores it), `poses` (--poses: a KITTI or TUM
    poses file of LiDAR poses), `topic` (--topic: a bag's PointCloud2 topic) and `frames` (the first
    frames the command reads, None: all; what a reader that generates its scans writes)."""

    path: Path | None
    seq: str
    poses: Path | None = None
    topic: str | None = None
    frames: int | None = None


@dataclass(frozen=True)
class DatasetReader:
    """One kind of scan source: `name` (what --dataset says), `summary` (a few words: what it reads),
    `claims(path)` (whether --data PATH looks like this kind; path None is the default root), `open` and the
    request options it takes beyond path and seq (`accepts`)."""

    name: str
    summary: str
    claims: Callable[[Path | None], bool]
    open: Callable[[SourceRequest, Progress | None], ScanSequence]
    accepts: frozenset[str] = frozenset()


class DatasetRegistry:
    """Readers by name, in the order --data is matched against them (the first to claim a path reads it)."""

    def __init__(self, readers: Iterable[DatasetReader] = ()) -> None:
        self._readers: dict[str, DatasetReader] = {}
        for reader in readers:
            self.register(reader)

    def register(self, reader: DatasetReader) -> None:
        """Add `reader` after those registered so far; ValueError for a name already taken."""
        if reader.name in self._readers:
            raise ValueError(f"a dataset reader named {reader.name!r} is registered already")
        self._readers[reader.name] = reader

    @property
    def names(self) -> tuple[str, ...]:
        """The registered readers' names, in matching order."""
        return tuple(self._readers)

    def reader(self, path: Path | None, dataset: str | None = None) -> DatasetReader:
        """The reader named `dataset`, or without it the first that claims `path`; InputError for an unknown
        name or a path no reader claims."""
        if dataset is not None:
            if dataset not in self._readers:
                raise InputError(f"unknown dataset {dataset!r}; available: {', '.join(self.names)}")
            return self._readers[dataset]
        for reader in self._readers.values():
            if reader.claims(path):
                return reader
        kinds = "; ".join(f"{r.name}: {r.summary}" for r in self._readers.values())
        raise InputError(f"{path}: not a scan source ({kinds})")

    def open(
        self, request: SourceRequest, dataset: str | None = None, progress: Progress | None = None
    ) -> tuple[DatasetReader, ScanSequence]:
        """The reader for `request` (as `reader`) and the sequence it opens; InputError when the request
        gives an option the reader does not take (--poses for a KITTI root, --topic for a folder)."""
        reader = self.reader(request.path, dataset)
        given = {"poses": request.poses, "topic": request.topic}
        for option, value in given.items():
            if value is not None and option not in reader.accepts:
                takers = [r.name for r in self._readers.values() if option in r.accepts]
                raise InputError(
                    f"--{option} {value}: the {reader.name} reader does not take it "
                    f"(only {', '.join(takers)})"
                )
        return reader, reader.open(request, progress)
