"""A ceiling for local context: how well the classes of a place's neighbours alone can tell
its class, when the decision is fitted on the very maps it is scored on.

For every place the key is the *set* of its neighbours' true classes; the oracle predicts the
most frequent class of that key among the given maps (in-sample, so no model that decides
from its neighbours' labels does better on these maps, even with every neighbour observed).
It explains why doorway accuracy stays low on COLD: in Freiburg most doorways share their
neighbour set ({CR, UN}, {CR}) with more corridor places than doorways.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence

import numpy as np

from topo_spn.evaluation.data import EvalMap
from topo_spn.evaluation.metrics import Accuracy


def _neighbour_keys(m: EvalMap) -> list[frozenset[int]]:
    """Per place, the set of its neighbours' true classes (unlabelled neighbours left out)."""
    keys: list[set[int]] = [set() for _ in range(m.truth.size)]
    for u, v in m.topo_map.arrays().edges:
        if m.truth[v] >= 0:
            keys[u].add(int(m.truth[v]))
        if m.truth[u] >= 0:
            keys[v].add(int(m.truth[u]))
    return [frozenset(k) for k in keys]


def neighbour_set_oracle(maps: Sequence[EvalMap]) -> Accuracy:
    """Accuracy of the in-sample best class per neighbour-class set, over every labelled place."""
    counts: dict[frozenset[int], Counter] = defaultdict(Counter)
    keyed = []
    for m in maps:
        for key, truth in zip(_neighbour_keys(m), m.truth.tolist()):
            if truth >= 0:
                counts[key][truth] += 1
                keyed.append((key, truth))
    if not keyed:
        return Accuracy.of(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), maps[0].categories if maps else ())
    best = {key: counter.most_common(1)[0][0] for key, counter in counts.items()}
    predicted = np.array([best[key] for key, _ in keyed])
    return Accuracy.of(predicted, np.array([t for _, t in keyed]), maps[0].categories)
