"""Set operations on 1-D integer keys (edges and slots packed into one int64), by sorting.

Why not ``np.unique`` / ``np.setxor1d``: from numpy 2.3 ``np.unique`` of integers hashes
its input before it sorts, which on the keys a map update handles is an order of
magnitude slower than a plain sort (30,000 int64 keys, one core: 7.2 ms against 0.59 ms).
A growing 10,000-place map calls these on its ~15,000 edges several times per update
(docs/design.md, "Growing maps"), so they are written here once with ``np.sort``.
"""

from __future__ import annotations

import numpy as np


def unique_keys(keys: np.ndarray) -> np.ndarray:
    """The distinct values of ``keys``, ascending (``np.unique(keys)``)."""
    ordered = np.sort(np.asarray(keys).ravel())
    return ordered[_first_of_run(ordered)]


def unique_keys_inverse(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distinct values ascending, index of each value's first occurrence in ``keys``,
    inverse [len(keys)] with ``distinct[inverse] == keys``): ``np.unique(keys,
    return_index=True, return_inverse=True)`` for 1-D ``keys``."""
    flat = np.asarray(keys).ravel()
    order = np.argsort(flat, kind="stable")  # stable: the first of a run is the first occurrence
    ordered = flat[order]
    first = _first_of_run(ordered)
    inverse = np.empty(flat.size, dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], order[first], inverse


def symmetric_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The values in exactly one of ``a`` and ``b``, ascending (``np.setxor1d``)."""
    ordered = np.sort(np.concatenate([unique_keys(a), unique_keys(b)]))
    if ordered.size == 0:
        return ordered
    lonely = np.ones(ordered.size, dtype=bool)
    repeated = ordered[1:] == ordered[:-1]
    lonely[1:] &= ~repeated
    lonely[:-1] &= ~repeated
    return ordered[lonely]


def _first_of_run(ordered: np.ndarray) -> np.ndarray:
    """[n] bool: where a sorted array's value differs from the one before it."""
    first = np.ones(ordered.size, dtype=bool)
    first[1:] = ordered[1:] != ordered[:-1]
    return first
