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


def differences(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the values of ``a`` not in ``b``, those of ``b`` not in ``a``), each distinct and
    ascending (``np.setdiff1d`` both ways): two look-ups of sorted keys, no sort of both
    together."""
    a, b = unique_keys(a), unique_keys(b)
    return a[~_contained(a, b)], b[~_contained(b, a)]


def _contained(values: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """[n] bool: whether each of ``values`` is among the sorted ``keys``."""
    if keys.size == 0:
        return np.zeros(values.size, dtype=bool)
    return keys[np.minimum(np.searchsorted(keys, values), keys.size - 1)] == values


def _first_of_run(ordered: np.ndarray) -> np.ndarray:
    """[n] bool: where a sorted array's value differs from the one before it."""
    first = np.ones(ordered.size, dtype=bool)
    first[1:] = ordered[1:] != ordered[:-1]
    return first
