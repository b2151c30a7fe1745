"""A versioned, pickle-free model file: JSON header + raw little-endian tensors + checksum.

Layout (all integers little-endian)::

    b"TOPOSPN\\0" | u32 container version | u64 header length | header (UTF-8 JSON) | payload

The header holds ``kind`` and ``kind_version`` (what the file is, e.g. one SPN), free JSON
``metadata`` (configs), a table of tensors (name, dtype, shape, offset, nbytes into the
payload) and the payload's SHA-256.  Reading parses JSON and copies bytes with numpy only,
so a hostile file can at worst raise :class:`SPNFormatError`, never run code.  Writes go to a
temporary file in the same folder and are renamed into place (atomic on POSIX).

Several SPNs fit in one file: put each :func:`spn_to_state` metadata under its own key and
prefix its tensor names, e.g. ``{"pair": meta}`` with tensors ``"pair/inputs.logits"``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import struct
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from topo_spn.errors import TopoSpnError
from topo_spn.spn.model import SPN
from topo_spn.spn.structure import SPNConfig

MAGIC = b"TOPOSPN\x00"
CONTAINER_VERSION = 1
SPN_KIND = "topo_spn.spn"
SPN_KIND_VERSION = 1
_PREAMBLE = struct.Struct("<8sIQ")
_DTYPES: dict[torch.dtype, str] = {
    torch.float32: "<f4",
    torch.float64: "<f8",
    torch.int64: "<i8",
    torch.int32: "<i4",
    torch.uint8: "|u1",
    torch.bool: "|b1",
}
_NUMPY_DTYPES = {name: np.dtype(name) for name in _DTYPES.values()}


class SPNFormatError(TopoSpnError, ValueError):
    """A model file cannot be used; the subclasses say why. The base of every error of
    :mod:`topo_spn.spn` (all are about files), so the engine needs no other."""


class SPNCorruptFileError(SPNFormatError):
    """Not a model file, truncated, malformed header or checksum mismatch."""


class SPNVersionError(SPNFormatError):
    """The file was written in another (container or kind) format version."""


class SPNKindError(SPNFormatError):
    """The file holds another kind of model than the caller asked for."""


class SPNShapeError(SPNFormatError):
    """The tensors do not fit the structure described by the file's config."""


@dataclass(frozen=True)
class Archive:
    """The content of one model file."""

    kind: str
    kind_version: int
    metadata: dict[str, Any]
    tensors: dict[str, Tensor]


def write_archive(path: str | os.PathLike[str], archive: Archive) -> None:
    """Write ``archive`` atomically to ``path`` (metadata must be JSON-serialisable)."""
    table, chunks, offset = [], [], 0
    for name, tensor in archive.tensors.items():
        if tensor.dtype not in _DTYPES:
            raise TypeError(f"tensor {name!r}: dtype {tensor.dtype} cannot be stored")
        array = tensor.detach().cpu().contiguous().numpy().astype(_DTYPES[tensor.dtype], copy=False)
        data = array.tobytes()
        entry = {"name": name, "dtype": _DTYPES[tensor.dtype], "shape": list(array.shape), "offset": offset}
        table.append({**entry, "nbytes": len(data)})
        chunks.append(data)
        offset += len(data)
    payload = b"".join(chunks)
    header = {
        "kind": archive.kind,
        "kind_version": archive.kind_version,
        "metadata": archive.metadata,
        "tensors": table,
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
    }
    header_bytes = json.dumps(header, allow_nan=False, sort_keys=True).encode()
    target = Path(path)
    remove_stale_temporaries(target)
    fd, temp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would make the model unreadable to other users
        with os.fdopen(fd, "wb") as file:
            file.write(_PREAMBLE.pack(MAGIC, CONTAINER_VERSION, len(header_bytes)))
            file.write(header_bytes)
            file.write(payload)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temp, target)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def stale_temporaries(target: Path) -> list[Path]:
    """The temporaries (files or staging folders ``.NAME.PID.XXXX.tmp``) that earlier writes
    of ``target`` left behind when they were killed: their process no longer runs."""
    stale = []
    for temp in target.parent.glob(f".{target.name}.*.tmp"):
        pid = temp.name[len(target.name) + 2 :].split(".", 1)[0]
        if pid.isdigit() and not _process_alive(int(pid)):
            stale.append(temp)
    return stale


def remove_stale_temporaries(target: Path) -> None:
    """Delete the :func:`stale_temporaries` of ``target``; a live writer's stay."""
    for temp in stale_temporaries(target):
        if temp.is_dir():
            shutil.rmtree(temp, ignore_errors=True)
        else:
            temp.unlink(missing_ok=True)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def read_archive_as(error: type[ValueError], path: str | os.PathLike[str], kind: str, kind_version: int, what: str) -> Archive:
    """:func:`read_archive`, a missing or unusable file reported as ``error`` naming the
    file: what every model-file reader of the project raises ("no such <what> file", or
    the format problem)."""
    try:
        return read_archive(path, kind, kind_version)
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except (OSError, SPNFormatError) as exc:
        raise error(f"{path}: {type(exc).__name__}: {exc}") from None


