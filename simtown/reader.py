"""SimTown as a scan source: the dataset reader that reads its sequences and generates a built-in one on first
use, and the rules that keep it from writing into a folder it did not write (a KITTI download, the user's
scans). Registered like any other reader by whoever builds a registry (slameval.data.sources)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

from scanio.atomic_files import destination_lock
from scanio.datasets import DatasetReader, SourceRequest
from scanio.errors import InputError
from scanio.kitti import KittiSequence, normalize_sequence_id, sequence_dir
from scanio.progress import Progress
from simtown.catalogue import (
    BUILTIN_IDS,
    GENERATOR,
    GENERATOR_VERSION,
    SimTownConfig,
    builtin_config,
    is_builtin,
)
from simtown.generator import generate_sequence, sequence_metadata


def _generator_of(seq_dir: Path) -> tuple[str | None, str | None]:
    """(generator, generator_version) from a sequence folder's metadata.json, (None, None) if it has none."""
    meta = sequence_metadata(seq_dir)
    return meta.get("generator"), meta.get("generator_version")


def holds_frames(seq_dir: Path, frames: int | None) -> bool:
    """Whether a SimTown sequence folder holds the first `frames` frames of its drive (None: all of them):
    it was generated whole, with at least that many frames, or up to the end of the drive."""
    meta = sequence_metadata(seq_dir)
    config = meta.get("config")
    limit = config.get("frames") if isinstance(config, dict) else None
    written = meta.get("frames")
    if limit is None or not isinstance(written, int):
        return True
    return written < limit or (frames is not None and frames <= written)


def written_from(root: Path, seq: str, config: SimTownConfig) -> bool:
    """Whether sequence `seq` under root was written by this SimTown version from exactly `config`."""
    meta = sequence_metadata(sequence_dir(root, seq))
    same_version = (meta.get("generator"), meta.get("generator_version")) == (GENERATOR, GENERATOR_VERSION)
    return same_version and meta.get("config") == config.model_dump(mode="json")


# Root entries SimTown's own tools write besides sequences/ and poses/ (range-image caches of earlier
# `dslr eval` versions).
OWN_ROOT_ENTRIES = ("dslr-cache",)


def foreign_entries(root: Path) -> list[Path]:
    """What under root SimTown did not write: sequence folders without SimTown's metadata.json, pose files
    of any other sequence, and every other entry (hidden temp and lock files of our atomic writers aside)."""
    root = Path(root)
    if not root.is_dir():
        return []
    visible = lambda folder: sorted(p for p in folder.iterdir() if not p.name.startswith("."))  # noqa: E731
    own_sequences: set[str] = set()
    foreign: list[Path] = []
    sequences, poses = root / "sequences", root / "poses"
    if sequences.is_dir():
        for seq_dir in visible(sequences):
            if seq_dir.is_dir() and _generator_of(seq_dir)[0] == GENERATOR:
                own_sequences.add(seq_dir.name)
            else:
                foreign.append(seq_dir)
    if poses.is_dir():
        foreign += [f for f in visible(poses) if f.suffix != ".txt" or f.stem not in own_sequences]
    foreign += [p for p in visible(root) if p not in (sequences, poses) and p.name not in OWN_ROOT_ENTRIES]
    return foreign


