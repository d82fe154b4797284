"""What the `dslr` commands share: several values after one flag, the options of the data they read, the
range-image cache, and writing a report file."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated, Any, get_args

import typer
from pydantic import Field
from pydantic.fields import FieldInfo

from configtree import FieldFlag, MultiValueCommand
from dslr.data import DataConfig, SequenceImages, load_sequence
from scanio.atomic_files import atomic_file, unwritable_reason
from scanio.locations import require_writable_folder, user_cache


class DslrCommand(MultiValueCommand):
    """A command whose --seq, --uda-seq and --set take several space-separated values (as slameval's)."""

    multi_value_options = ("--seq", "--uda-seq", "--real-seq", "--set", "--stages")


class OptionError(ValueError):
    """An option that does not fit the others or names nothing usable; the message names the option."""


# Fields of the data the commands read (a command's config declares its own default where it differs:
# `frames: Frames = 30`); DataRoot and CacheFolder are the SimTown root and cache of train and eval.
DataRoot = Annotated[
    Path | None,
    Field(
        description="KITTI-layout root holding the SimTown sequences (sequences/NN/velodyne, "
        "velodyne_static, labels). Default: $SLAMEVAL_DATA, else the per-user cache where `slameval "
        "simulate` writes them."
    ),
]
Frames = Annotated[
    int | None, Field(ge=1, description="At most this many frames per sequence. Default: all.")
]
Stride = Annotated[int, Field(ge=1, description="Use every N-th frame of each sequence.")]
CacheFolder = Annotated[
    Path | None,
    Field(
        description="Folder for cached range-image tensors (.npz; a speed-up only). Default: the per-user "
        "cache, $XDG_CACHE_HOME/slameval/dslr-cache or ~/.cache/slameval/dslr-cache (never inside --data). A "
        "folder named here that cannot be written is an error; when the default one cannot be written, a "
        "warning says so and the run goes on without a cache."
    ),
]


# The flags of those fields in the commands whose config holds them (eval, eval-seg).
SEQ_FLAG = FieldFlag("--seq", "seq", aliases=("-s",))
FRAMES_FLAG = FieldFlag("--frames", "frames", aliases=("-n", "--n-scans"))


def description(field_type: Any) -> str:
    """The description of an annotated field type above (DataRoot), for a plain typer option's help."""
    return next(a.description for a in get_args(field_type)[1:] if isinstance(a, FieldInfo))


# The same as plain typer options, for `dslr train` (its tree is the TrainConfig it records in the weights).
DataDir = Annotated[Path | None, typer.Option("--data", help=description(DataRoot), show_default=False)]
FramesOpt = Annotated[
    int | None, typer.Option("--frames", "-n", "--n-scans", min=1, help=description(Frames))
]
StrideOpt = Annotated[int, typer.Option("--stride", min=1, help=description(Stride))]
CacheOpt = Annotated[Path | None, typer.Option("--cache", help=description(CacheFolder), show_default=False)]


def cache_folder(cache: Path | None) -> Path | None:
    """The range-image cache folder: --cache, else the per-user cache (the data root is the user's and may be
    a read-only KITTI copy: never written). An unusable --cache is an error; an unwritable default cache is
    only a lost speed-up: one warning, and None (no caching)."""
    if cache is not None:
        return require_writable_folder(cache, "--cache")
    folder = user_cache("dslr-cache")
    reason = unwritable_reason(folder)
    if reason is None:
        return folder
    logging.getLogger(__name__).warning(
        "cannot write the range-image cache %s (%s); going on without it (--cache names another)",
        folder,
        reason,
    )
    return None


def load_sequences(
    root: Path, ids: list[str], config: DataConfig, cache: Path | None
) -> list[SequenceImages]:
    """The range images of sequences `ids` under `root`."""
    return [load_sequence(root, seq, config, cache) for seq in ids]


def write_text(path: Path, text: str) -> None:
    """Write a report file atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)  # checked writable before the work; atomic_file need not
    with atomic_file(path) as tmp:
        tmp.write_text(text)
