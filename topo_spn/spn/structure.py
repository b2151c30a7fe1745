"""Random-decomposition region graphs (thesis 3.1.4, RAT-SPN / LibSPN's dense generator).

A region is a set of variables (its scope).  A *sum region* holds several sum nodes; each of
them mixes the products of every *partition* of the scope, a partition being a random split of
the scope into ``num_subsets`` near-equal parts, each part a child region.  A region is split
again recursively until it is a single variable (a *leaf region*: that variable's input
mixtures) or until ``depth`` split levels are used up (a *factorised region*: RAT-SPN's
fully factorised leaf region, product of its variables' input mixtures of the same index).

The graph is plain Python (tuples) so that it is easy to read and to check in tests; it is
compiled into dense index tensors in :mod:`topo_spn.spn.layout`.  Random choices use
``random.Random(seed).random()`` only, whose sequence Python guarantees across versions, so a
structure is reproducible from its config alone (the saved-file format relies on this and
still verifies it with a digest).
"""

from __future__ import annotations

import math
import random
from collections import Counter
from dataclasses import dataclass

MAX_SUM_REGIONS = 100_000
"""Guard: the graph grows like (num_decompositions * num_subsets) ** depth; past this many
sum regions generation stops with an error instead of exhausting memory."""


MIN_MIXTURES = 5
"""The fewest sums and input mixtures of an :class:`SPNShape` that leaves them to the number
of states: ``max(MIN_MIXTURES, states)``."""


@dataclass(frozen=True, kw_only=True)
class SPNShape:
    """How an SPN is built over its variables, whatever their number: what a model's settings
    choose (a template SPN's ``spn`` section, the place grid's ``structure``). :class:`SPNConfig`
    adds what the data and the model fix: the variables, their states and the seed.

    Attributes:
        depth: maximum number of split levels below the root; ``None`` splits until every
            region is a single variable (the thesis' recursion).  Regions left with several
            variables at this depth are factorised.
        num_decompositions: random partitions per sum region (fewer when the scope has fewer
            distinct partitions, e.g. one for two variables split in two).
        num_subsets: parts per partition (split arity); a scope smaller than this is split
            into singletons.
        num_sums: sum nodes per (non-root) sum region; the root region has one.
        num_input_mixtures: categorical distributions (sums over the state indicators) per
            variable.

    ``num_sums`` and ``num_input_mixtures`` may be None in a model's settings: they then
    follow the number of states, ``max(5, states)`` (:meth:`for_categories`). Why: an input
    mixture starts peaked on one state (``topo_spn.spn.layers``), so with fewer mixtures than
    states some states share one and the SPN cannot tell them apart.
    """

    depth: int | None = None
    num_decompositions: int = 3
    num_subsets: int = 2
    num_sums: int | None = 5
    num_input_mixtures: int | None = 5

    def for_categories(self, num_categories: int) -> dict[str, int | None]:
        """The shape fields for variables of ``num_categories`` states, the rule filling what is None."""
        default = max(MIN_MIXTURES, num_categories)
        return {
            "depth": self.depth,
            "num_decompositions": self.num_decompositions,
            "num_subsets": self.num_subsets,
            "num_sums": default if self.num_sums is None else self.num_sums,
            "num_input_mixtures": default if self.num_input_mixtures is None else self.num_input_mixtures,
        }

    def config(self, num_vars: int, num_states: int, seed: int = 0) -> SPNConfig:
        """The SPN of this shape over ``num_vars`` variables of ``num_states`` states."""
        return SPNConfig(num_vars, num_states, seed, **self.for_categories(num_states))


@dataclass(frozen=True)
class SPNConfig(SPNShape):
    """Everything that defines an SPN: its :class:`SPNShape` over ``num_vars`` categorical
    variables of ``num_states`` states each; with ``seed`` it fixes structure and initial
    weights. Every shape field must be set here (no None but ``depth``'s)."""

    num_vars: int
    num_states: int
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("num_vars", "num_states", "num_decompositions", "num_sums", "num_input_mixtures"):
            _check_int(name, getattr(self, name), 1)
        _check_int("num_subsets", self.num_subsets, 2)
        if self.depth is not None:
            _check_int("depth", self.depth, 0)
        _check_int("seed", self.seed, None)


def _check_int(name: str, value: object, lowest: int | None) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or (lowest is not None and value < lowest):
        bound = "" if lowest is None else f" >= {lowest}"
        raise ValueError(f"SPNConfig.{name} must be an int{bound}, got {value!r}")


Scope = tuple[int, ...]
Partition = tuple[int, ...]
"""Child region ids of one partition (a product layer), in canonical (sorted-scope) order."""


