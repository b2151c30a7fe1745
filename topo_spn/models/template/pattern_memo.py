"""A template SPN's answers on discrete evidence patterns, remembered across queries.

An instance-SPN query evaluates every template SPN on the distinct evidence patterns of its
occurrences (:mod:`topo_spn.models.template.instance_spn`). Where every slot of a pattern is an
observed category or unknown, the pattern is one of at most ``(C + 1) ** |T|`` and, on a
robot's map, the same few come back query after query: a growing map's new occurrences
mostly repeat patterns seen before. At small batches an SPN pass costs its per-operation
overhead, not its rows (about 1.5 ms for the six-place template's value and gradient on a
few rows, one thread), so looking the answers up instead saves whole passes
(docs/design.md, "Growing maps"). Soft evidence (a likelihood row) is never remembered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

MAX_PATTERNS = 1 << 16  # remembered per template; the memo starts afresh past this


@dataclass(frozen=True)
class TemplateAnswers:
    """A template SPN's answers for a batch of patterns or occurrences (leading shape L):
    ``value`` log S_T [*L], ``jacobian`` d log S_T / d lam [*L, |T|, C] and the thesis
    MPE's ``mpe_value`` [*L] and ``mpe_state`` [*L, |T|]; None where not asked for (the
    memo keeps complete answers only)."""

    value: Tensor | None
    jacobian: Tensor | None
    mpe_value: Tensor | None = None
    mpe_state: Tensor | None = None

    def take(self, rows: Tensor) -> TemplateAnswers:
        """The answers at ``rows`` (any index into the first dimension)."""
        return TemplateAnswers(*(None if f is None else f[rows] for f in self.fields()))

    def fields(self) -> tuple[Tensor | None, ...]:
        return self.value, self.jacobian, self.mpe_value, self.mpe_state


@dataclass
class PatternMemo:
    """Remembered answers of one template SPN with ``num_states`` categories, keyed by the
    pattern's code (mixed radix ``C + 1``: a category per observed slot, C for unknown)."""

    num_states: int
    keys: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.long))  # sorted
    answers: TemplateAnswers | None = None
    # a one-place template's closed form (P(X = c) [C], log max_y P(X = c, y) [C]): the
    # answers on its C one-hot patterns, which every instance SPN of the model needs
    one_place: tuple[Tensor, Tensor] | None = None

    def keys_of(self, slot_codes: Tensor) -> Tensor:
        """[U] the key of each pattern, given its slots' place codes [U, |T|] (a category, C
        for unknown, above C for soft evidence: see ``instance_spn._place_codes``); -1 where a
        slot holds soft evidence."""
        c, size = self.num_states, slot_codes.shape[1]
        if size * math.log2(c + 1) >= 62:
            return torch.full(slot_codes.shape[:1], -1, dtype=torch.long)
        powers = (c + 1) ** torch.arange(size, dtype=torch.long)
        return torch.where((slot_codes <= c).all(dim=1), slot_codes @ powers, -1)

    def lookup(self, codes: Tensor) -> tuple[Tensor, Tensor]:
        """(found [U] bool, position [U]) of ``codes`` among the remembered keys."""
        if self.answers is None or codes.numel() == 0:
            return torch.zeros(codes.shape, dtype=torch.bool), torch.zeros(codes.shape, dtype=torch.long)
        position = torch.searchsorted(self.keys, codes).clamp_max(self.keys.numel() - 1)
        return (self.keys[position] == codes) & (codes >= 0), position

    def add(self, codes: Tensor, answers: TemplateAnswers) -> None:
        """Remember ``answers`` of patterns with ``codes`` (those not -1, not yet known)."""
        keep = codes >= 0
        if not bool(keep.any()):
            return
        codes, answers = codes[keep], answers.take(keep)
        if self.answers is None or self.keys.numel() + codes.numel() > MAX_PATTERNS:
            keys, merged = codes, answers
        else:
            keys = torch.cat([self.keys, codes])
            merged = TemplateAnswers(*(torch.cat([mine, theirs]) for mine, theirs in zip(self.answers.fields(), answers.fields())))
        keys, order = torch.sort(keys)
        self.keys, self.answers = keys, merged.take(order)
