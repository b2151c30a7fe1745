"""Map-wide beliefs: loopy belief propagation with the template SPNs as factors.

The instance SPN (:mod:`topo_spn.models.instance_spn`) is a *mixture* over K partitions: in
partition k a place sees only the other places of its own template occurrence, and
averaging K such local views never lets context travel further than one template. A hidden
place between a corridor and an office is then never called a doorway, while a pairwise MRF
(a product over all edges) gets half of them. Here the K partitions are instead *multiplied*
(a product of experts), and beliefs come from loopy BP on that product, so that evidence
reaches every place through chains of overlapping occurrences (docs/design.md, "Map-wide
beliefs").

The model. Every occurrence g (template T, places x_g) of every partition is a factor

    psi_g(x_g) = P_T(x_g) / prod_s q_{T,s}(x_{g,s})

where ``q_{T,s}`` is the marginal of slot s under P_T: the ratio keeps only what the
template says about the places' *dependence* (for a pair template it is the PMI potential
P(a, b) / (P(a) P(b)) of the MRF baseline). The unary of a place is counted once, as the
geometric mean over its K occurrences of their slot marginals, ``p_v = prod_g q^(1/K)``,
mixed with ``unary_floor`` per class so that a class the training maps never had (Freiburg
has no lab and no meeting room) stays possible where the evidence says so:

    P(x | lam) ∝ prod_v lam_v(x_v) p_v(x_v) prod_g psi_g(x_g)^alpha_g

An edge of the map lies inside a template in only some of the K partitions (doorway edges,
between templates, less often than corridor edges), so ``alpha_g`` is ``strength`` times the
mean over g's map edges of 1 / (the number of occurrences holding that edge): with
``strength = 1`` every covered edge counts about once over the whole product, as the MRF
counts each of its edges once.

How much an occurrence's context counts also depends on what is known there. Where its
other places are observed, its message is an exact conditional that no loop of uncertain
beliefs feeds back into; where they carry soft evidence, the same context reaches a place
through many overlapping occurrences and loops, and counting it more over-rules good local
evidence. So ``alpha_g`` grows linearly with the share of g's places that are clamped, up
to ``clamped_strength`` times. Measured on cross-building splits (every third COLD map,
5 classes with UN kept; strength 1): 20 % hidden, macro accuracy .809 / .836 / .847 for
clamped strengths 1 / 2 / 3 (Freiburg -> Stockholm; the MRF .829), while a uniform
strength of 2 that also helps the hidden places costs .936 -> .898 macro at GraphSPN's noise
level 2, where every place has soft evidence (the MRF .916).

Messages. A factor's message to its slot s is exact, from its template SPN: with the
incoming (cavity) messages as soft evidence ``lam_t = nu_t / q_{T,t}``, ``dS_T/dlam_s(c)``
sums P_T over every completion with x_s = c, weighted by the other slots' messages (S_T is
multilinear, so this does not depend on lam_s): one upward and backward pass of the
template SPN gives every slot's message, for all occurrences of the template in one batch
(a pair's or a three's joint table instead, :mod:`topo_spn.models.template_factor`).
Messages are raised to alpha (tempered, as in fractional BP), damped in log space and
iterated until they change less than ``tolerance``: all occurrences of one template update
in parallel, the templates in turn, each reading the messages the previous ones just sent
(on the synthetic 1,024-place building 17 updates instead of 19 in parallel, the same fixed
point). Only what can still change is recomputed: a factor none of whose free places
moved, or with a single free place (whose message, an exact conditional given the clamped
others, is final after the first update), is not evaluated again. On a factor graph that is a
tree, with alpha = 1, the beliefs are the exact marginals of the product (tested).
One-place occurrences are constant ratio factors (psi = 1) and send nothing; their slot
marginal enters p_v.

The same machinery gives a leave-one-out score of a full labelling (all places clamped):
each factor's message is then the exact conditional of its slot given the other slots, so
``P(x_v | rest) ∝ p_v prod_g mu_g^alpha`` needs no iteration: a pseudo-likelihood that,
unlike ``log S``, compares every place with all of its template contexts at once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from topo_spn.graph.partition import PartitionSet
from topo_spn.graph.sorted_keys import unique_keys
from topo_spn.models.template_factor import TemplateFactor
from topo_spn.spn.scatter import add_at

UNDAMPED_UPDATES = 8  # damping starts after this many updates without convergence
LOG_FLOOR = -30.0  # messages never rule a class out entirely (float32 SPN passes underflow)


@dataclass(frozen=True)
class BPSettings:
    """Loopy BP settings: ``strength`` and ``clamped_strength`` of the message exponents and
    the ``unary_floor`` of every class's prior (see the module docstring), at most
    ``iterations`` updates, the stopping ``tolerance`` on the largest change of a
    log message, and the geometric ``damping`` of the messages (0: none), switched on only
    after ``UNDAMPED_UPDATES`` updates without convergence.

    Why damp only then: the tempered messages usually converge undamped in ~6 updates on
    COLD-sized maps, three times faster than with damping 0.5 throughout; on a 1,024-place
    building some messages oscillated undamped (135 updates); damped after the first 8
    it converges in 11.

    Why a unary floor of .01: trained on Freiburg, the template SPNs give a lab or meeting
    room a prior near 1e-7, which no evidence overcomes; on Stockholm's maps under GraphSPN's
    level-1 noise (cold10, every fourth map) accuracy was .834 with no floor, .838 / .884 /
    .953 with floors 1e-4 / 1e-3 / 1e-2 (the MRF, whose Laplace counts do the same, .967),
    while level 4, 20 % hidden and the 5-class maps moved by at most .01."""

    strength: float = 1.0
    clamped_strength: float = 3.0
    unary_floor: float = 0.01
    iterations: int = 30
    damping: float = 0.5
    tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if not 0 <= self.unary_floor < 1:
            raise ValueError(f"unary_floor must be in [0, 1), got {self.unary_floor!r}")
        for name in ("strength", "clamped_strength"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be positive, got {value!r}")
        if not isinstance(self.iterations, int) or self.iterations < 1:
            raise ValueError(f"iterations must be a positive integer, got {self.iterations!r}")
        if not 0 <= self.damping < 1:
            raise ValueError(f"damping must be in [0, 1), got {self.damping!r}")
        if not self.tolerance > 0:
            raise ValueError(f"tolerance must be positive, got {self.tolerance!r}")


@dataclass(frozen=True)
class _Factors:
    """All multi-place occurrences of one template: its factor and gather index."""

    factor: TemplateFactor
    group: int  # index of its template group in the partition set
    index: Tensor  # long [n, |T|], PAD slots -> row num_places (a dummy row)
    filled: Tensor  # bool [n, |T|]
    alpha: Tensor  # [n, 1, 1] the exponent of each occurrence's messages

    def subset(self, keep: Tensor) -> _Factors:
        """The occurrences where ``keep`` [n] is true."""
        return replace(self, index=self.index[keep], filled=self.filled[keep], alpha=self.alpha[keep])

    def exponents(self, clamped: Tensor, clamped_strength: float) -> Tensor:
        """[B, n, 1, 1] message exponents under ``clamped`` [B, N + 1]: ``alpha`` scaled from 1
        (no other place observed) up to ``clamped_strength`` (all observed) by the share of
        the occurrence's filled slots whose places are clamped."""
        share = (clamped[:, self.index] & self.filled).sum(dim=2) / self.filled.sum(dim=1)  # [B, n]
        return self.alpha[None] * (1 + (clamped_strength - 1) * share.to(self.alpha.dtype))[..., None, None]

    def messages(self, log_cavity: Tensor) -> Tensor:
        """Normalised log factor-to-place messages [B, n, |T|, C] from log cavity messages of
        the same shape (PAD slots are marginalised, whatever their cavity)."""
        batch, n, size, c = log_cavity.shape
        log_q = self.factor.log_slot_marginals
        log_lam = log_cavity - log_q
        log_lam = log_lam - log_lam.amax(dim=3, keepdim=True)
        lam = torch.where(self.filled[None, :, :, None], log_lam.exp(), torch.ones((), dtype=log_lam.dtype))
        sums = self.factor.slot_sums(lam.reshape(batch * n, size, c))
        log_mu = sums.reshape(batch, n, size, c).clamp_min(1e-30).log() - log_q
        log_mu = log_mu - torch.logsumexp(log_mu, dim=3, keepdim=True)
        return log_mu.clamp_min(LOG_FLOOR)


