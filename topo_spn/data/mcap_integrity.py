"""CRC integrity of MCAP bag files: written by this package, checked before any read.

MCAP carries optional CRC-32s: one per chunk over its uncompressed records, and one over
the whole data section (in the Data End record). The rosbags writer leaves both at 0
("not computed"), and its reader checks neither, so a single flipped bit in a bag went
unnoticed by ``topo-spn train``, which then overwrote a model with one trained on damaged
data. :func:`seal` fills in both CRCs of a finished file in place (fixed-size fields,
nothing moves); :func:`verify` checks every CRC a file carries (its own bags and those of
``ros2 bag record``) and names the first bad record. A CRC of 0 means "not computed" and is
not checked, as the format says; compressed chunks are checked only through the data
section CRC (no zstd / lz4 decoder is assumed here).

Layout (mcap.dev/spec): magic (8 bytes), then records of opcode (1 byte), length
(uint64 LE) and content, up to the Data End record (opcode 0x0F, content: uint32 CRC of
every byte from the start of the file to that record).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from topo_spn.data.errors import DataError

MAGIC = b"\x89MCAP0\r\n"
CHUNK, DATA_END = 0x06, 0x0F
_RECORD = struct.Struct("<BQ")
_CHUNK_FIXED = struct.Struct("<QQQI")  # message start / end time, uncompressed size, uncompressed CRC


class McapIntegrityError(DataError, ValueError):
    """A bag file's bytes are damaged or its structure is not MCAP; the message says where."""


@dataclass(frozen=True)
class _Chunk:
    crc_offset: int  # file offset of the uncompressed_crc field
    crc: int
    compressed: bool
    records: slice  # file byte range of the (uncompressed) records


def _scan(data: bytes | bytearray, path: Path) -> tuple[list[_Chunk], int]:
    """The chunks, and the offset of the Data End record."""
    if data[:8] != MAGIC:
        raise McapIntegrityError(f"{path}: not an MCAP file (bad magic)")
    chunks, pos = [], 8
    while pos + _RECORD.size <= len(data):
        opcode, length = _RECORD.unpack_from(data, pos)
        content = pos + _RECORD.size
        if content + length > len(data):
            raise McapIntegrityError(f"{path}: record at byte {pos} runs past the end of the file (truncated)")
        if opcode == DATA_END:
            return chunks, pos
        if opcode == CHUNK:
            _, _, _, crc = _CHUNK_FIXED.unpack_from(data, content)
            name_length = struct.unpack_from("<I", data, content + _CHUNK_FIXED.size)[0]
            name_end = content + _CHUNK_FIXED.size + 4 + name_length
            records_length = struct.unpack_from("<Q", data, name_end)[0]
            start = name_end + 8
            if start + records_length > content + length:
                raise McapIntegrityError(f"{path}: chunk at byte {pos} is malformed")
            compressed = bytes(data[content + _CHUNK_FIXED.size + 4 : name_end]) != b""
            chunks.append(_Chunk(content + 24, crc, compressed, slice(start, start + records_length)))
        pos = content + length
    raise McapIntegrityError(f"{path}: no Data End record (truncated file)")


def seal(path: Path) -> None:
    """Compute and write the chunk and data-section CRCs of the MCAP file at ``path``."""
    path = Path(path)
    data = bytearray(path.read_bytes())
    chunks, data_end = _scan(data, path)
    for chunk in chunks:
        if not chunk.compressed:
            struct.pack_into("<I", data, chunk.crc_offset, zlib.crc32(data[chunk.records]))
    struct.pack_into("<I", data, data_end + _RECORD.size, zlib.crc32(data[:data_end]))
    with path.open("r+b") as file:
        file.write(data)


def verify(path: Path) -> None:
    """Raise :class:`McapIntegrityError` naming the first record whose CRC does not match."""
    path = Path(path)
    data = path.read_bytes()
    chunks, data_end = _scan(data, path)
    for number, chunk in enumerate(chunks):
        if chunk.crc and not chunk.compressed and zlib.crc32(data[chunk.records]) != chunk.crc:
            raise McapIntegrityError(f"{path}: chunk {number} (byte {chunk.records.start}) fails its CRC: the bag is damaged")
    (expected,) = struct.unpack_from("<I", data, data_end + _RECORD.size)
    if expected and zlib.crc32(data[:data_end]) != expected:
        raise McapIntegrityError(f"{path}: the data section fails its CRC: the bag is damaged")
