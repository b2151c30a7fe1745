from __future__ import annotations

import torch

from topo_spn.spn.scatter import add_at


def test_add_at_equals_index_add_for_unit_and_full_leading_dimensions() -> None:
    generator = torch.Generator().manual_seed(0)
    for leading in ((1,), (1, 1), (3,), (2, 1)):
        target = torch.rand(*leading, 7, 4, generator=generator)
        index = torch.randint(0, 7, (20,), generator=generator)
        source = torch.rand(*leading, 20, 4, generator=generator)
        dim = len(leading)
        expected = target.clone().index_add_(dim, index, source)
        result = add_at(target, dim, index, source)
        assert result is target
        torch.testing.assert_close(target, expected)
