"""What the demo measured, from the recorded bag and the held-out floor's ground truth.

No ROS: the recorded bag is read with rosbags; ground truth comes from the floor's room
annotations (the class of the room each place lies in).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from topo_spn.data.bags import BagError, read_timed_topics
from topo_spn.data.msg_types import TOPOLOGICAL_MAP, SemanticMapArrays, open_typestore, semantic_map_from_msg, topo_map_from_msg
from topo_spn.data.sequence import Sequence
from topo_spn.graph.categories import CategorySet
from topo_spn.graph.swap import swap_labels
from topo_spn.graph.topo_map import TopoMap
from topo_spn.mapping.labelling import label_points
from topo_spn.models.loading import InferenceModel

SEMANTIC_MAP = "topo_spn_msgs/msg/SemanticMap"
RECORDED_TOPICS = {"/topo_map": TOPOLOGICAL_MAP, "/semantic_map": SEMANTIC_MAP}
SWAP = ("1PO", "2PO")  # the swap only structure reveals: offices of the other size


@dataclass(frozen=True)
class DemoReport:
    places: int
    placeholders: int
    edges: int
    map_revisions: int
    answered_revisions: int
    placeholder_accuracy: float  # MPE vs ground truth over placeholders with a known class
    placeholder_marginal_accuracy: float  # the published marginals' most probable class, likewise
    placeholder_majority_accuracy: float  # the most frequent observed class, for comparison
    scored_placeholders: int
    visited_evidence_accuracy: float  # argmax of the visited places' own evidence (NaN: none had any)
    visited_accuracy: float  # MPE vs ground truth over visited places with a known class
    visited_marginal_accuracy: float  # the published marginals' most probable class, likewise
    scored_visited: int
    novelty_real: float
    novelty_swapped: float
    latency_ms_median: float  # recorder's receipt of /topo_map revision r -> of its /semantic_map
    latency_ms_max: float

    def lines(self) -> list[str]:
        return [
            f"mapped: {self.places} places ({self.placeholders} placeholders), {self.edges} edges, "
            f"{self.map_revisions} map revisions ({self.answered_revisions} answered; the rest coalesced)",
            f"completion of placeholders (vs the floor's ground truth): MPE {self.placeholder_accuracy:.3f}, "
            f"marginals {self.placeholder_marginal_accuracy:.3f} on {self.scored_placeholders} placeholders "
            f"(majority class: {self.placeholder_majority_accuracy:.3f})",
            f"visited places: their own evidence alone {self.visited_evidence_accuracy:.3f}, with the map: "
            f"MPE {self.visited_accuracy:.3f}, marginals {self.visited_marginal_accuracy:.3f} on {self.scored_visited} places",
            self._novelty_line(),
            f"inference latency (map received -> beliefs received): median {self.latency_ms_median:.1f} ms, "
            f"max {self.latency_ms_max:.1f} ms",
        ]

    def _novelty_line(self) -> str:
        if math.isnan(self.novelty_real):  # classifier evidence is soft: no place has an observed category
            return "novelty: not scored (no place has an observed category; soft evidence is not on the calibration's scale)"
        return (
            f"novelty of the real floor: {self.novelty_real:.3f}; with {SWAP[0]}<->{SWAP[1]} swapped: "
            f"{self.novelty_swapped:.3f}   (0.5 typical, 1 unlike any training floor)"
        )


def ground_truth(topo_map: TopoMap, floor: Sequence, category_set: CategorySet) -> list[str | None]:
    """Class of the room each place lies in (None where the class is not in the map's set)."""
    raws = label_points(topo_map.arrays().positions, floor.rooms)
    classes = [category_set.mapping.get(raw) for raw in raws]
    return [c if c in topo_map.categories else None for c in classes]


@dataclass(frozen=True)
class Recording:
    """The demo's recorded bag: (receipt time in ns, message) pairs of /topo_map and of
    /semantic_map, in bag order."""

    maps: list[tuple[int, Any]]
    beliefs: list[tuple[int, Any]]

    @classmethod
    def read(cls, recorded: Path) -> Recording:
        """Read the bag; a :class:`BagError` unless both topics have messages."""
        timed = read_timed_topics(recorded, open_typestore(), RECORDED_TOPICS)
        maps, beliefs = timed.get("/topo_map", []), timed.get("/semantic_map", [])
        if not maps or not beliefs:
            raise BagError(f"{recorded}: the demo recorded {len(maps)} maps and {len(beliefs)} semantic maps; expected both")
        return cls(maps, beliefs)

    def final(self) -> tuple[TopoMap, SemanticMapArrays]:
        """The final map, and the SemanticMap answering its revision, else the last one."""
        last = self.maps[-1][1]
        answer = next((m for _, m in reversed(self.beliefs) if m.map_revision == last.revision), self.beliefs[-1][1])
        return topo_map_from_msg(last), semantic_map_from_msg(answer)


def evaluate(recording: Recording, floor: Sequence, category_set: CategorySet, model: InferenceModel, partitions: int) -> DemoReport:
    """The report of one demo run from its recording."""
    maps, beliefs = recording.maps, recording.beliefs
    map_time = {msg.revision: t for t, msg in maps}
    latencies = [(t - map_time[msg.map_revision]) * 1e-6 for t, msg in beliefs if msg.map_revision in map_time]
    final_map, final_beliefs = recording.final()
    truth = ground_truth(final_map, floor, category_set)
    arrays = final_map.arrays()
    mpe = final_beliefs.most_likely_by_id()
    most_probable = final_beliefs.most_probable_by_id()
    scored = [(pid, t) for pid, t, ph in zip(arrays.ids, truth, arrays.placeholder) if ph and t is not None]
    visited = [i for i, (t, ph) in enumerate(zip(truth, arrays.placeholder)) if not ph and t is not None]
    own = [final_map.categories[int(np.argmax(arrays.evidence[i]))] if arrays.has_evidence[i] else final_map.places[int(arrays.ids[i])].category
           for i in visited]
    observed = [p.category for p in final_map.places.values() if p.category is not None] or [c for c in own if c is not None]
    majority = statistics.mode(observed) if observed else None
    return DemoReport(
        places=len(final_map),
        placeholders=int(arrays.placeholder.sum()),
        edges=final_map.num_edges,
        map_revisions=len(maps),
        answered_revisions=len({m.map_revision for _, m in beliefs}),
        placeholder_accuracy=_mean([mpe.get(int(pid)) == t for pid, t in scored]),
        placeholder_marginal_accuracy=_mean([most_probable.get(int(pid)) == t for pid, t in scored]),
        placeholder_majority_accuracy=_mean([majority == t for _, t in scored]),
        scored_placeholders=len(scored),
        visited_evidence_accuracy=_mean([o == truth[i] for o, i in zip(own, visited)]),
        visited_accuracy=_mean([mpe.get(int(arrays.ids[i])) == truth[i] for i in visited]),
        visited_marginal_accuracy=_mean([most_probable.get(int(arrays.ids[i])) == truth[i] for i in visited]),
        scored_visited=len(visited),
        novelty_real=model.infer(final_map, partitions=partitions).novelty,
        novelty_swapped=model.infer(swap_labels(final_map, *SWAP), partitions=partitions).novelty,
        latency_ms_median=statistics.median(latencies) if latencies else math.nan,
        latency_ms_max=max(latencies) if latencies else math.nan,
    )


def _mean(values: list[bool]) -> float:
    return float(np.mean(values)) if values else math.nan
