"""Putting a directory (a rosbag2 bag) in place of another in one step.

``rename(2)`` replaces a file atomically, but not a directory that is not empty. Two
renames (old bag aside, new bag in) leave a moment with no bag under the name: a crash
there, and the user's bag exists only under a staging name. Linux's ``renameat2(2)`` with
``RENAME_EXCHANGE`` swaps two paths atomically instead: the new bag takes the name and the
old one the staging name, from where it is deleted. At every instant the name holds one
complete bag. Where that call is missing (not Linux, old C library) or the filesystem
refuses it, the two renames are used. Their gap is then recoverable: the old bag waits in
the staging folder under :data:`REPLACED`, and :func:`recover_interrupted` puts it back if
the writer died before the new bag arrived.
"""

from __future__ import annotations

import ctypes
import errno
import os
from pathlib import Path

from topo_spn.spn.io import remove_stale_temporaries, stale_temporaries

REPLACED = "replaced"  # the old bag's name inside the staging folder during a two-rename swap
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _renameat2():
    try:
        function = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return None
    function.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    function.restype = ctypes.c_int
    return function


_RENAMEAT2 = _renameat2()


def exchange(a: Path, b: Path) -> bool:
    """Swap the paths ``a`` and ``b`` (both existing) atomically; False where this system or
    filesystem cannot (nothing changed then). Other failures raise ``OSError``."""
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(code, f"cannot exchange {a} and {b}: {os.strerror(code)}")


def replace_directory(new: Path, path: Path, staging: Path) -> None:
    """Move the directory ``new`` to ``path``, replacing what is there; the old content ends
    inside ``staging`` (a folder beside ``path``, the caller deletes it)."""
    if not path.exists() and not path.is_symlink():
        new.rename(path)  # nothing to replace: one rename is atomic
        return
    if exchange(new, path):
        return  # ``new`` now names the old bag, inside staging
    path.rename(staging / REPLACED)
    new.rename(path)


def recover_interrupted(path: Path) -> None:
    """Undo what writers of ``path`` killed mid-way left: a bag that waited under a dead
    writer's staging folder while ``path`` has none goes back to ``path``; then every dead
    writer's staging folder and temporary file is deleted."""
    for staging in stale_temporaries(path):
        waiting = staging / REPLACED
        if waiting.is_dir() and not path.exists():
            waiting.rename(path)
    remove_stale_temporaries(path)
