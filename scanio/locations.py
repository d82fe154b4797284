"""Where data and outputs live, one rule for slameval and dslr alike: the data root (--data, else
$SLAMEVAL_DATA, else the per-user cache), the per-user cache folders, and the checks, before the work, that an
output can be written (a run that takes minutes must not fail at its last write)."""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs

from scanio.atomic_files import unwritable_reason
from scanio.errors import InputError


def user_cache(name: str) -> Path:
    """The per-user cache folder `name` ("simtown", "dslr-cache"): $XDG_CACHE_HOME/slameval/NAME or
    ~/.cache/slameval/NAME."""
    return Path(platformdirs.user_cache_dir("slameval")) / name


def data_root(data: Path | None = None) -> Path:
    """The KITTI-layout root to read sequences from (and to generate built-in sequences into)."""
    if data is not None:
        return Path(data)
    env = os.environ.get("SLAMEVAL_DATA")
    return Path(env) if env else user_cache("simtown")


def require_writable_folder(path: Path, option: str) -> Path:
    """Check that files can be written into folder `path` (created by the writers when missing).

    InputError naming the command-line `option` (e.g. "--out") and the path when it, or a folder above it,
    is a file, the file system is read-only, or permissions forbid writing."""
    _require_writable(path, path, option)
    return Path(path)


def require_writable_file(path: Path, option: str) -> Path:
    """Check that file `path` can be written: not a folder, in a place files can be written into (InputError
    naming `option` and the path otherwise)."""
    if Path(path).is_dir():
        raise InputError(f"{option} {path}: is a folder; name a file")
    _require_writable(Path(path).parent, path, option)
    return Path(path)


def _require_writable(folder: Path, named: Path, option: str) -> None:
    reason = unwritable_reason(folder)
    if reason is not None:
        raise InputError(f"{option} {named}: cannot write there ({reason})")
