"""The instance-specific SPN of one map (thesis §4.3.2), as batched tensor work.

    S(lam) = 1/K  sum_k  prod_{g in P_k}  S_{T(g)}(lam_g)

The thesis builds this as a node graph (one sub-SPN per template occurrence, a product node
per partition, a sum node over partitions). Here nothing is built: for each template, the
evidence rows of every occurrence of every partition are gathered with one index tensor
``[occurrences, |T|]`` into a batch, the template's SPN (weights shared) is evaluated once on
it, the occurrences' log values are scatter-added per partition, and a logsumexp over
partitions gives log S. Empty template slots index an extra row of ones (marginalised).

It is a valid SPN: every template SPN is complete and decomposable; each partition's
occurrences are disjoint and cover every place (a decomposable product over all places);
so every child of the root sum has the full scope (complete). Being multilinear in ``lam``,
one backward pass of log S gives every marginal, ``P(X_v = c | e) = lam_vc dlogS/dlam_vc``,
and, since S is linear in each place's row, ``sum_c dS/dlam_vc = S(e without place v)``:
the same pass gives each place's ``-log P(e_v | e_rest)`` (per-place novelty).

Occurrences with equal evidence (the same categories, or unknown, in the same slots) are
evaluated once: a map has few categories and K partitions re-use its places, so a query
costs the distinct patterns, not the K x occurrences (soft evidence on every place is the
worst case: then only the repeats across partitions collapse).

A map that changes a little from one query to the next (a robot's growing map, or new
evidence at a few places) re-evaluates only the occurrences that are new or hold a place
whose evidence changed: :meth:`InstanceSPN.answer` with ``warm=True`` keeps every other
occurrence's answers from the previous one-row query, on this instance or on the previous
revision's (:meth:`InstanceSPN.inherit`), docs/design.md "Growing maps".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from topo_spn.graph.partition import PartitionSet
from topo_spn.graph.partition_update import numbering_kept
from topo_spn.graph.row_tests import any_marked, any_per_row
from topo_spn.models.template.factor import MPE_TABLE_ENTRIES, TemplateFactor, table_mpe, table_slot_sums, table_value
from topo_spn.models.template.pattern_memo import PatternMemo, TemplateAnswers
from topo_spn.spn.model import SPN, LogWeights
from topo_spn.spn.scatter import add_at

Mixing = Literal["posterior", "prior"]
TABLE_VALUE_FLOOR = 1e-30  # a tabulated template's value below this (rows scaled to max 1) is recomputed by its SPN
MIXINGS: tuple[Mixing, ...] = ("posterior", "prior")


@dataclass(frozen=True)
class _Group:
    """All occurrences of one template: its SPN and weights, gather index and partition."""

    group: int  # index of its template group in the partition set
    spn: SPN
    weights: LogWeights
    index: Tensor  # long [n, |T|], PAD slots -> the ones row (num_places)
    partition: Tensor  # long [n]
    region: Tensor  # long [n]
    slot: Tensor  # long [n]: region * K + partition, the mixture component it belongs to
    categorical: Tensor | None  # [C] P(X = c) of a one-place template (closed form), else None
    max_product: Tensor | None  # [C] log max_y P(X = c, y) of a one-place template, else None
    memo: PatternMemo | None  # the template's remembered answers on discrete patterns
    factor: TemplateFactor | None  # the template's tables (several places, joint small enough), else None

    def values(self, evidence: Tensor, jacobian: bool) -> tuple[Tensor, Tensor | None]:
        """log S_T of patterns [U, |T|, C] and, if asked, d log S_T / d lam [U, |T|, C].

        A one-place template's SPN is a categorical distribution, ``S(lam) = lam . p``,
        evaluated here in closed form: it saves two of the five template SPN calls of the
        default template list on every query.
        """
        if self.categorical is not None:
            value = evidence[:, 0] @ self.categorical
            return value.log(), (self.categorical / value[:, None])[:, None, :] if jacobian else None
        if self.factor is not None:
            return _tabulated_values(self, evidence, jacobian)
        if not jacobian:
            with torch.no_grad():
                return self.spn.log_likelihood(evidence, self.weights), None
        return self.spn.log_likelihood_and_grad(evidence, self.weights)

    def mpe(self, evidence: Tensor) -> tuple[Tensor, Tensor]:
        """Thesis MPE of patterns [U, |T|, C]: (log max-product value [U], assignment [U, |T|]).

        A one-place template's max-product is linear in its one likelihood row, so
        ``max_{x, y} P(x, y) lam_x = max_x lam_x max_y P(x, y)``: a lookup, not an SPN pass.
        """
        if self.max_product is not None:
            log_value, state = (evidence[:, 0].log() + self.max_product).max(dim=1)
            return log_value, state[:, None]
        maxima = self.factor.log_max_table if self.factor is not None else None
        if maxima is not None and evidence.shape[0] * maxima.numel() <= MPE_TABLE_ENTRIES:
            return table_mpe(maxima, evidence)
        result = self.spn.mpe(evidence, self.weights)
        return result.log_value, result.assignment


@dataclass(frozen=True)
class InstanceQuery:
    """Answers for a batch of evidence: ``log_likelihood`` [B], ``marginals`` [B, N, C] and
    ``log_loo_ratio`` [B, N] = log S(e without v) - log S(e) = -log P(e_v | rest)."""

    log_likelihood: Tensor
    marginals: Tensor
    log_loo_ratio: Tensor


@dataclass(frozen=True)
class InstanceMPE:
    """Thesis MPE of the instance SPN: ``assignment`` [B, N], its ``log_value`` [B] (log max-
    product value, over places and the sums' hidden variables, the partition included) and
    the ``partition`` [B, R] that attains it in each region."""

    assignment: Tensor
    log_value: Tensor
    partition: Tensor


class InstanceSPN:
    """The instance SPN of a map structure (its partitions) over template SPNs.

    ``spns`` maps template names to SPNs; ``weights`` (optional) their detached
    log-weights, so queries neither recompute softmaxes nor track parameter gradients.

    ``regions`` [N] (optional) splits the map into regions that no occurrence crosses (e.g.
    connected components): the root is then a product over regions of one mixture over the
    K partitions each, ``S = prod_r 1/K sum_k prod_{g in P_k, g in r} S_T(g)``, so one
    region's evidence does not weigh the partitions of another. Without it there is one
    region, the thesis' ``1/K sum_k prod_{g in P_k}``.

    ``memos`` (optional, per template name) remember the template SPNs' answers on
    discrete evidence patterns across queries and instances (:mod:`topo_spn.models.template.pattern_memo`).
    ``factors`` (optional, per template name) the templates' factors: for those of several
    places that are tabulated, values and gradients then come from the joint table and the
    MPE of small batches from the log max table, both cheaper than SPN passes
    (:mod:`topo_spn.models.template.factor`).
    """

    def __init__(
        self,
        partitions: PartitionSet,
        spns: Mapping[str, SPN],
        weights: Mapping[str, LogWeights] | None = None,
        regions: np.ndarray | None = None,
        memos: Mapping[str, PatternMemo] | None = None,
        factors: Mapping[str, TemplateFactor] | None = None,
    ) -> None:
        self.num_places = n = partitions.num_places
        self.num_partitions = k = partitions.num_partitions
        region_of = np.zeros(n, dtype=np.int64) if regions is None else np.asarray(regions, dtype=np.int64)
        self.num_regions = int(region_of.max()) + 1 if n else 1
        groups = []
        for group, occ in enumerate(partitions.occurrences):
            if len(occ) == 0:
                continue
            spn = spns[occ.template.name]
            index = torch.from_numpy(occ.slots_reading(n))  # empty slots read the ones row
            region = region_of[occ.places[:, 0]]  # the first slot is never empty
            if self.num_regions > 1:
                slot_regions = np.append(region_of, -1)[occ.places]  # PAD slots (-1) read -1
                if any_per_row((slot_regions != region[:, None]) & (occ.places >= 0)).any():
                    raise ValueError(f"an occurrence of {occ.template.name!r} crosses regions")
            w = weights[occ.template.name] if weights is not None else spn.frozen_log_weights()
            partition, region_t = torch.from_numpy(occ.partition.copy()), torch.from_numpy(region)
            memo = memos.get(occ.template.name) if memos is not None else None
            categorical, max_product = _one_place_forms(spn, w, memo) if spn.num_vars == 1 else (None, None)
            slot = region_t * k + partition
            factor = factors.get(occ.template.name) if factors is not None and spn.num_vars > 1 else None
            factor = factor if factor is not None and factor.table is not None else None
            groups.append(_Group(group, spn, w, index, partition, region_t, slot, categorical, max_product, memo, factor))
        self._groups = tuple(groups)
        self._place_region = torch.from_numpy(region_of)
        self._memory: _Memory | None = None

    # ------------------------------------------------------------------ values
    def _padded(self, lam: Tensor) -> Tensor:
        """[B, N + 1, C]: the evidence and a row of ones, which empty template slots read."""
        if lam.dim() != 3 or lam.shape[1] != self.num_places:
            raise ValueError(f"evidence must be [batch, {self.num_places}, categories], got {tuple(lam.shape)}")
        return torch.cat([lam, torch.ones(lam.shape[0], 1, lam.shape[2], dtype=lam.dtype)], dim=1)

    def _totals(self, occurrence_values: list[Tensor], batch: int, like: Tensor) -> Tensor:
        """[B, R * K] sum of each (region, partition)'s occurrence log values ([B, n] per template)."""
        totals = torch.zeros(batch, self.num_regions * self.num_partitions, dtype=like.dtype, device=like.device)
        for g, values in zip(self._groups, occurrence_values):
            add_at(totals, 1, g.slot, values)
        return totals

    def _mixture(self, totals: Tensor) -> Tensor:
        """[B] log S from [B, R * K] totals: a product over regions of mixtures over partitions."""
        per_region = totals.view(totals.shape[0], self.num_regions, self.num_partitions)
        return (torch.logsumexp(per_region, dim=2) - math.log(self.num_partitions)).sum(dim=1)

    def partition_log_values(self, lam: Tensor) -> Tensor:
        """[B, R * K] log of each (region, partition)'s product over its occurrences."""
        padded = self._padded(lam)
        codes = _place_codes(padded)
        values = []
        for g in self._groups:
            pat = _dedupe(padded, codes, g.index)
            values.append(g.values(pat.evidence, jacobian=False)[0][pat.inverse])
        return self._totals(values, lam.shape[0], lam)

    def log_likelihood(self, lam: Tensor) -> Tensor:
        """[B] log S(lam) = log P(e)."""
        return self._mixture(self.partition_log_values(lam))

    def query(self, lam: Tensor, mixing: Mixing = "posterior") -> InstanceQuery:
        """Log-likelihood, all marginals and leave-one-out ratios in one upward + backward pass.

        The backward pass is split by the chain rule so that each distinct evidence pattern
        is differentiated once: ``dlogS/dlam_v = sum over occurrences g containing v of
        dlogS/dlogS_g * dlogS_g/dlam_g``, where the first factor is the posterior weight of
        g's partition and the second is the pattern's gradient.

        ``mixing="posterior"`` gives the instance SPN's exact marginals. ``"prior"`` gives
        instead the average of the K partitions' own marginals (each partition's product is
        a valid SPN of its own) with their prior weights 1/K, not re-weighted by how well
        each partition explains the evidence: an ensemble, not this SPN's marginal.

        Why offer it: the posterior over partitions is sharp and biased against the places
        being asked about. An unknown place adds nothing to its template's likelihood, so
        partitions that keep the observed places together in big templates (and leave the
        unknown ones in singletons) explain the evidence best and take the weight. On COLD
        (Stockholm model, Freiburg maps, 20 % hidden) the posterior's effective number of
        partitions is about 9 of 40, and it puts hidden places in singletons 10.3 % of the
        time against 6.7 % for the uniform weights; the prior average completes better
        (macro accuracy .80 against .73). Log-likelihood and leave-one-out ratios are exact
        either way.
        """
        padded = self._padded(lam)
        codes = _place_codes(padded)
        answers = [_evaluate(g, padded, codes, g.index, mpe=False) for g in self._groups]
        return self._query(lam, answers, self._jacobian_table(answers, lam), mixing)

    @torch.inference_mode()  # its memory is written in place: always in inference mode (see TemplateModel.infer)
    def answer(
        self, lam: Tensor, mixing: Mixing = "posterior", warm: bool = False, gradients: bool = True
    ) -> tuple[InstanceQuery, InstanceMPE]:
        """:meth:`query` and :meth:`mpe` together, sharing the pattern search.

        ``warm`` (one batch row): re-use the previous one-row answer's per-occurrence values
        (of this instance, or of the previous revision's, see :meth:`inherit`) for every
        occurrence whose places kept their evidence, and evaluate the template SPNs only on
        the others. The answers are the same as a cold query's.

        ``gradients=False``: the log-likelihood and the MPE only (the query's marginals and
        leave-one-out ratios are NaN), at about half the template SPNs' work per occurrence.
        What map-wide beliefs need of a map without observed places, whose ratios nobody
        reads. The occurrences evaluated so are marked, and a later warm query that wants
        gradients evaluates them again."""
        padded = self._padded(lam)
        one_row = lam.shape[0] == 1
        memory = self._memory if warm and one_row else None
        self._memory = None  # its answers are updated in place: not reusable if this query fails
        answers, table, current = self._answers(lam, padded, memory, gradients)
        if one_row:
            known = tuple(torch.ones(a.value.shape[1], dtype=torch.bool) for a in answers)
            self._memory = _Memory(lam[0].clone(), tuple(answers), known, table, current)
        query = self._query(lam, answers, table, mixing) if gradients else self._value_only(lam, answers)
        return query, self._mpe(lam, padded, answers)

    @property
    def last_evidence(self) -> Tensor | None:
        """[N, C] the evidence of the last one-row :meth:`answer` this instance remembers
        (None: none, or a taken-over one with places it has not answered yet)."""
        memory = self._memory
        return None if memory is None or bool(memory.lam.isnan().any()) else memory.lam

    def inherit(self, previous: InstanceSPN, kept: Sequence[np.ndarray], new_of_old: np.ndarray) -> None:
        """Take over ``previous``'s last one-row answers for the occurrences this instance
        kept from its partitions (``kept[group]`` [n]: the occurrence's index in
        ``previous``'s group, -1 if new; ``new_of_old`` maps its places to these, -1 if
        removed), so that the next warm :meth:`answer` evaluates only the rest."""
        memory = previous._memory
        if memory is None:
            return
        old = {g.group: (a, known, current) for g, a, known, current in zip(previous._groups, memory.answers, memory.known, memory.current)}
        answers, known, current = [], [], []
        for g in self._groups:
            n, size = g.index.shape
            if g.group in old:  # rows of new occurrences copy row 0 but are not known
                rows = np.asarray(kept[g.group], dtype=np.int64)
                source = np.maximum(rows, 0)
                previous_answer, previous_known, previous_current = old[g.group]
                source_t = torch.from_numpy(source)
                answers.append(TemplateAnswers(*(None if f is None else f.index_select(1, source_t) for f in previous_answer.fields())))
                known.append(torch.from_numpy(previous_known.numpy()[source] & (rows >= 0)))  # numpy: 3x torch's bool gather
                current.append(torch.from_numpy(previous_current.numpy()[source] & (rows >= 0)))
            else:
                answers.append(TemplateAnswers(
                    torch.zeros(1, n, dtype=memory.lam.dtype), None, torch.zeros(1, n, dtype=memory.lam.dtype), torch.zeros(1, n, size, dtype=torch.long)
                ))
                known.append(torch.zeros(n, dtype=torch.bool))
                current.append(torch.zeros(n, dtype=torch.bool))
        lam = torch.full((self.num_places, memory.lam.shape[1]), torch.nan, dtype=memory.lam.dtype)
        survived = torch.from_numpy(np.asarray(new_of_old, dtype=np.int64))
        lam[survived[survived >= 0]] = memory.lam[survived >= 0]
        # New places read the old PAD row or spare rows, which does not matter: every
        # (partition, place) pair that no kept occurrence covers belongs to a new
        # occurrence, which the next warm answer evaluates and writes.
        if numbering_kept(new_of_old) and memory.table.shape[2] > self.num_places:
            table = memory.table  # a map that only grew, within the spare rows: taken over, not copied
            previous._memory = None
        else:
            old_of_new = torch.full((self.num_places + 1,), previous.num_places, dtype=torch.long)
            old_of_new[survived[survived >= 0]] = torch.nonzero(survived >= 0)[:, 0]
            k, c = memory.table.shape[1], memory.table.shape[3]
            table = memory.table.new_zeros(1, k, _rows_with_spare(self.num_places), c)
            table[:, :, : self.num_places + 1] = memory.table.index_select(2, old_of_new)
        self._memory = _Memory(lam, tuple(answers), tuple(known), table, tuple(current))

    def _answers(
        self, lam: Tensor, padded: Tensor, memory: _Memory | None, gradients: bool = True
    ) -> tuple[list[TemplateAnswers], Tensor, tuple[Tensor, ...]]:
        """Every group's per-occurrence values and MPE answers, the jacobian table that holds
        their gradients (:meth:`_jacobian_table`; the answers do not keep them) and per group
        whether each occurrence's gradient there is current. With ``memory`` (one row), only
        the occurrences that are not known, touch a place whose evidence changed or (with
        ``gradients``) lack a current gradient are evaluated, and written over the memory's
        answers and table in place; without ``gradients`` none is written."""
        codes = _place_codes(padded)
        if memory is None:
            answers = [_evaluate(g, padded, codes, g.index, jacobian=gradients) for g in self._groups]
            table = self._jacobian_table(answers if gradients else [], lam)
            current = tuple(torch.full((g.index.shape[0],), gradients, dtype=torch.bool) for g in self._groups)
            return [replace(a, jacobian=None) for a in answers], table, current
        dirty = torch.cat([~(lam[0] == memory.lam).all(dim=1), torch.zeros(1, dtype=torch.bool)])  # NaN rows: new places
        answers = []
        for g, old, known, current in zip(self._groups, memory.answers, memory.known, memory.current):
            stale = ~known | torch.from_numpy(any_marked(dirty.numpy(), g.index.numpy()))
            rows = torch.nonzero(stale | ~current if gradients else stale)[:, 0]
            if rows.numel() == 0:
                answers.append(old)
                continue
            new = _evaluate(g, padded, codes, g.index[rows], jacobian=gradients)
            if gradients:
                _write_jacobians(memory.table, g, new.jacobian, rows)
            current[rows] = gradients
            merged = (None if mine is None else mine.index_copy_(1, rows, theirs) for mine, theirs in zip(old.fields(), replace(new, jacobian=None).fields()))
            answers.append(TemplateAnswers(*merged))
        return answers, memory.table, memory.current

    def _query(self, lam: Tensor, answers: list[TemplateAnswers], table: Tensor, mixing: Mixing) -> InstanceQuery:
        if mixing not in MIXINGS:
            raise ValueError(f"mixing must be one of {MIXINGS}, got {mixing!r}")
        batch = lam.shape[0]
        totals = self._totals([a.value for a in answers], batch, lam)
        log_value = self._mixture(totals)
        regions = totals.view(batch, self.num_regions, self.num_partitions)
        posterior = torch.softmax(regions, dim=2).flatten(1)  # [B, R * K]: dlogS / dlog(product)
        if mixing == "prior":  # one backward pass for both weightings: the posterior's gives the ratios
            grad, prior_grad = self._backward(table, torch.stack([posterior, torch.full_like(posterior, 1 / self.num_partitions)]))
            marginals = lam * prior_grad
        else:
            (grad,) = self._backward(table, posterior[None])
            marginals = lam * grad
        marginals = marginals / marginals.sum(dim=2, keepdim=True)  # exact up to rounding
        return InstanceQuery(log_value, marginals, grad.sum(dim=2).log())

    def _value_only(self, lam: Tensor, answers: list[TemplateAnswers]) -> InstanceQuery:
        """The query's log-likelihood, without gradients: marginals and ratios NaN."""
        log_value = self._mixture(self._totals([a.value for a in answers], lam.shape[0], lam))
        return InstanceQuery(log_value, torch.full_like(lam, torch.nan), torch.full(lam.shape[:2], torch.nan, dtype=lam.dtype))

    def _jacobian_table(self, answers: list[TemplateAnswers], lam: Tensor) -> Tensor:
        """[B, K, N + 1 (+ spare), C] for evidence ``lam`` [B, N, C]: each place's gradient in
        its occurrence of each partition (every partition covers every place exactly once;
        row N: PAD slots; zero where ``answers`` has none).
        Partition-major, so that :meth:`_backward` is one product with the partitions'
        weights over contiguous rows: over a 10,000-place table that took 0.3 ms against
        3.6 ms place-major. A one-row table has spare rows after the places', so that the next
        revision of a map that only grew takes it over without a copy (:meth:`inherit`)."""
        batch, _, c = lam.shape
        rows = _rows_with_spare(self.num_places) if batch == 1 else self.num_places + 1
        table = torch.zeros(batch, self.num_partitions, rows, c, dtype=lam.dtype)
        for g, a in zip(self._groups, answers):
            _write_jacobians(table, g, a.jacobian, None)
        return table

    def _backward(self, table: Tensor, weights: Tensor) -> Tensor:
        """[W, B, N, C]: for each of W weightings [W, B, R * K] of the mixture components, the
        sum over partitions of (the weight of the place's component) x (its gradient there,
        ``table`` [B, K, >= N + 1, C]): dlogS/dlam when the weights are the posterior. One
        contraction over K, however few occurrences changed since the last query."""
        w, b = weights.shape[:2]
        places = table[:, :, : self.num_places]
        if self.num_regions == 1:  # one weight per partition for every place
            return torch.einsum("wbk,bknc->wbnc", weights.view(w, b, self.num_partitions), places)
        per_place = weights.view(w, b, self.num_regions, self.num_partitions)[:, :, self._place_region]  # [W, B, N, K]
        return torch.einsum("wbnk,bknc->wbnc", per_place, places)

    def mpe(self, lam: Tensor) -> InstanceMPE:
        """Max-product over partitions, then each occurrence of the best one decoded by its
        template SPN's MPE (observed places keep their state)."""
        padded = self._padded(lam)
        codes = _place_codes(padded)
        return self._mpe(lam, padded, [_evaluate(g, padded, codes, g.index, query=False) for g in self._groups])

    @torch.no_grad()
    def _mpe(self, lam: Tensor, padded: Tensor, answers: list[TemplateAnswers]) -> InstanceMPE:
        batch = lam.shape[0]
        per_region = self._totals([a.mpe_value for a in answers], batch, lam).view(batch, self.num_regions, self.num_partitions)
        best_value, best = per_region.max(dim=2)  # [B, R]
        assignment = torch.zeros(batch, padded.shape[1], dtype=torch.long, device=lam.device)
        for g, a in zip(self._groups, answers):
            rows, occ = torch.nonzero(g.partition[None, :] == best[:, g.region], as_tuple=True)
            assignment[rows[:, None], g.index[occ]] = a.mpe_state[rows, occ]
        log_value = (best_value - math.log(self.num_partitions)).sum(dim=1)
        return InstanceMPE(assignment[:, : self.num_places], log_value, best)


@dataclass(frozen=True)
class _Memory:
    """The last one-row answer: its evidence [N, C] (NaN rows: places it did not have), per
    group the occurrences' values and MPE answers (their gradients are in ``table``),
    whether each is ``known`` [n] (False: new) and whether its gradient is ``current``
    (False: new, or last evaluated without gradients)."""

    lam: Tensor
    answers: tuple[TemplateAnswers, ...]
    known: tuple[Tensor, ...]
    table: Tensor  # [1, K, N + 1 + spare, C] the jacobian table of these answers (see InstanceSPN._jacobian_table)
    current: tuple[Tensor, ...]  # per group [n]: whether the occurrence's gradient in the table is current


def _rows_with_spare(num_places: int) -> int:
    """Rows of a one-row jacobian table: the places, the PAD row and a quarter more."""
    return num_places + 1 + num_places // 4 + 16


def _one_place_forms(spn: SPN, weights: LogWeights, memo: PatternMemo | None) -> tuple[Tensor, Tensor]:
    """A one-place template's P(X = c) and log max_y P(X = c, y) [C] (see :class:`_Group`),
    computed once per model when it has a memo."""
    if memo is not None and memo.one_place is not None:
        return memo.one_place
    with torch.no_grad():
        states = torch.eye(spn.num_states, dtype=spn.dtype)[:, None, :]
        forms = spn.log_likelihood(states, weights).exp(), spn.mpe(states, weights).log_value
    if memo is not None:
        memo.one_place = forms
    return forms


def _tabulated_values(g: _Group, evidence: Tensor, jacobian: bool) -> tuple[Tensor, Tensor | None]:
    """:meth:`_Group.values` from the group's joint table: ``S_T`` is multilinear, so its
    value is the first slot's ``lam`` against that slot's sum and ``dS_T/dlam`` the slot
    sums. Measured on the default model's six-place template (one thread), 0.22 ms for
    100 patterns against 1.3 ms as an SPN pass. Each row is scaled to a maximum of 1 first
    (and the scales' logs added back), so no product of likelihoods underflows; a pattern
    whose scaled value is below ``TABLE_VALUE_FLOOR`` (it rests on joint entries that
    single precision may have rounded away) goes through the SPN instead."""
    scale = evidence.amax(dim=2, keepdim=True)  # > 0: no evidence row is all zero
    scaled = evidence / scale
    if jacobian:
        sums = table_slot_sums(g.factor.table, scaled, g.factor.prepared)
        value = (scaled[:, 0] * sums[:, 0]).sum(dim=1)
        grad = sums / (value[:, None, None] * scale)
    else:  # the value alone: half the contraction
        value, grad = table_value(g.factor.table, scaled), None
    log_value = value.log() + scale.log().sum(dim=(1, 2))
    low = value < TABLE_VALUE_FLOOR
    if bool(low.any()):
        rows = torch.nonzero(low)[:, 0]
        exact_value, exact_grad = g.spn.log_likelihood_and_grad(evidence[rows], g.weights)
        log_value = log_value.index_copy(0, rows, exact_value)
        grad = None if grad is None else grad.index_copy(0, rows, exact_grad)
    return log_value, grad


def _write_jacobians(table: Tensor, g: _Group, jacobian: Tensor, rows: Tensor | None) -> None:
    """Write the gradients ``jacobian`` [B, r, |T|, C] of group ``g``'s occurrences ``rows``
    (None: all) into ``table`` [B, K, >= N + 1, C] at (partition, place) of every slot."""
    partition, index = (g.partition, g.index) if rows is None else (g.partition[rows], g.index[rows])
    table[:, partition[:, None].expand_as(index), index] = jacobian


def _evaluate(
    g: _Group, padded: Tensor, codes: Tensor, index: Tensor, query: bool = True, mpe: bool = True, jacobian: bool = True
) -> TemplateAnswers:
    """Answers [B, n] of the occurrences ``index`` [n, |T|] of group ``g`` (values, and
    gradients with ``jacobian``, with ``query``; the MPE with ``mpe``): each distinct
    evidence pattern (:func:`_dedupe`) goes through the template SPN once, unless the
    group's memo already knows it (it keeps complete answers: read when values and MPE are
    asked for, the answer path, and added to only when gradients are too)."""
    pat = _dedupe(padded, codes, index)
    memo = g.memo if query and mpe and g.categorical is None else None
    if memo is None:
        return _pattern_answers(g, pat.evidence, query, mpe, jacobian).take(pat.inverse)
    keys = memo.keys_of(pat.codes)
    found, position = memo.lookup(keys)
    if bool(found.all()):
        remembered = memo.answers.take(position)
        return (remembered if jacobian else replace(remembered, jacobian=None)).take(pat.inverse)
    missing = ~found
    computed = _pattern_answers(g, pat.evidence[missing], query, mpe, jacobian)
    unique = computed
    if bool(found.any()):
        unique = TemplateAnswers(*(None if f is None else torch.empty((found.shape[0], *f.shape[1:]), dtype=f.dtype) for f in computed.fields()))
        for mine, known, new in zip(unique.fields(), memo.answers.take(position[found]).fields(), computed.fields()):
            if mine is not None:
                mine[found], mine[missing] = known, new
    if jacobian:
        memo.add(keys[missing], computed)
    return unique.take(pat.inverse)


def _pattern_answers(g: _Group, evidence: Tensor, query: bool, mpe: bool, jacobian: bool = True) -> TemplateAnswers:
    """The template SPN's answers on distinct patterns ``evidence`` [U, |T|, C]."""
    value, gradient = g.values(evidence, jacobian=jacobian) if query else (None, None)
    if not mpe:
        return TemplateAnswers(value, gradient)
    with torch.no_grad():
        log_value, state = g.mpe(evidence)
    return TemplateAnswers(value, gradient, log_value, state)


@dataclass(frozen=True)
class _Patterns:
    """Distinct evidence patterns of a template's occurrences: ``evidence`` [U, |T|, C],
    for every (batch row, occurrence) the index of its pattern, ``inverse`` [B, n], and each
    pattern's slot ``codes`` [U, |T|] (:func:`_place_codes`), which key the pattern memo."""

    evidence: Tensor
    inverse: Tensor
    codes: Tensor


def _place_codes(padded: Tensor) -> Tensor:
    """[B, N + 1] a code per evidence row such that equal codes mean equal rows: the category
    of a one-hot row, C for a row of ones, and a fresh code for any other row."""
    batch, rows, c = padded.shape
    one_hot = ((padded == 0) | (padded == 1)).all(dim=2) & (padded.sum(dim=2) == 1)
    ones = (padded == 1).all(dim=2)
    codes = torch.where(one_hot, padded.argmax(dim=2), torch.full(one_hot.shape, c, device=padded.device))
    other = ~(one_hot | ones)
    fresh = torch.cumsum(other.flatten(), 0).view(batch, rows) + c
    return torch.where(other, fresh, codes)


def _dedupe(padded: Tensor, codes: Tensor, index: Tensor) -> _Patterns:
    """Occurrences (of all batch rows) with equal slot codes share one pattern.

    Observed and unknown places repeat a lot (K partitions of one map re-use places, and a
    map has few categories), so a query evaluates each template SPN on a few distinct
    patterns instead of every occurrence. Codes are packed into one int64 per occurrence
    when they fit (mixed radix), else rows are compared with ``unique(dim=0)``.
    """
    batch, n, size = padded.shape[0], index.shape[0], index.shape[1]
    slots = codes[:, index].reshape(batch * n, size)
    base = int(codes.max()) + 1 if codes.numel() else 1
    if size * math.log2(max(base, 2)) < 62:
        powers = base ** torch.arange(size, dtype=torch.long, device=codes.device)
        _, inverse = torch.unique(slots @ powers, return_inverse=True)
    else:
        _, inverse = torch.unique(slots, dim=0, return_inverse=True)
    unique_count = int(inverse.max()) + 1 if inverse.numel() else 0
    representative = torch.zeros(unique_count, dtype=torch.long, device=codes.device)
    representative.scatter_(0, inverse, torch.arange(inverse.numel(), device=codes.device))
    rep_batch, rep_occ = representative // n, representative % n
    evidence = padded[rep_batch[:, None], index[rep_occ]]  # [U, |T|, C]
    return _Patterns(evidence, inverse.view(batch, n), slots[representative])