@dataclass(frozen=True)
class RegionGraph:
    """The region graph: region ``r`` has scope ``scopes[r]`` and partitions ``partitions[r]``.

    Terminal regions (no partitions) are leaf regions (one variable; region id == variable)
    and factorised regions.  Every partition's child scopes are disjoint and cover the
    region's scope, so the SPN is complete and decomposable, hence valid.
    """

    num_vars: int
    scopes: tuple[Scope, ...]
    partitions: tuple[tuple[Partition, ...], ...]
    root: int

    def is_sum(self, region: int) -> bool:
        return bool(self.partitions[region])

    def is_leaf(self, region: int) -> bool:
        return not self.partitions[region] and len(self.scopes[region]) == 1


def _shuffled(items: Scope, rng: random.Random) -> list[int]:
    """Fisher-Yates on ``rng.random()`` alone (``random.shuffle`` is not version-stable)."""
    out = list(items)
    for i in range(len(out) - 1, 0, -1):
        j = min(int(rng.random() * (i + 1)), i)
        out[i], out[j] = out[j], out[i]
    return out


def _part_sizes(n: int, k: int) -> list[int]:
    """Split ``n`` into ``min(k, n)`` sizes as equal as possible (larger parts first)."""
    k = min(k, n)
    base, extra = divmod(n, k)
    return [base + 1] * extra + [base] * (k - extra)


def _count_partitions(n: int, k: int) -> int:
    """Number of distinct unordered splits of ``n`` labelled items into ``_part_sizes(n, k)``."""
    sizes = _part_sizes(n, k)
    count = math.factorial(n)
    for size in sizes:
        count //= math.factorial(size)
    for multiplicity in Counter(sizes).values():
        count //= math.factorial(multiplicity)
    return count


def _random_split(scope: Scope, k: int, rng: random.Random) -> tuple[Scope, ...]:
    order = _shuffled(scope, rng)
    parts: list[Scope] = []
    start = 0
    for size in _part_sizes(len(scope), k):
        parts.append(tuple(sorted(order[start : start + size])))
        start += size
    return tuple(sorted(parts))


class _Builder:
    """Recursive generator; terminal regions with equal scopes are shared (they hold no weights)."""

    def __init__(self, config: SPNConfig) -> None:
        self.config = config
        self.rng = random.Random(config.seed)
        self.scopes: list[Scope] = [(v,) for v in range(config.num_vars)]
        self.partitions: list[tuple[Partition, ...]] = [() for _ in range(config.num_vars)]
        self.terminals: dict[Scope, int] = {(v,): v for v in range(config.num_vars)}
        self.num_sum_regions = 0

    def terminal(self, scope: Scope) -> int:
        if scope not in self.terminals:
            self.terminals[scope] = self._add(scope, ())
        return self.terminals[scope]

    def region(self, scope: Scope, level: int) -> int:
        depth = self.config.depth
        if len(scope) == 1 or (depth is not None and level >= depth):
            return self.terminal(scope)
        return self.sum_region(scope, level)

    def sum_region(self, scope: Scope, level: int) -> int:
        self.num_sum_regions += 1
        if self.num_sum_regions > MAX_SUM_REGIONS:
            raise ValueError(
                f"SPN structure exceeds {MAX_SUM_REGIONS} sum regions; lower depth, "
                "num_decompositions or num_subsets"
            )
        wanted = min(self.config.num_decompositions, _count_partitions(len(scope), self.config.num_subsets))
        splits: list[tuple[Scope, ...]] = []
        while len(splits) < wanted:
            split = _random_split(scope, self.config.num_subsets, self.rng)
            if split not in splits:
                splits.append(split)
        partitions = tuple(tuple(self.region(part, level + 1) for part in split) for split in splits)
        return self._add(scope, partitions)

    def root(self) -> int:
        """The root sum region; for one variable or ``depth == 0`` it mixes one terminal region."""
        scope = tuple(range(self.config.num_vars))
        if self.config.num_vars > 1 and self.config.depth != 0:
            return self.sum_region(scope, 0)
        self.num_sum_regions += 1
        return self._add(scope, ((self.terminal(scope),),))

    def _add(self, scope: Scope, partitions: tuple[Partition, ...]) -> int:
        self.scopes.append(scope)
        self.partitions.append(partitions)
        return len(self.scopes) - 1


def generate_region_graph(config: SPNConfig) -> RegionGraph:
    """The random-decomposition region graph of ``config`` (deterministic in ``config``).

    The root is always a sum region with one sum node, so ``S`` is a single mixture.
    """
    builder = _Builder(config)
    root = builder.root()
    return RegionGraph(config.num_vars, tuple(builder.scopes), tuple(builder.partitions), root)
