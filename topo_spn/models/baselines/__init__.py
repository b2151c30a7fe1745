"""Baselines the template method is measured against (docs/design.md §8), one module each.

* :class:`~.majority.Majority`: the class prior alone (the most frequent class, tempered by
  evidence).
* :class:`~.neighbour_vote.NeighbourVote`: each place takes the classes of its neighbours,
  iterated so that votes reach places whose neighbours are unknown too.
* :class:`~.mrf.PairwiseMRF`: a pairwise Markov random field on the map's edges with
  potentials from co-occurrence counts, marginals by loopy belief propagation (sum-product).

All share one interface with the template method's adapter (see
:mod:`topo_spn.evaluation.methods`): ``marginals(topo_map, lam[B, N, C]) -> [B, N, C]`` for
batches of evidence over one map's structure, and ``novelty(topo_map, labels[B, N]) -> [B]``,
a per-place negative log-(pseudo-)likelihood of full labellings (higher = more novel).
Evidence ``lam`` follows :mod:`topo_spn.models.map_evidence` (one-hot = clamped, ones =
unknown, otherwise likelihoods). What they count on training maps and read off a map is
shared (:mod:`.counts`).
"""

from __future__ import annotations

from topo_spn.models.baselines.majority import Majority
from topo_spn.models.baselines.mrf import PairwiseMRF
from topo_spn.models.baselines.neighbour_vote import NeighbourVote

BASELINES = {"majority": Majority, "neighbour vote": NeighbourVote, "pairwise MRF": PairwiseMRF}
