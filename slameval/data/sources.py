"""Where a sequence comes from: the KITTI root on disk, or SimTown, generated on first use."""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from slameval.data.kitti import METADATA_FILE, KittiSequence, normalize_sequence_id, sequence_dir
from slameval.data.location import data_root
from slameval.data.simtown import (
    BUILTIN_IDS,
    GENERATOR,
    GENERATOR_VERSION,
    SimTownConfig,
    builtin_config,
    generate_sequence,
)
from slameval.errors import InputError


def _metadata_of(seq_dir: Path) -> dict:
    """A sequence folder's metadata.json ({} if it has none or it is unreadable)."""
    try:
        meta = json.loads((seq_dir / METADATA_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def _generator_of(seq_dir: Path) -> tuple[str | None, str | None]:
    """(generator, generator_version) from a sequence folder's metadata.json, (None, None) if it has none."""
    meta = _metadata_of(seq_dir)
    return meta.get("generator"), meta.get("generator_version")


def written_from(root: Path, seq: str, config: SimTownConfig) -> bool:
    """Whether sequence `seq` under root was written by this SimTown version from exactly `config`."""
    meta = _metadata_of(sequence_dir(root, seq))
    same_version = (meta.get("generator"), meta.get("generator_version")) == (GENERATOR, GENERATOR_VERSION)
    return same_version and meta.get("config") == config.model_dump(mode="json")


def foreign_sequences(root: Path) -> list[str]:
    """Sequences under root/sequences that SimTown did not write (no metadata.json naming it)."""
    folder = Path(root) / "sequences"
    if not folder.is_dir():
        return []
    foreign = []
    for seq_dir in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if _generator_of(seq_dir)[0] != GENERATOR:
            foreign.append(seq_dir.name)
    return foreign


def generate_with_progress(config: SimTownConfig, root: Path) -> list[str]:
    """Generate a SimTown sequence under root with a progress bar on stderr; the ids written."""
    columns = (
        TextColumn("SimTown {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("scans"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(config.seq, total=None)
        return generate_sequence(
            config, root, lambda done, total: bar.update(task, completed=done, total=total)
        )


def open_sequence(seq: str, data: Path | None = None) -> KittiSequence:
    """The sequence `seq` under the data root (data_root(data)). A built-in SimTown id that is missing, or
    was written by another generator version, is generated there first (with a progress bar), unless the
    root holds sequences SimTown did not write (a real KITTI root: then InputError). The static run
    "<id>_static" of a built-in id is generated with its sequence."""
    root = data_root(data)
    sid = normalize_sequence_id(seq)
    base = sid.removesuffix("_static")
    seq_dir = sequence_dir(root, sid)
    if seq_dir.is_dir():
        generator, version = _generator_of(seq_dir)
        if base not in BUILTIN_IDS or generator != GENERATOR or version == GENERATOR_VERSION:
            return KittiSequence(root, sid)
    if base not in BUILTIN_IDS:
        raise InputError(
            f"no sequence {sid} under {root}, and {sid!r} is not a built-in SimTown id "
            f"(built-in: {', '.join(BUILTIN_IDS)})"
        )
    foreign = foreign_sequences(root)
    if foreign:
        raise InputError(
            f"no sequence {sid} under {root} (it holds sequences SimTown did not write, e.g. {foreign[0]}, "
            "so SimTown does not generate into it)"
        )
    generate_with_progress(builtin_config(base, static_run=True if base != sid else None), root)
    return KittiSequence(root, sid)
