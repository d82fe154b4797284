"""Output folders are checked before the work: a run that takes minutes must not fail at its last write."""

from __future__ import annotations

from pathlib import Path

from scanio.atomic_files import unwritable_reason
from scanio.errors import InputError


def require_writable_folder(path: Path, option: str) -> Path:
    """Check that files can be written into folder `path` (created by the writers when missing).

    InputError naming the command-line `option` (e.g. "--out") and the path when it, or a folder above it,
    is a file, the file system is read-only, or permissions forbid writing."""
    reason = unwritable_reason(path)
    if reason is not None:
        raise InputError(f"{option} {path}: cannot write there ({reason})")
    return Path(path)