@dataclass(frozen=True)
class MapBeliefs:
    """``marginals`` [B, N, C] (the BP beliefs; clamped places one-hot), ``log_cavity``
    [B, N, C] each place's normalised log belief without its own evidence (what the rest of
    the map says about it) and the number of ``iterations`` run."""

    marginals: Tensor
    log_cavity: Tensor
    iterations: int


@dataclass(frozen=True)
class _Memory:
    """The last one-row query: its evidence [N, C] (NaN rows: places it did not have) and,
    per factor group, the messages [n, |T|, C] and whether each occurrence's were computed
    (``known`` [n]; fully clamped ones are not)."""

    lam: Tensor
    log_mu: tuple[Tensor, ...]
    known: tuple[Tensor, ...]


class MapBP:
    """Loopy BP over the factors of a map's K partitions (see the module docstring).

    Built once per map structure, like :class:`~topo_spn.models.instance_spn.InstanceSPN`,
    from the same partitions and template SPNs; queries take evidence ``lam`` [B, N, C].
    """

    def __init__(
        self,
        partitions: PartitionSet,
        edges: np.ndarray,
        template_factors: Mapping[str, TemplateFactor],
        settings: BPSettings | None = None,
    ) -> None:
        self.settings = settings or BPSettings()
        self.num_places = n = partitions.num_places
        k = partitions.num_partitions
        alphas = _edge_normalised_exponents(partitions, np.asarray(edges, dtype=np.int64).reshape(-1, 2), self.settings.strength)
        num_states = next(iter(template_factors.values())).spn.num_states
        dtype = next(iter(template_factors.values())).spn.dtype
        log_unary = torch.zeros(n + 1, num_states, dtype=dtype)
        factors = []
        for group, (occ, alpha) in enumerate(zip(partitions.occurrences, alphas)):
            if len(occ) == 0:
                continue
            factor = template_factors[occ.template.name]
            log_q = factor.log_slot_marginals
            places = torch.from_numpy(occ.places.copy())
            filled = places >= 0
            index = torch.where(filled, places, n)
            contrib = torch.where(filled[..., None], log_q[None].expand(len(occ), -1, -1), torch.zeros((), dtype=dtype))
            log_unary.index_add_(0, index.flatten(), contrib.flatten(0, 1) / k)
            if occ.template.size > 1:
                alpha_t = torch.from_numpy(alpha).to(dtype)[:, None, None]
                factors.append(_Factors(factor, group, index, filled, alpha_t))
        floor = self.settings.unary_floor
        if floor * num_states >= 1:
            raise ValueError(f"unary_floor {floor} leaves nothing of the prior of {num_states} categories")
        self.log_unary = torch.log(torch.softmax(log_unary[:n], dim=1) * (1 - num_states * floor) + floor)
        self._factors = tuple(factors)
        self._memory: _Memory | None = None

    def beliefs(self, lam: Tensor, warm: bool = False) -> MapBeliefs:
        """Beliefs of every place under evidence ``lam`` [B, N, C] (one-hot rows clamp, rows of
        ones are unknown, others likelihoods).

        Factors whose places are all clamped (in every batch row) are skipped: their
        messages reach only clamped places, whose beliefs they cannot change. So a mostly
        observed map costs its unknown places' factors, not all K partitions; ``log_cavity``
        is then exact only for places that are not clamped.

        ``warm`` (one batch row): start from the messages of the previous one-row query (or
        of the previous revision's, see :meth:`inherit`) and update first only the factors
        that touch a place whose evidence changed, or that are new: an update that changes
        a few places costs the messages it changes, not the whole map's (docs/design.md,
        "Growing maps"). The result agrees with a cold start to about the tolerance.
        """
        return self._propagate(lam, self.settings.iterations, skip_clamped=True, warm=warm)

    def inherit(self, previous: MapBP, kept: Sequence[np.ndarray], new_of_old: np.ndarray) -> None:
        """Take over ``previous``'s last messages for the occurrences this map kept from its
        partitions (``kept[group]`` [n]: the occurrence's index in ``previous``'s group, -1
        if new; ``new_of_old`` maps its places to these, -1 if removed), so that the next
        warm query starts there."""
        memory = previous._memory
        if memory is None:
            return
        old = {f.group: (mu, known) for f, mu, known in zip(previous._factors, memory.log_mu, memory.known)}
        log_mu, known = [], []
        for f in self._factors:
            mu = torch.zeros(*f.index.shape, memory.lam.shape[1], dtype=self.log_unary.dtype)
            done = torch.zeros(f.index.shape[0], dtype=torch.bool)
            if f.group in old:  # rows of new occurrences copy row 0 but are not known
                rows = torch.from_numpy(np.asarray(kept[f.group], dtype=np.int64))
                mu = old[f.group][0].index_select(0, rows.clamp_min(0))
                done = old[f.group][1][rows.clamp_min(0)] & (rows >= 0)
            log_mu.append(mu)
            known.append(done)
        lam = torch.full((self.num_places, memory.lam.shape[1]), torch.nan, dtype=memory.lam.dtype)
        survived = torch.from_numpy(np.asarray(new_of_old, dtype=np.int64))
        lam[survived[survived >= 0]] = memory.lam[survived >= 0]
        self._memory = _Memory(lam, tuple(log_mu), tuple(known))

    def pseudo_log_likelihood(self, labels: Tensor) -> Tensor:
        """[B, N] ``log P(x_v | x_rest)`` of labellings ``labels`` [B, N] (-1: unlabelled, NaN
        out). With every other place of a factor labelled, its message is the exact
        conditional of the slot, so one pass over every factor suffices; unlabelled places
        are marginalised by their prior in that one pass."""
        c = self.log_unary.shape[1]
        known = labels >= 0
        lam = torch.where(known[..., None], torch.nn.functional.one_hot(labels.clamp_min(0), c).to(self.log_unary.dtype), 1.0)
        cavity = self._propagate(lam, 1, skip_clamped=False, in_turn=False).log_cavity
        value = cavity.gather(2, labels.clamp_min(0)[..., None])[..., 0]
        return torch.where(known, value, torch.nan)

    def _propagate(
        self, lam: Tensor, limit: int, skip_clamped: bool, in_turn: bool = True, warm: bool = False
    ) -> MapBeliefs:
        """Message updates until the largest change is below the tolerance (at most
        ``limit``); with ``skip_clamped``, over the factors with a place not clamped in some
        batch row only; templates ``in_turn`` (else all in parallel, every message computed
        from the previous update's); ``warm``: see :meth:`beliefs`. One-row queries over
        the skipped factors are remembered for the next warm one."""
        if lam.dim() != 3 or lam.shape[1] != self.num_places:
            raise ValueError(f"evidence must be [batch, {self.num_places}, categories], got {tuple(lam.shape)}")
        s = self.settings
        batch, n, c = lam.shape
        with torch.no_grad():
            log_lam = lam.to(self.log_unary.dtype).log()
        pad = torch.zeros(batch, 1, c, dtype=log_lam.dtype)
        log_lam = torch.cat([log_lam, pad], dim=1)  # [B, N + 1, C]; row N: PAD
        log_unary = torch.cat([self.log_unary.expand(batch, -1, -1), pad], dim=1)
        clamped = torch.cat([_clamped(lam), torch.zeros(batch, 1, dtype=torch.bool)], dim=1)  # [B, N + 1]
        fixed = clamped.all(dim=0)  # clamped in every row: one-hot whatever reaches them
        fixed[n] = True  # PAD slots
        if skip_clamped:
            keeps = [~fixed[f.index].all(dim=1) for f in self._factors]
        else:
            keeps = [torch.ones(f.index.shape[0], dtype=torch.bool) for f in self._factors]
        factors = [f.subset(keep) for f, keep in zip(self._factors, keeps)]
        exponents = [f.exponents(clamped, s.clamped_strength) for f in factors]  # [B, n, 1, 1] each
        log_mu = [torch.zeros(batch, *f.index.shape, c, dtype=log_lam.dtype) for f in factors]
        active = [torch.ones(f.index.shape[0], dtype=torch.bool) for f in factors]
        memory = self._memory if warm and batch == 1 else None
        if memory is not None:
            dirty = torch.cat([~(lam[0].to(memory.lam.dtype) == memory.lam).all(dim=1), torch.zeros(1, dtype=torch.bool)])
            for i, (f, keep) in enumerate(zip(factors, keeps)):
                known = memory.known[i][keep]
                log_mu[i][0] = torch.where(known[:, None, None], memory.log_mu[i][keep], log_mu[i][0])
                active[i] = ~known | dirty[f.index].any(dim=1)
        # A message to a slot depends on the other slots only, and only messages to free
        # places matter: a factor with one free place sends it an exact conditional at once.
        free = ~fixed
        reused = [(free[f.index] & f.filled).sum(dim=1) >= 2 for f in factors]
        iterations, damping = 0, 0.0
        total = _total(log_unary, factors, exponents, log_mu)  # the places' incoming log messages and unaries
        while iterations < limit:
            change = total if in_turn else torch.zeros_like(total)  # what the next template reads
            moved = torch.zeros(n + 1, dtype=torch.bool)  # places whose incoming messages changed
            for i, f in enumerate(factors):
                if not bool(active[i].any()):
                    continue
                part = f.subset(active[i])
                old = log_mu[i][:, active[i]]
                new = part.messages(total[:, part.index] + log_lam[:, part.index] - exponents[i][:, active[i]] * old)
                if damping:
                    new = damping * old + (1 - damping) * new
                    new = new - torch.logsumexp(new, dim=3, keepdim=True)
                step = new - old
                changed = step.abs().amax(dim=(0, 2, 3)) >= s.tolerance  # per occurrence
                log_mu[i][:, active[i]] = new
                add_at(change, 1, part.index.flatten(), (exponents[i][:, active[i]] * step).flatten(1, 2))
                moved[part.index[changed].flatten()] = True
            if not in_turn:
                total += change
            iterations += 1
            moved &= free  # a clamped place's cavity, and so what it sends, never changes
            if not bool(moved.any()):
                break
            # a factor none of whose places moved would send the same messages again
            active = [moved[f.index].any(dim=1) & again for f, again in zip(factors, reused)]
            if iterations == UNDAMPED_UPDATES:  # not converged yet: oscillating, damp from now on
                damping = s.damping
        if batch == 1 and skip_clamped:
            self._remember(lam[0], keeps, log_mu)
        incoming = total[:, :n]
        log_cavity = incoming - torch.logsumexp(incoming, dim=2, keepdim=True)
        marginals = torch.softmax(log_lam[:, :n] + incoming, dim=2)
        return MapBeliefs(marginals, log_cavity, iterations)

    def _remember(self, lam: Tensor, keeps: list[Tensor], log_mu: list[Tensor]) -> None:
        """Keep a one-row query's evidence and messages (``log_mu[i]`` [1, kept rows, ...]
        of the rows ``keeps[i]`` of factor group i) for the next warm query."""
        full_mu, known = [], []
        for f, keep, mu in zip(self._factors, keeps, log_mu):
            full = torch.zeros(*f.index.shape, lam.shape[1], dtype=mu.dtype)
            full[keep] = mu[0]
            full_mu.append(full)
            known.append(keep.clone())
        self._memory = _Memory(lam.clone(), tuple(full_mu), tuple(known))