def read_archive(path: str | os.PathLike[str], kind: str, kind_version: int) -> Archive:
    """Read and verify a model file of ``kind`` in ``kind_version``.

    Raises :class:`SPNCorruptFileError`, :class:`SPNVersionError` or :class:`SPNKindError`.
    """
    data = Path(path).read_bytes()
    if len(data) < _PREAMBLE.size:
        raise SPNCorruptFileError(f"{path}: truncated ({len(data)} bytes)")
    magic, version, header_length = _PREAMBLE.unpack_from(data)
    if magic != MAGIC:
        raise SPNCorruptFileError(f"{path}: not a topo_spn model file")
    if version != CONTAINER_VERSION:
        raise SPNVersionError(f"{path}: container version {version}, this reader handles {CONTAINER_VERSION}")
    start = _PREAMBLE.size + header_length
    if start > len(data):
        raise SPNCorruptFileError(f"{path}: truncated header")
    header = _parse_header(path, data[_PREAMBLE.size : start])
    payload = data[start:]
    if hashlib.sha256(payload).hexdigest() != header["payload_sha256"]:
        raise SPNCorruptFileError(f"{path}: payload checksum mismatch (truncated or damaged)")
    if header["kind"] != kind:
        raise SPNKindError(f"{path}: holds {header['kind']!r}, expected {kind!r}")
    if header["kind_version"] != kind_version:
        raise SPNVersionError(f"{path}: {kind} version {header['kind_version']}, this reader handles {kind_version}")
    tensors = {entry["name"]: _tensor(path, payload, entry) for entry in header["tensors"]}
    return Archive(kind, kind_version, header["metadata"], tensors)


def _parse_header(path: str | os.PathLike[str], raw: bytes) -> dict[str, Any]:
    try:
        header = json.loads(raw.decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise SPNCorruptFileError(f"{path}: malformed header ({error})") from None
    expected = {"kind": str, "kind_version": int, "metadata": dict, "tensors": list, "payload_sha256": str}
    if not isinstance(header, dict) or any(not isinstance(header.get(k), t) for k, t in expected.items()):
        raise SPNCorruptFileError(f"{path}: header lacks fields {sorted(expected)}")
    return header


def _tensor(path: str | os.PathLike[str], payload: bytes, entry: Any) -> Tensor:
    try:
        dtype = _NUMPY_DTYPES[entry["dtype"]]
        shape = [int(size) for size in entry["shape"]]
        offset, nbytes = int(entry["offset"]), int(entry["nbytes"])
        count = int(np.prod(shape, dtype=np.int64))
        if min(shape, default=0) < 0 or offset < 0 or nbytes != count * dtype.itemsize:
            raise ValueError("inconsistent size")
        if offset + nbytes > len(payload):
            raise ValueError("beyond the payload")
        array = np.frombuffer(payload, dtype=dtype, count=count, offset=offset).reshape(shape)
    except (KeyError, TypeError, ValueError) as error:
        raise SPNCorruptFileError(f"{path}: bad tensor entry {entry!r} ({error})") from None
    return torch.from_numpy(array.astype(dtype.newbyteorder("="), copy=True))


def spn_to_state(spn: SPN) -> tuple[dict[str, Any], dict[str, Tensor]]:
    """``(metadata, tensors)`` describing ``spn``: config, structure digest and parameters."""
    metadata = {"config": dataclasses.asdict(spn.config), "structure_digest": spn.layout.digest}
    return metadata, {name: tensor.detach().clone() for name, tensor in spn.state_dict().items()}


def spn_from_state(metadata: Mapping[str, Any], tensors: Mapping[str, Tensor]) -> SPN:
    """Rebuild an SPN from :func:`spn_to_state` output (dtype from the tensors).

    Raises :class:`SPNShapeError` if the structure or any tensor differs from what the config
    generates, and :class:`SPNFormatError` if the metadata is malformed.
    """
    try:
        config = SPNConfig(**metadata["config"])
        digest = metadata["structure_digest"]
    except (KeyError, TypeError, ValueError) as error:
        raise SPNFormatError(f"malformed SPN metadata ({error})") from None
    spn = SPN(config)
    if digest != spn.layout.digest:
        raise SPNShapeError("the stored structure differs from the one its config generates")
    expected = spn.state_dict()
    if set(tensors) != set(expected):
        raise SPNShapeError(f"tensors {sorted(tensors)} differ from the expected {sorted(expected)}")
    for name, tensor in expected.items():
        if tensors[name].shape != tensor.shape:
            found = tuple(tensors[name].shape)
            raise SPNShapeError(f"tensor {name!r} has shape {found}, expected {tuple(tensor.shape)}")
    dtypes = {t.dtype for t in tensors.values()}
    if len(dtypes) != 1 or not next(iter(dtypes)).is_floating_point:
        raise SPNShapeError(f"SPN tensors must share one floating dtype, got {sorted(map(str, dtypes))}")
    spn = spn.to(next(iter(dtypes)))
    spn.load_state_dict(dict(tensors))
    return spn


def save_spn(path: str | os.PathLike[str], spn: SPN) -> None:
    """Save one SPN (config + parameters) to ``path`` atomically."""
    metadata, tensors = spn_to_state(spn)
    write_archive(path, Archive(SPN_KIND, SPN_KIND_VERSION, metadata, tensors))


def load_spn(path: str | os.PathLike[str]) -> SPN:
    """Load an SPN saved by :func:`save_spn`; raises a :class:`SPNFormatError` subclass."""
    archive = read_archive(path, SPN_KIND, SPN_KIND_VERSION)
    return spn_from_state(archive.metadata, archive.tensors)
