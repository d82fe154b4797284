"""Output folders are checked before the work (the check dslr shares, in scanio.locations)."""

from scanio.locations import require_writable_folder

__all__ = ["require_writable_folder"]
