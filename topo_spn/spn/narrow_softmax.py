"""Softmax over a short last dimension (a place's categories).

``torch.softmax`` on CPU handles a short innermost dimension one row at a time: over
[1, 10,000, 5] (a 10,000-place map's beliefs, one thread) it took 0.99 ms against 0.33 ms
for the same arithmetic as max, exp and sum (``torch.logsumexp`` has no such cost: 0.31 ms).
Map BP normalises [places, categories] tensors on every map update (docs/design.md,
"Growing maps"), through :func:`softmax`.
"""

from __future__ import annotations

import torch
from torch import Tensor


def softmax(x: Tensor, dim: int = -1) -> Tensor:
    """``torch.softmax(x, dim)`` (NaN rows where it gives them: all -inf, or +inf)."""
    e = (x - x.amax(dim=dim, keepdim=True)).exp()
    return e / e.sum(dim=dim, keepdim=True)
