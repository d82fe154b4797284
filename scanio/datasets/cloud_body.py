"""Whether a PLY or PCD scan's body holds the points its header declares. Open3D reads a file cut short or
with text that is not numbers as far as it can, prints an error and returns the declared number of points
anyway (the rest zeros), so the body is checked against the header before Open3D reads it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanio.errors import InputError

# Bytes of each PLY scalar type, by both of the names the format allows.
PLY_SIZES = {
    **dict.fromkeys(("char", "uchar", "int8", "uint8"), 1),
    **dict.fromkeys(("short", "ushort", "int16", "uint16"), 2),
    **dict.fromkeys(("int", "uint", "int32", "uint32", "float", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}


def check_cloud_body(path: Path) -> None:
    """InputError naming the PLY or PCD file `path` when its body holds fewer points than its header
    declares, or (ASCII) lines that are not the declared numbers. A header it cannot parse is left to the
    reader (Open3D) to refuse."""
    path = Path(path)
    raw = path.read_bytes()
    if path.suffix.lower() == ".ply":
        declared = _ply_layout(raw)
    else:
        declared = _pcd_layout(raw)
    if declared is None:
        return
    kind, count, record, body, header_lines = declared
    if kind == "ascii":
        _check_ascii_rows(path, body, count, record, header_lines)
        return
    needed, have = count * record, len(body)
    if kind == "binary_compressed":  # PCD: uint32 compressed and uncompressed sizes, then the LZF data
        compressed, have = np.frombuffer(body[:8].ljust(8, b"\0"), dtype="<u4").tolist()
        if len(body) < 8 + compressed:
            have = 0  # a cut LZF block decompresses to nothing
    if have < needed:
        raise InputError(
            f"{path}: cut short: its header declares {count} points of {record} bytes ({needed} bytes of "
            f"{kind} data), the file holds {have} bytes of them"
        )


def _header(raw: bytes, last: bytes) -> tuple[list[list[str]], bytes] | None:
    """The header lines (split into words) up to and including the one starting with `last`, and the body
    after it; None when there is no such line."""
    lines: list[list[str]] = []
    start = 0
    while True:
        end = raw.find(b"\n", start)
        if end < 0:
            return None
        words = raw[start:end].decode("ascii", errors="replace").split()
        start = end + 1
        lines.append(words)
        if words and words[0] == last.decode():
            return lines, raw[start:]


def _ply_layout(raw: bytes) -> tuple[str, int, int, bytes, int] | None:
    """(ascii or binary, vertex count, bytes or numbers per vertex, body, header lines) of a PLY file whose
    vertex element comes first (as in every point cloud), None when the header does not say."""
    header = _header(raw, b"end_header") if raw.startswith(b"ply") else None
    if header is None:
        return None
    lines, body = header
    formats = [words[1] for words in lines if len(words) > 1 and words[0] == "format"]
    elements = [i for i, words in enumerate(lines) if words[:1] == ["element"]]
    if not formats or not elements or lines[elements[0]][1:2] != ["vertex"] or len(lines[elements[0]]) < 3:
        return None
    after = elements[1] if len(elements) > 1 else len(lines)
    properties = [words for words in lines[elements[0] + 1 : after] if words[:1] == ["property"]]
    if not lines[elements[0]][2].isdigit() or any(len(p) != 3 or p[1] not in PLY_SIZES for p in properties):
        return None  # a list property (or an unknown type): no fixed size per vertex
    count = int(lines[elements[0]][2])
    if formats[0] == "ascii":
        return "ascii", count, len(properties), body, len(lines)
    return "binary", count, sum(PLY_SIZES[p[1]] for p in properties), body, len(lines)


def _pcd_layout(raw: bytes) -> tuple[str, int, int, bytes, int] | None:
    """(ascii, binary or binary_compressed, POINTS, bytes or numbers per point, body, header lines) of a PCD
    file, None when the header does not say."""
    header = _header(raw, b"DATA")
    if header is None:
        return None
    lines, body = header
    fields = {words[0]: words[1:] for words in lines if words and not words[0].startswith("#")}
    try:
        count = int(fields["POINTS"][0])
        sizes = [int(v) for v in fields["SIZE"]]
        counts = [int(v) for v in fields.get("COUNT", ["1"] * len(sizes))]
        kind = fields["DATA"][0]
    except (KeyError, IndexError, ValueError):
        return None
    if kind == "ascii":
        return "ascii", count, sum(counts), body, len(lines)
    if kind not in ("binary", "binary_compressed"):
        return None
    return kind, count, sum(s * c for s, c in zip(sizes, counts, strict=False)), body, len(lines)


def _check_ascii_rows(path: Path, body: bytes, count: int, numbers: int, header_lines: int) -> None:
    """InputError unless the first `count` non-empty lines of `body` hold `numbers` numbers each."""
    rows = 0
    for lineno, line in enumerate(body.split(b"\n"), header_lines + 1):
        if rows == count:
            return
        words = line.split()
        if not words:
            continue
        try:
            if len(words) != numbers:
                raise ValueError
            for word in words:
                float(word)
        except ValueError:
            raise InputError(f"{path}:{lineno}: expected a point of {numbers} numbers") from None
        rows += 1
    if rows < count:
        raise InputError(f"{path}: cut short: its header declares {count} points, the file holds {rows}")
