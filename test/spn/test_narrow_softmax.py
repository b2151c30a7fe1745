"""The narrow-dimension softmax equals torch's, including rows of -inf."""

from __future__ import annotations

import torch

from topo_spn.spn.narrow_softmax import softmax


def test_softmax_matches_torch_along_any_dimension() -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 300, 5, dtype=torch.float64) * 20
    for dim in (0, 1, 2, -1):
        assert torch.allclose(softmax(x, dim=dim), torch.softmax(x, dim=dim), rtol=0, atol=1e-12)


def test_softmax_handles_ruled_out_classes_as_torch_does() -> None:
    inf = float("inf")
    x = torch.tensor([[-inf, 0.0, 1.0], [-inf, -inf, -inf], [3.0, 3.0, 3.0]])
    mine, theirs = softmax(x, dim=1), torch.softmax(x, dim=1)
    assert torch.equal(mine.isnan(), theirs.isnan())
    assert torch.allclose(mine[[0, 2]], theirs[[0, 2]])
    assert mine[0, 0] == 0 and torch.allclose(mine[2], torch.full((3,), 1 / 3))
