"""Output folders are checked before the work: a run that takes minutes must not fail at its last write."""

from __future__ import annotations

import tempfile
from pathlib import Path

from slameval.errors import InputError


def require_writable_folder(path: Path, option: str) -> Path:
    """Create folder `path` if missing and check that a file can be written in it.

    InputError naming the command-line `option` (e.g. "--out") and the path when it is an existing file, its
    parent is a file, the file system is read-only, or permissions forbid writing."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{option} {path}: exists and is not a folder") from None
    except OSError as err:
        raise InputError(f"{option} {path}: cannot create the folder ({err.strerror})") from None
    try:
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        raise InputError(f"{option} {path}: cannot write there ({err.strerror})") from None
    return path
