"""Map-wide beliefs: loopy belief propagation with the template SPNs as factors.

The instance SPN (:mod:`topo_spn.models.template.instance_spn`) is a *mixture* over K partitions: in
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
(a pair's or a three's joint table instead, :mod:`topo_spn.models.template.factor`).
Messages are raised to alpha (tempered, as in fractional BP), damped in log space and
iterated until they change less than ``tolerance``: all occurrences of one template update
in parallel, the templates in turn, each reading the messages the previous ones just sent
(on the synthetic 1,024-place building 17 updates instead of 19 in parallel, the same fixed
point). Only what can still change is recomputed: a factor none of whose free places
moved (received a message that changed by the tolerance or more), or with a single free
place (whose message, an exact conditional given the clamped others, is final after the
first update), is not evaluated again. On a factor graph that is a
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
from topo_spn.graph.partition_update import numbering_kept
from topo_spn.graph.row_tests import any_marked
from topo_spn.models.superseded import StopCheck, stop_if_asked
from topo_spn.models.template.factor import TemplateFactor
from topo_spn.models.template.factor_weights import FactorWeights, factor_weights, updated_factor_weights
from topo_spn.spn.narrow_softmax import softmax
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

    Why a tolerance of 3e-3, not 1e-3: with soft evidence at every visited place (a place
    classifier's), the last updates of a warm start creep down a slow mode (each change
    about 0.8 of the one before), so the tighter stop costs a third more updates for
    beliefs that move by less than 1e-3. Measured on the bench's growing 139-place floor
    (COLD-trained model): a median 9 warm updates instead of 13, the largest belief
    difference to BP converged to 1e-6 1.2e-3 instead of 4.3e-4; hidden-place accuracy over
    the revisions of COLD maps grown from half their size, cross-building, was the same
    with observed categories and with soft evidence (one place of 53,577 differs).

    Why damp only then: the tempered messages usually converge undamped in ~6 updates on
    COLD-sized maps, three times faster than with damping 0.5 throughout; on a 1,024-place
    building some messages oscillated undamped (135 updates); damped after the first 8
    it converges in 11.

    Why a unary floor of .01: trained on Freiburg, the template SPNs give a lab or meeting
    room a prior near 1e-7, which no evidence overcomes; on Stockholm's maps under GraphSPN's
    level-1 noise (cold10, every fourth map) accuracy was .834 with no floor, .838 / .884 /
    .953 with floors 1e-4 / 1e-3 / 1e-2 (the MRF, whose Laplace counts do the same, .967),
    while level 4, 20 % hidden and the 5-class maps moved by at most .01.

    Why ``soft_strength`` stays 1: it scales the exponent by the share of an occurrence's
    places with soft (likelihood) evidence, and weaker coupling there is a trade. Measured
    cross-building (thesis4 with UN, Freiburg -> Stockholm / Stockholm -> Freiburg, accuracy /
    macro), 1 against 0.4: GraphSPN noise level 4 .928/.858 / .940/.890 against .952/.891 /
    .971/.928, and the place classifier's evidence .553/.542 / .663/.421 against .570/.561 /
    .654/.413 (NLL 5.2 / 3.7 against 2.8 / 2.5); but every corrupted noise level loses, level
    2 corrupted .901/.800 / .920/.844 against .891/.771 / .900/.771, where the MRF (.910/.815
    / .923/.846) already leads. Confidently wrong evidence needs the full coupling to be
    overruled."""

    strength: float = 1.0
    clamped_strength: float = 3.0
    soft_strength: float = 1.0
    unary_floor: float = 0.01
    iterations: int = 30
    damping: float = 0.5
    tolerance: float = 3e-3

    def __post_init__(self) -> None:
        if not 0 <= self.unary_floor < 1:
            raise ValueError(f"unary_floor must be in [0, 1), got {self.unary_floor!r}")
        for name in ("strength", "clamped_strength", "soft_strength"):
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
    padded: bool  # whether some occurrence has an empty slot

    def subset(self, keep: Tensor) -> _Factors:
        """The occurrences where ``keep`` [n] is true."""
        return replace(self, index=self.index[keep], filled=self.filled[keep], alpha=self.alpha[keep])

    def exponents(self, clamped: Tensor, soft: Tensor, settings: BPSettings) -> Tensor:
        """[B, n, 1, 1] message exponents under ``clamped`` and ``soft`` [B, N + 1] (one-hot
        and likelihood evidence): ``alpha`` scaled from 1 (no place of the occurrence with
        evidence) towards ``clamped_strength`` by the share of its filled slots whose places
        are clamped, and towards ``soft_strength`` by the share with soft evidence."""
        filled = self.filled.sum(dim=1)
        clamped_share = (clamped[:, self.index] & self.filled).sum(dim=2) / filled  # [B, n]
        soft_share = (soft[:, self.index] & self.filled).sum(dim=2) / filled
        scale = 1 + (settings.clamped_strength - 1) * clamped_share + (settings.soft_strength - 1) * soft_share
        return self.alpha[None] * scale.to(self.alpha.dtype)[..., None, None]

    def messages(self, log_cavity: Tensor, rows: Tensor | None = None) -> Tensor:
        """Normalised log factor-to-place messages [B, n, |T|, C] from log cavity messages of
        the same shape, of all occurrences or of those at ``rows`` (PAD slots are
        marginalised, whatever their cavity)."""
        batch, n, size, c = log_cavity.shape
        log_lam = log_cavity - self.factor.log_slot_marginals
        lam = (log_lam - log_lam.amax(dim=3, keepdim=True)).exp()
        if self.padded:  # none of the default templates has empty slots: two operations saved per update
            filled = self.filled if rows is None else self.filled.index_select(0, rows)
            lam = torch.where(filled[None, :, :, None], lam, torch.ones((), dtype=lam.dtype))
        sums = self.factor.slot_sums(lam.reshape(batch * n, size, c))
        ratio = sums.reshape(batch, n, size, c).clamp_min(1e-30) * self.factor.inverse_slot_marginals
        return (ratio / ratio.sum(dim=3, keepdim=True)).log().clamp_min(LOG_FLOOR)  # torch's logsumexp: 3x this on 4 classes


