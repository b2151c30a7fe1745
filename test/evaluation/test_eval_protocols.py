"""GraphSPN's noisy evidence, ball occlusion, data settings (largest component, --data):
on small hand-made maps with fixed seeds, so every check is fast and exact."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest

from topo_spn.cli import main
from topo_spn.evaluation.data import (
    DATA_SETTINGS,
    DEFAULT_DATA_SETTINGS,
    DataSettingError,
    EvalMap,
    data_settings,
    load_cold_eval_maps,
)
from topo_spn.evaluation.protocols import GRAPHSPN_LEVELS, ball_occlusion, graphspn_noisy_evidence, swapped
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.swap import swap_labels
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import labels

CLASSES = ("DW", "CR", "1PO", "2PO")


def eval_map(truth: np.ndarray, edges: list[tuple[int, int]]) -> EvalMap:
    """A map of places 0..N-1 with classes ``truth`` (-1: unlabelled) and ``edges``."""
    topo_map = TopoMap(CLASSES)
    for i, c in enumerate(truth.tolist()):
        topo_map.add_place(Place(i, float(i), 0.0, category=None if c < 0 else CLASSES[c]))
    for a, b in edges:
        topo_map.add_edge(a, b)
    return EvalMap("hand-made", "Stockholm", "floor4", topo_map, truth, np.arange(truth.size))


def grid_edges(side: int, offset: int = 0) -> list[tuple[int, int]]:
    """Edges of a side x side 4-neighbour grid of places offset..offset+side²-1."""
    index = lambda r, c: offset + r * side + c  # noqa: E731
    return [(index(r, c), index(r, c + 1)) for r in range(side) for c in range(side - 1)] + [
        (index(r, c), index(r + 1, c)) for r in range(side - 1) for c in range(side)
    ]


def hops_from(topo_map: TopoMap, seed: int) -> dict[int, int]:
    """Graph distance from ``seed`` to every place of its component (plain BFS)."""
    dist, queue = {seed: 0}, deque([seed])
    while queue:
        place = queue.popleft()
        for nbr in topo_map.neighbors(place):
            if nbr not in dist:
                dist[nbr] = dist[place] + 1
                queue.append(nbr)
    return dist


# ---------------------------------------------------------------------- GraphSPN noise
@pytest.fixture(scope="module")
def chain() -> EvalMap:
    """4000 places in a chain, random classes, every 50th place unlabelled."""
    truth = np.random.default_rng(1).integers(0, len(CLASSES), 4000)
    truth[::50] = -1
    return eval_map(truth, [(i, i + 1) for i in range(truth.size - 1)])


@pytest.mark.parametrize("level", GRAPHSPN_LEVELS, ids=lambda level: level.name)
def test_graphspn_noisy_evidence(chain: EvalMap, level) -> None:
    batch = graphspn_noisy_evidence(chain, np.random.default_rng(0), level, repeats=2)
    labelled = chain.truth >= 0
    truth = np.broadcast_to(chain.truth, batch.scored.shape)
    assert batch.lam.shape == (2, chain.truth.size, len(CLASSES))
    np.testing.assert_array_equal(batch.scored, np.broadcast_to(labelled, batch.scored.shape))
    assert not batch.corrupted[:, ~labelled].any()
    assert np.all(batch.lam[:, ~labelled] == 1.0)  # unlabelled places stay unknown
    lam = batch.lam[:, labelled]
    np.testing.assert_allclose(lam.sum(axis=-1), 1.0)
    corrupted, truth = batch.corrupted[:, labelled], truth[:, labelled]
    assert abs(corrupted.mean() - 0.2) < 0.015

    def ratio_range(rows: np.ndarray, favoured: np.ndarray) -> tuple[float, float]:
        """Smallest and largest ratio of the favoured class's likelihood to another's."""
        top = np.take_along_axis(rows, favoured[:, None], axis=1)
        others = rows[np.arange(rows.shape[1])[None] != favoured[:, None]].reshape(len(rows), -1)
        return float((top / others).min()), float((top / others).max())

    (hi, lo) = level.correct
    low, high = ratio_range(lam[~corrupted], truth[~corrupted])
    assert hi[0] / lo[1] <= low and high <= hi[1] / lo[0]  # the ranges of the level, after normalising
    predicted = lam.argmax(axis=-1)
    assert np.all(predicted[~corrupted] == truth[~corrupted])
    if level.corrupted is None:
        np.testing.assert_allclose(lam[corrupted], 1 / len(CLASSES))
        return
    np.testing.assert_array_equal(predicted != truth, corrupted)  # the mask is exactly the misled places
    (hi, lo) = level.corrupted
    low, high = ratio_range(lam[corrupted], predicted[corrupted])
    assert hi[0] / lo[1] <= low and high <= hi[1] / lo[0]
    shifts = np.bincount((predicted[corrupted] - truth[corrupted]) % len(CLASSES), minlength=len(CLASSES))
    assert shifts[0] == 0 and np.all(np.abs(shifts[1:] / shifts.sum() - 1 / 3) < 0.05)  # a uniform wrong class


def test_graphspn_levels() -> None:
    """Six levels named 1-6; only level 1 leaves corrupted places uniform."""
    assert [level.name for level in GRAPHSPN_LEVELS] == ["1", "2", "3", "4", "5", "6"]
    assert [level.corrupted is None for level in GRAPHSPN_LEVELS] == [True] + [False] * 5


# ---------------------------------------------------------------------- ball
def test_ball_is_a_breadth_first_ball_of_a_fifth_of_the_map() -> None:
    """A 10x10 grid and a 3-place path: 103 places, balls of round(20.6) = 21 places, or the
    whole path where the seed lies on it."""
    truth = np.random.default_rng(2).integers(0, len(CLASSES), 103)
    m = eval_map(truth, grid_edges(10) + [(100, 101), (101, 102)])
    batch = ball_occlusion(m, np.random.default_rng(0), fraction=0.2, repeats=60)
    sizes = batch.scored.sum(axis=1)
    assert set(sizes.tolist()) == {21, 3}
    for scored, lam in zip(batch.scored, batch.lam):
        hidden = set(np.flatnonzero(scored).tolist())
        assert np.all(lam[scored] == 1.0) and np.all(lam[~scored].argmax(axis=1) == truth[~scored])
        assert np.all(lam[~scored].sum(axis=1) == 1.0)  # the rest clamped, not hidden
        # some hidden place is a seed whose nearer places are all hidden, farther ones none
        balls = []
        for seed in hidden:
            dist = hops_from(m.topo_map, seed)
            radius = max(dist.get(p, np.inf) for p in hidden)
            if all(dist.get(p, np.inf) <= radius for p in hidden) and all(
                p in hidden for p, d in dist.items() if d < radius
            ):
                balls.append(seed)
        assert balls, sorted(hidden)
        assert hops_from(m.topo_map, balls[0]).keys() >= hidden  # connected
        if len(hidden) == 3:
            assert hidden == {100, 101, 102}
    grid_balls = {frozenset(np.flatnonzero(s).tolist()) for s in batch.scored if s.sum() == 21}
    assert len(grid_balls) > 10  # seeds (and partial last layers) differ from query to query


def test_ball_seeds_only_labelled_places_and_scores_only_them() -> None:
    truth = np.full(30, -1)
    truth[7] = 2
    m = eval_map(truth, [(i, i + 1) for i in range(29)])
    batch = ball_occlusion(m, np.random.default_rng(0), fraction=0.2, repeats=5)
    assert np.all(batch.scored == (np.arange(30) == 7)[None])
    assert np.all(batch.lam == 1.0)  # nothing labelled but the hidden seed
    with pytest.raises(ValueError, match="no labelled place"):
        ball_occlusion(eval_map(np.full(3, -1), [(0, 1)]), np.random.default_rng(0))


# ---------------------------------------------------------------------- data settings
def _node_line(node_id: int, label: str, neighbours: list[int]) -> str:
    """One nodes.dat line: place at (node_id, 0.5), unit edges to ``neighbours``."""
    views = [f"{n} 1.0 {v}" for v, n in enumerate(neighbours)] + [f"-1 -1.0 {v}" for v in range(len(neighbours), 8)]
    pose = f"{float(node_id)} 0.5"
    return f"{node_id} 0 {pose} {pose} {pose} {label} {100.0 + node_id} " + " ".join(views)


@pytest.fixture
def split_by_unknown(tmp_path: Path) -> Path:
    """A COLD folder with one map 2PO(5) - CR(0) - DW(1) - UN(2) - 1PO(3) - 1PO(4), CR(0) - DW(6):
    dropping the UN place leaves components {0, 1, 5, 6} and {3, 4}."""
    seq = tmp_path / "topomaps" / "Stockholm" / "floor4_sunny_a"
    seq.mkdir(parents=True)
    nodes = {0: ("CR", [1, 5, 6]), 1: ("DW", [0, 2]), 2: ("UN", [1, 3]), 3: ("1PO", [2, 4]), 4: ("1PO", [3]),
             5: ("2PO", [0]), 6: ("DW", [0])}  # fmt: skip
    (seq / "nodes.dat").write_text("".join(_node_line(i, label, nbrs) + "\n" for i, (label, nbrs) in nodes.items()))
    rooms = {0: "4-CR-1", 1: "4-DW-1", 2: "4-UN-1", 3: "4-1PO-1", 4: "4-1PO-1", 5: "4-2PO-1", 6: "4-DW-2"}
    (seq / "rooms.dat").write_text("".join(f"{i} {room}\n" for i, room in rooms.items()))
    return tmp_path


def test_largest_component_loading(split_by_unknown: Path) -> None:
    cold10 = load_category_set("cold10")
    (m,) = load_cold_eval_maps(split_by_unknown, cold10, drop_unknown=True, largest_component=True)
    assert m.topo_map.arrays().ids.tolist() == [0, 1, 5, 6]
    assert sorted((a, b) for a, b, _ in m.topo_map.edges()) == [(0, 1), (0, 5), (0, 6)]
    assert [m.categories[c] for c in m.truth] == ["CR", "DW", "2PO", "DW"]
    assert sorted(m.rooms.tolist()) == [0, 1, 2, 3]  # the four kept rooms, renumbered
    (whole,) = load_cold_eval_maps(split_by_unknown, cold10, drop_unknown=True)
    assert len(whole.topo_map) == 6 and len(whole.topo_map.connected_components()) == 2
    (with_unknown,) = DATA_SETTINGS["cold10+UN"].load(split_by_unknown)
    assert len(with_unknown.topo_map) == 7 and with_unknown.categories == cold10.categories(drop_unknown=False)
    assert DATA_SETTINGS["cold10"].load(split_by_unknown)[0].topo_map.arrays().ids.tolist() == [0, 1, 5, 6]


def test_data_settings() -> None:
    assert set(DATA_SETTINGS) == {"thesis4", "thesis4+UN", "cold10", "cold10+UN"}
    assert [s.name for s in data_settings(DEFAULT_DATA_SETTINGS)] == ["thesis4+UN", "cold10"]
    with pytest.raises(DataSettingError, match=r"\['thesis5', 'cold'\].*thesis4\+UN"):
        data_settings(["thesis4", "thesis5", "cold"])
    with pytest.raises(DataSettingError, match="no data setting"):
        data_settings([])


def test_eval_command_rejects_unknown_data_settings(tmp_path: Path, capsys) -> None:
    assert main(["eval", "--cold", str(tmp_path), "--data", "thesis4,cold11"]) == 1
    err = capsys.readouterr().err
    assert "unknown data setting(s) ['cold11']" in err and "cold10+UN" in err
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert all(name in help_text for name in DATA_SETTINGS) and ",".join(DEFAULT_DATA_SETTINGS) in help_text


def test_neighbour_set_oracle_takes_the_majority_class_of_each_neighbour_set() -> None:
    """A chain CR-CR-DW-CR-CR-DW-1PO: the doorway between two corridor places shares its
    neighbour set {CR} with a corridor place and loses the tie; the one next to the office
    has a set of its own."""
    from topo_spn.evaluation.ceiling import neighbour_set_oracle
    from topo_spn.evaluation.data import EvalMap
    from topo_spn.graph.topo_map import Place, TopoMap

    categories = ("DW", "CR", "1PO")
    classes = ["CR", "CR", "DW", "CR", "CR", "DW", "1PO"]  # chain: 0-1-2-3-4-5-6
    topo_map = TopoMap(categories)
    for i, name in enumerate(classes):
        topo_map.add_place(Place(i, float(i), 0.0, category=name))
    for i in range(len(classes) - 1):
        topo_map.add_edge(i, i + 1, 1.0)
    truth = np.array([categories.index(c) for c in classes])
    m = EvalMap("chain", "B", "1", topo_map, truth, np.arange(len(classes)))
    accuracy = neighbour_set_oracle([m])
    # keys: 0 {CR}, 1 {CR, DW}, 2 {CR}, 3 {CR, DW}, 4 {CR, DW}, 5 {CR, 1PO}, 6 {DW}
    # {CR}: CR, DW -> a tie, the first seen (CR) wins; {CR, DW}: CR x3 -> CR
    assert accuracy.per_class["CR"] == 1.0 and accuracy.per_class["1PO"] == 1.0
    assert accuracy.per_class["DW"] == 0.5  # place 5 ({CR, 1PO}) is right, place 2 ({CR}) is not


def test_a_swap_is_the_same_on_indices_and_on_a_map() -> None:
    m = eval_map(np.array([0, 1, 1, 2, -1, 3]), [(0, 1), (1, 2)])
    novel = swap_labels(m.topo_map, "CR", "1PO")
    assert labels(novel, CLASSES).tolist() == swapped(m.truth, 1, 2).tolist() == [0, 2, 2, 1, -1, 3]
    assert [p.category for p in m.topo_map.places.values()][1] == "CR"  # the map itself is unchanged