def check_generation_root(root: Path) -> None:
    """InputError unless SimTown may write into root: a folder (or nothing yet) holding only what SimTown
    wrote, so that no file the user owns (a KITTI download, a poses folder, other scans) is ever replaced."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: not a folder (the data root holds sequences/ and poses/)")
    foreign = foreign_entries(root)
    if foreign:
        first = foreign[0]
        # a poses file left behind by a deleted sequence, in a root that SimTown's sequences show is its own
        orphan = (
            first.parent == root / "poses"
            and not (root / "sequences" / first.stem).exists()
            and any(_generator_of(d)[0] == GENERATOR for d in (root / "sequences").glob("*/"))
        )
        hint = (
            f" (if you deleted the folder sequences/{first.stem} SimTown wrote, delete this poses file too)"
            if orphan
            else ""
        )
        raise InputError(
            f"{root} holds {first}, which SimTown did not write, so SimTown does not write there; "
            f"give another --data folder{hint}"
        )


def is_simtown_root(path: Path | None) -> bool:
    """Whether `path` is where SimTown sequences are read (and, for the default root, generated): None (the
    default root), a path that does not exist yet, or a folder holding only what SimTown wrote."""
    if path is None:
        return True
    path = Path(path)
    return not path.exists() or (path.is_dir() and not foreign_entries(path))


def open_simtown(
    request: SourceRequest,
    progress: Progress | None = None,
    *,
    default_root: Callable[[], Path],
    warn: Callable[[str], None],
) -> KittiSequence:
    """The sequence `request.seq` under the data root (`request.path`, else `default_root()`); `warn` tells
    the user of an outdated sequence read as it is.

    Reading never writes into a folder the user named: with a path given (--data), a missing sequence is an
    InputError (`slameval simulate --data` generates built-in ones there), and a built-in sequence written
    by another SimTown version is read as it is, with a warning. Without one (the default root,
    $SLAMEVAL_DATA or the per-user cache), a missing or outdated built-in SimTown id is generated there first
    (reported to `progress`), if that root holds only what SimTown wrote: its first `request.frames` frames
    (None: all), extended later when more are asked for (holds_frames). The static run "<id>_static" of a
    built-in id is generated with its sequence."""
    seq, data = request.seq, request.path
    root = default_root() if data is None else Path(data)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: not a folder (--data names a KITTI odometry root)")
    sid = normalize_sequence_id(seq)
    base = sid.removesuffix("_static")
    seq_dir = sequence_dir(root, sid)
    if seq_dir.is_dir():
        generator, version = _generator_of(seq_dir)
        current = version == GENERATOR_VERSION and (data is not None or holds_frames(seq_dir, request.frames))
        if not is_builtin(base) or generator != GENERATOR or current:
            return KittiSequence(root, sid)
        if data is not None:
            warn(
                f"{seq_dir}: written by SimTown version {version}, this is version {GENERATOR_VERSION}; "
                f"reading it as it is (`slameval simulate --data {root} --seq {base} --force` regenerates)"
            )
            return KittiSequence(root, sid)
    if not is_builtin(base):
        raise InputError(
            f"no sequence {sid} under {root}, and {sid!r} is not a built-in SimTown id "
            f"(built-in: {', '.join(BUILTIN_IDS)}, and <id>-t<K> for traffic seed K)"
        )
    if data is not None:
        foreign = foreign_entries(root)
        remedy = (
            f"it holds {foreign[0]}, not a SimTown root"
            if foreign
            else f"`slameval simulate --data {root} --seq {base}` generates the built-in one there"
        )
        raise InputError(
            f"no sequence {sid} under {root} (reading commands never write into a folder named by --data; "
            f"{remedy})"
        )
    try:
        check_generation_root(root)
    except InputError as err:
        raise InputError(f"no sequence {sid} under {root}, and {err}") from None
    # Two processes asking for the same missing sequence: the second waits, then reads what the first wrote.
    with destination_lock(sequence_dir(root, base)):
        if _generator_of(seq_dir)[1] != GENERATOR_VERSION or not holds_frames(seq_dir, request.frames):
            config = builtin_config(base, frames=request.frames, static_run=True if base != sid else None)
            generate_sequence(config, root, progress)
    return KittiSequence(root, sid)


def simtown_reader(default_root: Callable[[], Path], warn: Callable[[str], None]) -> DatasetReader:
    """SimTown's reader (open_simtown): it claims no --data (the default root, `default_root()`), a path
    that does not exist yet, or a folder holding only what SimTown wrote; `warn` reaches the user."""
    return DatasetReader(
        name="simtown",
        summary="no --data, or a folder SimTown wrote",
        claims=is_simtown_root,
        open=functools.partial(open_simtown, default_root=default_root, warn=warn),
    )
