"""Scatter-adds along a batched tensor's place dimension, at the speed of a first-dimension one.

``Tensor.index_add_`` along dimension 1 of a ``[1, N, C]`` tensor costs several times its
dimension-0 form on the same numbers: 400,000 rows of 4 into 10,000 places took 50 ms
against 7 ms (one thread, torch 2 on this project's machines). Map-wide queries are mostly
one evidence row, so every scatter over places goes through :func:`add_at`, which drops the
leading unit dimensions first.
"""

from __future__ import annotations

import math

from torch import Tensor


def add_at(target: Tensor, dim: int, index: Tensor, source: Tensor) -> Tensor:
    """``target.index_add_(dim, index, source)``, in place, returned; where every dimension
    before ``dim`` has size 1 (and ``target`` is contiguous), done as a dimension-0 add."""
    if dim and math.prod(target.shape[:dim]) == 1 and target.is_contiguous():
        target.view(target.shape[dim:]).index_add_(0, index, source.reshape(source.shape[dim:]))
        return target
    return target.index_add_(dim, index, source)