def _total(base: Tensor, factors: list[_Factors], exponents: list[Tensor], log_mu: list[Tensor]) -> Tensor:
    """[B, N + 1, C] ``base`` plus every incoming log message times its exponent (row N: PAD)."""
    total = base.clone()
    for f, alpha, mu in zip(factors, exponents, log_mu):
        add_at(total, 1, f.index.flatten(), (alpha * mu).flatten(1, 2))
    return total


def _clamped(lam: Tensor) -> Tensor:
    """[B, N] whether each place's evidence is one-hot (an observed category)."""
    return ((lam == 0) | (lam == 1)).all(dim=2) & (lam.sum(dim=2) == 1)


def _edge_normalised_exponents(partitions: PartitionSet, edges: np.ndarray, strength: float) -> list[np.ndarray]:
    """Per template group, [n] exponent of each occurrence: ``strength`` x the mean over the
    map edges inside the occurrence of 1 / (the number of occurrences, over all K
    partitions, that hold that edge).

    Why: an edge lies inside a template in only some partitions (doorway edges, between
    templates, less often than corridor edges). Weighting each occurrence by how often its
    edges are covered counts every covered edge about once over the whole product, as the
    pairwise MRF counts each of its edges once, instead of favouring the often-covered ones.

    An edge is inside an occurrence of partition k when both its ends belong to the same
    one: with each partition's owner of every place, that is K comparisons per edge (no
    search over the occurrences' place pairs).
    """
    n, k = partitions.num_places, partitions.num_partitions
    sizes = [len(occ) for occ in partitions.occurrences]
    if edges.size == 0 or n == 0:  # templates are connected: no edges, no multi-place occurrences
        return [np.zeros(size) for size in sizes]
    low, high = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    keys = unique_keys((low * (n + 1) + high)[low != high])
    edges = np.stack([keys // (n + 1), keys % (n + 1)], axis=1)
    owner = np.empty((k, n + 1), dtype=np.int64)  # global occurrence index of each (partition, place); column n: PAD
    offset = 0
    for occ in partitions.occurrences:
        slots = np.where(occ.places >= 0, occ.places, n)
        owner[occ.partition[:, None], slots] = offset + np.arange(len(occ))[:, None]
        offset += len(occ)
    ends = owner[:, edges[:, 0]]  # [K, E]
    part, edge = np.nonzero(ends == owner[:, edges[:, 1]])  # edge inside an occurrence of partition part
    holder = ends[part, edge]
    coverage = np.bincount(edge, minlength=edges.shape[0])
    total = np.bincount(holder, weights=1.0 / coverage[edge], minlength=offset)
    count = np.bincount(holder, minlength=offset)
    mean = strength * total / np.maximum(count, 1)
    return list(np.split(mean, np.cumsum(sizes)[:-1]))