@dataclass(frozen=True)
class MapBeliefs:
    """``marginals`` [B, N, C] (the BP beliefs; clamped places one-hot), ``log_cavity``
    [B, N, C] each place's normalised log belief without its own evidence (what the rest of
    the map says about it) and the number of ``iterations`` run."""

    marginals: Tensor
    log_cavity: Tensor
    iterations: int


@dataclass
class _State:
    """BP's messages for a batch of evidence and what they add up to, kept between queries.

    ``lam`` [B, N, C] the evidence they answer (NaN rows: not seen yet); per factor group the
    messages ``log_mu`` [B, n, |T|, C], whether each occurrence's were computed (``known``
    [n]) and are ``counted`` (not every place of it clamped), which of those have ``again``
    [n] at least two free places (a message to a place depends on the others only, so one
    with a single free place sends it an exact conditional at once), the ``exponent`` [B, n] each
    was counted with in ``total`` [B, N + 1, C] (the places' unaries plus every counted
    message times its exponent; row N: PAD), and ``stale`` [n]: occurrences whose exponent
    must be recomputed although their places' evidence did not change (their alpha did).
    Kept up to date in place, so that a query that changes a few places costs those places'
    factors, not a pass over every occurrence's messages."""

    lam: Tensor
    log_mu: list[Tensor]
    known: list[Tensor]
    counted: list[Tensor]
    again: list[Tensor]
    exponent: list[Tensor]
    stale: list[Tensor]
    total: Tensor


