"""`topo-spn demo` end to end (a short tour of a small floor set): it must map, infer over
DDS in separate processes, and report numbers that make sense."""

from __future__ import annotations

import math
import re

import numpy as np
from processes import run_python

from topo_spn.data.bags import read_topics
from topo_spn.data.msg_types import open_typestore, semantic_map_from_msg
from topo_spn.demo.results import RECORDED_TOPICS
from topo_spn.models.template.model import TemplateModel


def test_demo_maps_infers_and_reports(ros_env, tmp_path):
    out = tmp_path / "demo"
    result = run_python(
        ros_env, "-m", "topo_spn.cli", "demo", "--out", str(out), "--floors", "4", "--tour-poses", "900", "--rate", "6",
        timeout=240,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    text = result.stdout
    mapped = re.search(r"mapped: (\d+) places \((\d+) placeholders\), (\d+) edges, (\d+) map revisions \((\d+) answered", text)
    assert mapped, text
    places, placeholders, edges, revisions, answered = map(int, mapped.groups())
    # mostly connected: under load the mapper skips poses, and a few places can stay apart
    assert places > 20 and placeholders > 3 and edges >= 0.8 * (places - 1)
    assert 0 < answered <= revisions
    accuracy = re.search(r"completion of placeholders .*: MPE ([0-9.]+), marginals ([0-9.]+) on (\d+) placeholders \(majority class: ([0-9.]+)\)", text)
    assert accuracy and int(accuracy.group(3)) > 0, text
    assert all(0.0 <= float(accuracy.group(g)) <= 1.0 for g in (1, 2, 4))
    visited = re.search(r"visited places: their own evidence alone ([0-9.]+), with the map: MPE ([0-9.]+), marginals ([0-9.]+) on (\d+) places", text)
    assert visited and int(visited.group(4)) > 0, text  # the classifier labelled them: no /rooms replayed
    # classifier evidence only: ranked among held-out floors with a classifier's evidence
    novelty = re.search(r"novelty of the real floor: ([0-9.]+); with 1PO<->2PO swapped: ([0-9.]+)", text)
    assert novelty and all(0.0 <= float(v) <= 1.0 for v in novelty.groups()), text
    assert re.search(r"inference latency .*: median [0-9.]+ ms", text)
    assert (out / "semantic_map.png").stat().st_size > 10_000
    assert (out / "recorded" / "metadata.yaml").is_file()
    # classifier-fed, as a robot: the published marginals are the instance SPN's prior mix (README, "Place classifier")
    config = TemplateModel.load(out / "model.tspn").config
    assert (config.beliefs, config.mixing) == ("partitions", "prior")

    _check_recorded_beliefs(out / "recorded")


def _check_recorded_beliefs(recorded) -> None:
    """Every recorded SemanticMap answers a recorded TopologicalMap: one belief per place and
    placeholder, probabilities summing to 1, observed categories kept, novelty a score (the
    model's soft calibration ranks the classifier-fed map)."""
    topics = read_topics(recorded, open_typestore(), RECORDED_TOPICS)
    maps = {m.revision: m for m in topics["/topo_map"]}
    answers = [a for a in topics["/semantic_map"] if a.map_revision in maps]
    assert answers
    for answer in answers[-5:]:
        topo_map = maps[answer.map_revision]
        beliefs = semantic_map_from_msg(answer)
        assert beliefs.place_ids.tolist() == list(topo_map.place_ids)
        assert any(topo_map.place_placeholder)
        np.testing.assert_allclose(beliefs.probabilities.sum(axis=1), 1.0, atol=1e-4)
        for i, (category, placeholder) in enumerate(zip(topo_map.place_category, topo_map.place_placeholder)):
            if category >= 0 and not placeholder:
                assert beliefs.most_likely[i] == topo_map.categories[category]
        assert math.isfinite(answer.log_likelihood) and 0.0 <= answer.novelty <= 1.0
