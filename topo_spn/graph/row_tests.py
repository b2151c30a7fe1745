"""Per-row *any* / *all* of narrow masks (template slots, the two ends of an edge, a
place's categories), one column of the last axis at a time.

Why not ``mask.any(axis=-1)``: numpy reduces a short last axis row by row, and torch's
``any(dim=1)`` over a gathered mask pays its gather twice over. A growing map's update
asks these of every template occurrence several times (about 100,000 x 3 slots at 10,000
places and K = 40): ``any(axis=1)`` there costs 2.1 ms, OR-ing the three columns 0.4 ms,
and a torch gather-and-any 1.2 ms against 0.35 ms for numpy's ``take`` and the columns.
Over 10,000 evidence rows of 5 categories, ``observed_categories`` took 0.59 ms with
``np.all(axis=-1)`` and 0.27 ms by columns (docs/design.md, "Growing maps"). Torch callers
pass ``tensor.numpy()`` (a view: CPU tensors share their memory with numpy).
"""

from __future__ import annotations

import numpy as np


def any_per_row(mask: np.ndarray) -> np.ndarray:
    """[...] whether each row (last axis) of ``mask`` [..., W] holds a True (``mask.any(axis=-1)``)."""
    return _fold_columns(mask, np.logical_or, False)


def all_per_row(mask: np.ndarray) -> np.ndarray:
    """[...] whether every entry of each row (last axis) of ``mask`` [..., W] is True (``mask.all(axis=-1)``)."""
    return _fold_columns(mask, np.logical_and, True)


def _fold_columns(mask: np.ndarray, combine: np.ufunc, empty: bool) -> np.ndarray:
    """The columns of ``mask`` [..., W] combined in place one after another (``empty`` when W = 0)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape[-1] == 0:
        return np.full(mask.shape[:-1], empty, dtype=bool)
    result = mask[..., 0].copy()
    for column in range(1, mask.shape[-1]):
        combine(result, mask[..., column], out=result)
    return result


def any_marked(marks: np.ndarray, index: np.ndarray) -> np.ndarray:
    """[R] whether any entry of each row of ``index`` [R, W] points at a True of ``marks``
    (``marks[index].any(axis=1)``; the caller maps empty slots to an entry that is False)."""
    return any_per_row(np.take(np.asarray(marks, dtype=bool), index))