class MapBP:
    """Loopy BP over the factors of a map's K partitions (see the module docstring).

    Built once per map structure, like :class:`~topo_spn.models.template.instance_spn.InstanceSPN`,
    from the same partitions and template SPNs; queries take evidence ``lam`` [B, N, C].
    ``weights`` (optional): the factors' exponents and unary sums when already known
    (:meth:`successor` derives them from the previous revision's).
    """

    def __init__(
        self,
        partitions: PartitionSet,
        edges: np.ndarray,
        template_factors: Mapping[str, TemplateFactor],
        settings: BPSettings | None = None,
        weights: FactorWeights | None = None,
    ) -> None:
        self.settings = settings or BPSettings()
        self.partitions = partitions
        self.template_factors = template_factors
        self.num_places = n = partitions.num_places
        log_qs = [template_factors[occ.template.name].log_slot_marginals for occ in partitions.occurrences]
        self.weights = factor_weights(partitions, edges, log_qs, self.settings.strength) if weights is None else weights
        num_states = next(iter(template_factors.values())).spn.num_states
        dtype = next(iter(template_factors.values())).spn.dtype
        factors = []
        for group, (occ, alpha) in enumerate(zip(partitions.occurrences, self.weights.alphas)):
            if len(occ) == 0 or occ.template.size == 1:
                continue
            filled = occ.places >= 0
            alpha_t = torch.from_numpy(alpha).to(dtype)[:, None, None]
            index = torch.from_numpy(occ.slots_reading(n))
            factors.append(_Factors(template_factors[occ.template.name], group, index, torch.from_numpy(filled), alpha_t, not filled.all()))
        floor = self.settings.unary_floor
        if floor * num_states >= 1:
            raise ValueError(f"unary_floor {floor} leaves nothing of the prior of {num_states} categories")
        prior = softmax(self.weights.log_unary_sum, dim=1) * (1 - num_states * floor) + floor
        self.log_unary = torch.log(prior).to(dtype)
        self._factors = tuple(factors)
        self._state: _State | None = None

    @classmethod
    def successor(cls, previous: MapBP, partitions: PartitionSet, edges: np.ndarray, kept: Sequence[np.ndarray], new_of_old: np.ndarray) -> MapBP:
        """The BP of the next revision of ``previous``'s map, partitioned from its partitions
        (``kept[group]`` [n]: each occurrence's index in ``previous``'s group, -1 if new;
        ``new_of_old`` maps its places to these, -1 if removed): exponents and unaries
        updated where the partitions changed (:mod:`topo_spn.models.template.factor_weights`), and the
        next warm query starts from ``previous``'s last messages."""
        log_qs = [previous.template_factors[occ.template.name].log_slot_marginals for occ in partitions.occurrences]
        update = updated_factor_weights(
            previous.weights, previous.partitions, partitions, edges, kept, new_of_old, log_qs, previous.settings.strength
        )
        bp = cls(partitions, edges, previous.template_factors, previous.settings, update.weights)
        bp._state = bp._inherited_state(previous, kept, new_of_old, update.recomputed)
        return bp

    @property
    def last_evidence(self) -> Tensor | None:
        """[1, N, C] the evidence of the last one-row query whose state is kept (None: none,
        or a carried-over state with places not queried yet)."""
        state = self._state
        return None if state is None or bool(state.lam.isnan().any()) else state.lam

    @torch.inference_mode()  # its state is written in place: always in inference mode (see TemplateModel.infer)
    def beliefs(self, lam: Tensor, warm: bool = False, should_stop: StopCheck | None = None) -> MapBeliefs:
        """Beliefs of every place under evidence ``lam`` [B, N, C] (one-hot rows clamp, rows of
        ones are unknown, others likelihoods).

        Factors whose places are all clamped (in every batch row) are skipped: their
        messages reach only clamped places, whose beliefs they cannot change. So a mostly
        observed map costs its unknown places' factors, not all K partitions; ``log_cavity``
        is then exact only for places that are not clamped.

        ``warm`` (one batch row): start from the messages of the previous one-row query (or
        of the previous revision's, see :meth:`successor`) and update first only the factors
        that touch a place whose evidence changed, or that are new: an update that changes
        a few places costs the messages it changes, not the whole map's (docs/design.md,
        "Growing maps"). The result agrees with a cold start to about the tolerance.

        ``should_stop`` (optional) is asked before every update; when it says so,
        :class:`~topo_spn.models.superseded.Superseded` ends the query (and the next warm
        one starts cold).
        """
        return self._propagate(lam, self.settings.iterations, skip_clamped=True, warm=warm, should_stop=should_stop)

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
        self,
        lam: Tensor,
        limit: int,
        skip_clamped: bool,
        in_turn: bool = True,
        warm: bool = False,
        should_stop: StopCheck | None = None,
    ) -> MapBeliefs:
        """Message updates until the largest change is below the tolerance (at most
        ``limit``); with ``skip_clamped``, over the factors with a place not clamped in some
        batch row only; templates ``in_turn`` (else all in parallel, every message computed
        from the previous update's); ``warm``, ``should_stop``: see :meth:`beliefs`. The state of one-row
        queries over the skipped factors is kept for the next warm one."""
        if lam.dim() != 3 or lam.shape[1] != self.num_places:
            raise ValueError(f"evidence must be [batch, {self.num_places}, categories], got {tuple(lam.shape)}")
        s = self.settings
        batch, n, c = lam.shape
        lam = lam.to(self.log_unary.dtype)
        log_lam = torch.cat([lam.log(), torch.zeros(batch, 1, c, dtype=lam.dtype)], dim=1)  # [B, N + 1, C]; row N: PAD
        clamped = torch.cat([_clamped(lam), torch.zeros(batch, 1, dtype=torch.bool)], dim=1)  # [B, N + 1]
        soft = torch.cat([~(lam == 1).all(dim=2), torch.zeros(batch, 1, dtype=torch.bool)], dim=1) & ~clamped
        fixed = clamped.all(dim=0)  # clamped in every row: one-hot whatever reaches them
        fixed[n] = True  # PAD slots
        remember = batch == 1 and skip_clamped
        state = self._state if warm and remember and self._state is not None else self._fresh_state(batch)
        self._state = None  # updated in place below: not reusable if this query fails
        dirty = torch.cat([~(lam == state.lam).all(dim=2).all(dim=0), torch.zeros(1, dtype=torch.bool)])  # NaN rows: new
        active = []
        for i, f in enumerate(self._factors):
            rows = torch.nonzero(torch.from_numpy(any_marked(dirty.numpy(), f.index.numpy())) | state.stale[i])[:, 0]
            if rows.numel():
                self._recount(state, i, rows, (clamped, soft), fixed, skip_clamped)
            touched = torch.zeros(f.index.shape[0], dtype=torch.bool)
            touched[rows] = True
            first = torch.nonzero(state.counted[i] & (~state.known[i] | touched))[:, 0]
            active.append((first, f.index.index_select(0, first).flatten()))
            state.known[i][first] = True  # the first update below computes them (a failed query drops the state)
        total, log_mu = state.total, state.log_mu
        free = ~fixed
        again: list[Tensor] | None = None  # rows of the occurrences that can change again
        iterations, damping = 0, 0.0
        while iterations < limit:
            stop_if_asked(should_stop)
            change = total if in_turn else torch.zeros_like(total)  # what the next template reads
            moved_by = torch.zeros(n + 1, dtype=total.dtype)  # the largest change of a message each place received
            for i, f in enumerate(self._factors):
                rows, flat = active[i]  # indices, not masks: a mask over every occurrence costs a pass per use
                if rows.numel() == 0:
                    continue
                exponent = state.exponent[i].index_select(1, rows)[..., None, None]
                old = log_mu[i].index_select(1, rows)
                new = f.messages((total.index_select(1, flat) + log_lam.index_select(1, flat)).view(old.shape) - exponent * old, rows)
                if damping:
                    new = damping * old + (1 - damping) * new
                    new = new - new.exp().sum(dim=3, keepdim=True).log()  # both >= LOG_FLOOR: exp is safe
                step = new - old
                log_mu[i].index_copy_(1, rows, new)
                add_at(change, 1, flat, (exponent * step).flatten(1, 2))
                size = step.abs().amax(dim=3)
                # a scatter of the sizes, not a mask of the moved slots: 9 against 22 us per template
                moved_by.scatter_reduce_(0, flat, (size if batch == 1 else size.amax(dim=0)).view(-1), "amax")
            if not in_turn:
                total += change
            iterations += 1
            moved = (moved_by >= s.tolerance) & free  # a clamped place's cavity, and so what it sends, never changes
            if not bool(moved.any()):
                break
            # a factor none of whose places moved would send the same messages again
            again = again or [torch.nonzero(rows)[:, 0] for rows in state.again]
            active = [_rows_touching(moved, f.index, rows) for f, rows in zip(self._factors, again)]
            if iterations == UNDAMPED_UPDATES:  # not converged yet: oscillating, damp from now on
                damping = s.damping
        state.lam = lam.clone()
        if remember:
            self._state = state
        incoming = total[:, :n]
        log_cavity = incoming - torch.logsumexp(incoming, dim=2, keepdim=True)
        marginals = softmax(log_lam[:, :n] + incoming, dim=2)
        return MapBeliefs(marginals, log_cavity, iterations)

    def _fresh_state(self, batch: int) -> _State:
        """Nothing computed yet: no messages, every place unseen, the totals the unaries."""
        c, dtype = self.log_unary.shape[1], self.log_unary.dtype
        total = torch.cat([self.log_unary, torch.zeros(1, c, dtype=dtype)])[None].repeat(batch, 1, 1)
        return _State(
            lam=torch.full((batch, self.num_places, c), torch.nan, dtype=dtype),
            log_mu=[torch.zeros(batch, *f.index.shape, c, dtype=dtype) for f in self._factors],
            known=[torch.zeros(f.index.shape[0], dtype=torch.bool) for f in self._factors],
            counted=[torch.zeros(f.index.shape[0], dtype=torch.bool) for f in self._factors],
            again=[torch.zeros(f.index.shape[0], dtype=torch.bool) for f in self._factors],
            exponent=[torch.zeros(batch, f.index.shape[0], dtype=dtype) for f in self._factors],
            stale=[torch.ones(f.index.shape[0], dtype=torch.bool) for f in self._factors],
            total=total,
        )

    def _recount(self, state: _State, i: int, rows: Tensor, evidence: tuple[Tensor, Tensor], fixed: Tensor, skip_clamped: bool) -> None:
        """Re-weigh group i's occurrences ``rows`` (their places' evidence or their alpha
        changed): new exponents under ``evidence`` (clamped, soft), zero for those now skipped (every place
        fixed), and ``total`` moved by what that changes in their counted messages."""
        f = self._factors[i]
        part = f.subset(rows)
        exponent = part.exponents(*evidence, self.settings)[..., 0, 0]  # [B, r]
        counted = ~fixed[part.index].all(dim=1) if skip_clamped else torch.ones(rows.shape[0], dtype=torch.bool)
        exponent = torch.where(counted, exponent, torch.zeros((), dtype=exponent.dtype))
        held = state.known[i][rows]  # messages never computed are zero: nothing of theirs is in the totals
        if bool(held.any()):
            known_rows = rows[held]
            delta = (exponent[:, held] - state.exponent[i][:, known_rows])[..., None, None] * state.log_mu[i][:, known_rows]
            add_at(state.total, 1, part.index[held].flatten(), delta.flatten(1, 2))
        state.exponent[i][:, rows] = exponent
        state.counted[i][rows] = counted
        state.again[i][rows] = counted & ((~fixed[part.index] & part.filled).sum(dim=1) >= 2)
        state.stale[i][rows] = False

    def _inherited_state(
        self, previous: MapBP, kept: Sequence[np.ndarray], new_of_old: np.ndarray, recomputed: Sequence[np.ndarray]
    ) -> _State | None:
        """``previous``'s last one-row state carried over to this revision: messages, known
        and counted flags and exponents of the kept occurrences (those whose alpha was
        recomputed marked stale), and its totals without the dissolved occurrences'
        messages, with this revision's unaries."""
        old = previous._state
        if old is None:
            return None
        c, dtype = self.log_unary.shape[1], self.log_unary.dtype
        renumbered = torch.from_numpy(np.append(np.asarray(new_of_old, dtype=np.int64), -1))
        renumbered = torch.where(renumbered >= 0, renumbered, self.num_places)  # removed places and PAD: row N
        old_n = previous.num_places
        total = torch.zeros(1, self.num_places + 1, c, dtype=dtype)
        grown = numbering_kept(new_of_old)  # a map that only grew: places keep their rows
        if grown:
            total[:, :old_n] = old.total[:, :old_n] - previous.log_unary[None]
        else:
            total.index_add_(1, renumbered[:old_n], old.total[:, :old_n] - previous.log_unary[None])
        state = _State(torch.full((1, self.num_places, c), torch.nan, dtype=dtype), [], [], [], [], [], [], total)
        by_group = {f.group: j for j, f in enumerate(previous._factors)}
        for f in self._factors:
            j, count = by_group.get(f.group), f.index.shape[0]
            if j is None:  # a template the previous revision had no occurrence of: all new
                state.log_mu.append(torch.zeros(1, *f.index.shape, c, dtype=dtype))
                state.exponent.append(torch.zeros(1, count, dtype=dtype))
                state.known.append(torch.zeros(count, dtype=torch.bool))
                state.counted.append(torch.zeros(count, dtype=torch.bool))
                state.again.append(torch.zeros(count, dtype=torch.bool))
                state.stale.append(torch.ones(count, dtype=torch.bool))
                continue
            rows = np.asarray(kept[f.group], dtype=np.int64)
            new, source = rows < 0, np.maximum(rows, 0)
            new_rows, source_t = torch.from_numpy(np.nonzero(new)[0]), torch.from_numpy(source)
            state.log_mu.append(old.log_mu[j].index_select(1, source_t).index_fill_(1, new_rows, 0))
            state.exponent.append(old.exponent[j].index_select(1, source_t).index_fill_(1, new_rows, 0))
            for flags, previous_flags in ((state.known, old.known), (state.counted, old.counted), (state.again, old.again)):
                flags.append(torch.from_numpy(previous_flags[j].numpy()[source] & ~new))  # numpy: 3x torch's bool gather
            state.stale.append(torch.from_numpy(np.asarray(recomputed[f.group], dtype=bool) | new))
        for j, f in enumerate(previous._factors):  # every template's, also one with no occurrence left (kept: empty)
            dissolved = np.ones(f.index.shape[0], dtype=bool)
            dissolved[kept[f.group][kept[f.group] >= 0]] = False
            dissolved_rows = torch.from_numpy(np.nonzero(dissolved)[0])
            gone = f.index.index_select(0, dissolved_rows)
            contribution = old.exponent[j].index_select(1, dissolved_rows)[..., None, None] * old.log_mu[j].index_select(1, dissolved_rows)
            add_at(total, 1, renumbered[gone].flatten(), -contribution.flatten(1, 2))
        total[0, : self.num_places] += self.log_unary
        total[0, self.num_places] = 0
        if grown:
            state.lam[0, :old_n] = old.lam[0]
        else:
            state.lam[0, renumbered[:old_n][renumbered[:old_n] < self.num_places]] = old.lam[0, renumbered[:old_n] < self.num_places]
        return state


def _rows_touching(places: Tensor, index: Tensor, rows: Tensor) -> tuple[Tensor, Tensor]:
    """The occurrences among ``rows`` (ascending indices into ``index`` [n, |T|]) that hold
    a place marked in ``places`` [N + 1], ascending (only those rows are looked at), and
    their slots' places, flat: the next update's gather index, taken here at no extra cost."""
    listed = rows.numpy()
    slots = np.take(index.numpy(), listed, axis=0)
    hit = any_marked(places.numpy(), slots)
    return torch.from_numpy(listed[hit]), torch.from_numpy(slots[hit].reshape(-1))


def _clamped(lam: Tensor) -> Tensor:
    """[B, N] whether each place's evidence is one-hot (an observed category)."""
    return ((lam == 0) | (lam == 1)).all(dim=2) & (lam.sum(dim=2) == 1)
