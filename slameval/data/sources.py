"""Where a sequence comes from: the KITTI root on disk, or SimTown, generated on first use."""

from __future__ import annotations

import json
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from slameval.data.kitti import METADATA_FILE, KittiSequence, normalize_sequence_id, sequence_dir
from slameval.data.location import data_root
from slameval.data.simtown import BUILTIN_IDS, GENERATOR, SimTownConfig, builtin_config, generate_sequence
from slameval.errors import InputError


def foreign_sequences(root: Path) -> list[str]:
    """Sequences under root/sequences that SimTown did not write (no metadata.json naming it)."""
    folder = Path(root) / "sequences"
    if not folder.is_dir():
        return []
    foreign = []
    for seq_dir in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
        try:
            generator = json.loads((seq_dir / METADATA_FILE).read_text()).get("generator")
        except (OSError, ValueError, AttributeError):
            generator = None
        if generator != GENERATOR:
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
    with Progress(*columns, transient=True) as bar:
        task = bar.add_task(config.seq, total=None)
        return generate_sequence(
            config, root, lambda done, total: bar.update(task, completed=done, total=total)
        )


def open_sequence(seq: str, data: Path | None = None) -> KittiSequence:
    """The sequence `seq` under the data root (data_root(data)). A missing built-in SimTown id is generated
    there first (with a progress bar), unless the root holds sequences SimTown did not write (a real KITTI
    root: then InputError). The static run "<id>_static" of a built-in id is generated with its sequence."""
    root = data_root(data)
    sid = normalize_sequence_id(seq)
    if sequence_dir(root, sid).is_dir():
        return KittiSequence(root, sid)
    base = sid.removesuffix("_static")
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
