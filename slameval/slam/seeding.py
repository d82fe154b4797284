"""Repeatable RANSAC in map-closures.

map-closures 2.2.0 exposes no seed: each call of its RansacAlignment2D seeds a std::mt19937 from a fresh
std::random_device, so two runs on the same scans can return different closure poses and inlier counts. Its
extension module imports std::random_device::_M_getval (the call that draws the seed) through its PLT; we
point that one GOT slot, in that one library only, at libc's rand() and call srand(seed) before each
detection. Linux/glibc x86-64 only; elsewhere `seeded_ransac` leaves RANSAC as it is and says so, once per
process (a warning on stderr), and a run records whether its RANSAC was seeded (metrics.json
`ransac_seeded`): candidates and their inlier counts may then differ between identical runs.
"""

from __future__ import annotations

import ctypes
import mmap
import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache

from slameval.errors import warn

_SEED_SYMBOL = b"_ZNSt13random_device9_M_getvalEv"
_SHT_RELA = 4
_SLOT_RELOCATIONS = (6, 7)  # R_X86_64_GLOB_DAT, R_X86_64_JUMP_SLOT


def _got_offset(library: str, symbol: bytes) -> int | None:
    """Offset (from the load base) of the GOT slot through which `library` calls `symbol`, or None."""
    with open(library, "rb") as file, mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as elf:
        if elf[:4] != b"\x7fELF" or elf[4] != 2:
            return None
        (section_offset,) = struct.unpack_from("<Q", elf, 0x28)
        entry_size, count = struct.unpack_from("<HH", elf, 0x3A)
        sections = [
            struct.unpack_from("<IIQQQQIIQQ", elf, section_offset + i * entry_size) for i in range(count)
        ]
        for _, kind, _, _, offset, size, link, _, _, rela_size in sections:
            if kind != _SHT_RELA or rela_size == 0:
                continue
            symbols_offset, symbols_entry = sections[link][4], sections[link][9]
            names_offset = sections[sections[link][6]][4]
            for start in range(offset, offset + size, rela_size):
                slot, info, _ = struct.unpack_from("<QQq", elf, start)
                if info & 0xFFFFFFFF not in _SLOT_RELOCATIONS:
                    continue
                (name_offset,) = struct.unpack_from("<I", elf, symbols_offset + (info >> 32) * symbols_entry)
                end = elf.find(b"\0", names_offset + name_offset)
                if elf[names_offset + name_offset : end] == symbol:
                    return slot
    return None


def seed_slot_address() -> int | None:
    """Address of map-closures' GOT slot for random_device::_M_getval in this process (None if not found)."""
    if os.uname().machine != "x86_64":
        return None
    from map_closures.pybind import map_closures_pybind

    library = os.path.realpath(map_closures_pybind.__file__)
    offset = _got_offset(library, _SEED_SYMBOL)
    if offset is None:
        return None
    handle = ctypes.CDLL(library, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)._handle
    return ctypes.c_size_t.from_address(handle).value + offset  # glibc: a handle is a link_map, l_addr first


@cache
def _libc_seed() -> ctypes._CFuncPtr | None:
    """Route map-closures' random_device draws to libc rand(); returns libc's srand, or None if impossible."""
    slot = seed_slot_address()
    if slot is None:
        return None
    libc = ctypes.CDLL(None)
    page = os.sysconf("SC_PAGE_SIZE")
    libc.mprotect.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
    if libc.mprotect(slot - slot % page, page, mmap.PROT_READ | mmap.PROT_WRITE) != 0:
        return None
    ctypes.c_void_p.from_address(slot).value = ctypes.cast(libc.rand, ctypes.c_void_p).value
    libc.srand.argtypes = (ctypes.c_uint,)
    return libc.srand


def ransac_is_seeded() -> bool:
    """Whether `seeded_ransac` really fixes map-closures' RANSAC on this platform."""
    return _libc_seed() is not None


UNSEEDED = (
    "map-closures' RANSAC cannot be seeded on this platform (the seed hook needs Linux x86-64 with glibc): "
    "loop-closure candidates may differ between identical runs"
)


@cache
def _warn_unseeded() -> None:
    warn(UNSEEDED)


@contextmanager
def seeded_ransac(seed: int) -> Iterator[None]:
    """Within the block, map-closures' RANSAC draws repeat for the same seed where the platform allows;
    elsewhere it runs unseeded, with a warning (once per process)."""
    srand = _libc_seed()
    if srand is None:
        _warn_unseeded()
    else:
        srand(seed & 0xFFFFFFFF)
    yield
