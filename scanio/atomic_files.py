"""Atomic writes: a file or folder is built under a temporary name beside its destination and renamed into
place only when complete, so an interrupted writer never leaves a result that looks finished.

Standard library only (used for KITTI sequences, run folders, sweeps, weights and caches); POSIX (flock).
Temporary names are `.<name>.partial-*`. A staged folder belongs to its writer alone: `staged_dir` holds the
destination's lock from before it creates its temp folder until that folder is published or removed. A second
writer of the same destination waits for the first; the clean-up of stale temp folders of earlier interrupted
writers runs under the lock, so it never removes a live one. The lock is an flock on a file named after the
destination's absolute path in a per-user folder (`lock_file`), so the destination's folder holds nothing but
results and temp folders; writers of one user take turns. The kernel drops an flock when its holder dies (kill
-9 included): a crash leaves a stale temp folder (removed by the next writer) and lock file (reused), never a
held lock. A released lock's file is removed, and so are the folders above the destination that taking the
lock created, when nothing was published into them (a failed run leaves no empty OUT/SEQ/).
"""

from __future__ import annotations

import errno
import fcntl
import glob
import hashlib
import os
import shutil
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

PARTIAL_MARK = ".partial-"
OLD_MARK = ".old-"  # a previous version moved aside while publishing


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def usual_mode(path: Path, directory: bool) -> None:
    """Give a temp file/folder the mode a plain open()/mkdir() would (mkstemp/mkdtemp make them private)."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def make_parents(path: Path) -> list[Path]:
    """Create the missing folders above `path`, but never a staging folder (`.<name>.partial-*`); return
    those it created, outermost first.

    A staging folder that is gone was removed under its writer: FileNotFoundError naming it, so the writer
    fails instead of filling a half-empty copy that would then be published. Folders are made one level at
    a time, so one removed while this runs is not recreated either.
    """
    missing = []
    folder = Path(path).parent
    while not folder.is_dir():
        if folder.name.startswith(".") and PARTIAL_MARK in folder.name:
            raise FileNotFoundError(errno.ENOENT, "staging folder removed while being written", str(folder))
        missing.append(folder)
        folder = folder.parent
    made = []
    for folder in reversed(missing):
        with suppress(FileExistsError):
            folder.mkdir()
            made.append(folder)
    return made


def _remove_empty(folders: list[Path]) -> None:
    """Remove `folders` (outermost first, as make_parents returns them) from the innermost out, as long as
    they are empty: a writer that published nothing leaves no empty folder it made behind."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:  # not empty (a result, or another writer's temp folder), or gone
            return


def _beside(path: Path, create: Callable[[], T]) -> T:
    """create() a temp entry in `path`'s folder, made first if missing; made again if, in between, a writer
    that had made it removed it empty (_remove_empty)."""
    while True:
        make_parents(path)
        try:
            return create()
        except FileNotFoundError:
            if Path(path).parent.is_dir():
                raise


@contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """Yield a temp file name beside `path`; on a clean exit it is renamed to `path`, else removed.

    Missing parent folders are created (see make_parents: a vanished staging folder is an error)."""
    path = Path(path)
    fd, tmp_name = _beside(
        path,
        lambda: tempfile.mkstemp(prefix=f".{path.name}{PARTIAL_MARK}", suffix=path.suffix, dir=path.parent),
    )
    os.close(fd)
    tmp = Path(tmp_name)
    usual_mode(tmp, directory=False)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def unwritable_reason(folder: Path) -> str | None:
    """Why no file can be created in `folder` (or, while it does not exist, in the nearest existing folder
    above it: the writers create the rest), or None when one can. Outputs are checked with this before
    the work. The probe is an unnamed temporary file: nothing is left behind, and root, who ignores
    permission bits, still meets a read-only file system."""
    existing = Path(folder)
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a folder"
    try:
        with tempfile.TemporaryFile(dir=existing):
            return None
    except OSError as err:
        return err.strerror or type(err).__name__


def lock_file(path: Path) -> Path:
    """The lock file of destination `path`: TMPDIR/dslr-locks-UID/<sha256 of its absolute path>.lock.

    The folder is made private (0700) on first use; PermissionError if it exists but is not this user's own.
    """
    folder = Path(tempfile.gettempdir()) / f"dslr-locks-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    info = os.lstat(folder)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise PermissionError(errno.EACCES, "lock folder not private to this user", str(folder))
    absolute = Path(path).parent.resolve() / Path(path).name
    return folder / f"{hashlib.sha256(str(absolute).encode()).hexdigest()}.lock"


# Per thread: lock file -> the descriptor holding its flock. Another thread opens its own descriptor, and
# flocks on two descriptors exclude each other even within one process.
_held = threading.local()


def _file_id(path: str) -> tuple[int, int] | None:
    try:
        info = os.stat(path)
    except FileNotFoundError:
        return None
    return info.st_dev, info.st_ino


def _acquire(lock: str, on_wait: Callable[[], None] | None) -> int:
    """A descriptor holding the flock of the file now at `lock` (created if missing)."""
    waited = False
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if on_wait is not None and not waited:
                    on_wait()
                    waited = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            info = os.fstat(fd)
            # The previous holder removes the file before it lets go: then this inode locks nothing.
            if _file_id(lock) == (info.st_dev, info.st_ino):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


@contextmanager
def destination_lock(path: Path, on_wait: Callable[[], None] | None = None) -> Iterator[None]:
    """Hold the lock of destination `path` within the block, first waiting (without limit) while another
    thread or process holds it; `on_wait()` is called once before such a wait.

    Re-entrant within one thread: `staged_dir(path)` inside the block takes the same lock, so a caller can
    decide under the lock whether the finished `path` is what it needs before staging a new one.
    """
    path = Path(path)
    made = make_parents(path)
    lock = str(lock_file(path))
    held: dict[str, int] = _held.__dict__.setdefault("locks", {})
    if lock in held:
        yield
        return
    held[lock] = _acquire(lock, on_wait)
    try:
        yield
    finally:
        _remove_empty(made)
        fd = held.pop(lock)
        with suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)


@contextmanager
def staged_dir(path: Path) -> Iterator[Path]:
    """Yield a temp folder beside `path`; on a clean exit it replaces `path` (an old `path` is moved aside
    first, then deleted), else it vanishes.

    Holds `destination_lock(path)` throughout, so concurrent writers of `path` take turns (the later one
    publishes last) and the temp folders of earlier interrupted writes (`.<name>.partial-*`, `.<name>.old-*`),
    which no live writer can own while the lock is held, are removed first.
    """
    path = Path(path)
    with destination_lock(path):
        for mark in (PARTIAL_MARK, OLD_MARK):
            for stale in path.parent.glob(f".{glob.escape(path.name)}{mark}*"):
                shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(
            _beside(path, lambda: tempfile.mkdtemp(prefix=f".{path.name}{PARTIAL_MARK}", dir=path.parent))
        )
        usual_mode(tmp, directory=True)
        try:
            yield tmp
            old = None
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}{OLD_MARK}", dir=path.parent))
                os.replace(path, old / path.name)
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
