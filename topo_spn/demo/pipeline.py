"""Run the demo: every step a user would run by hand, in separate processes over DDS.

1. ``synth``: synthetic floors, written as bags (the last floor is held out);
2. training: a template model on the other floors, read back from their bags and mapped
   offline by the same mapper (so the model learns the maps it will be asked about);
3. ``topo_mapper`` and ``spn_inference`` started as separate processes, and
   ``topo-spn record`` of their output;
4. ``topo-spn replay`` of the held-out floor's /map and /amcl_pose: the mapper gives the
   places it maps a place classifier's likelihoods (trained on the other floors) as
   evidence, as on a robot; with ``labels="rooms"`` it replays /rooms too and labels the
   visited places from the annotations instead (the earlier stand-in, for comparison);
5. the report (:mod:`topo_spn.demo.results`) and a PNG of the final semantic map.

The child processes get their own ROS_DOMAIN_ID and localhost-only discovery, so the demo
never talks to a robot stack running beside it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from topo_spn.classifier import ClassifierConfig, PlaceClassifier, place_samples, save_place_classifier
from topo_spn.data.bags import read_sequence_bag, write_sequence_bag
from topo_spn.data.synth import write_floors
from topo_spn.demo.results import RECORDED_TOPICS, DemoReport, Recording, evaluate
from topo_spn.errors import TopoSpnError
from topo_spn.graph.categories import load_category_set
from topo_spn.mapping.classifier_evidence import held_out_classifier_evidence
from topo_spn.mapping.offline import map_sequence_offline
from topo_spn.models.loading import load_model
from topo_spn.models.template.config import TemplateConfig
from topo_spn.models.template.model import TemplateModel
from topo_spn.spn.learning import FitConfig
from topo_spn.viz.mapped_floor import draw_mapped_floor


LABEL_SOURCES = ("classifier", "rooms")


class DemoError(TopoSpnError, RuntimeError):
    """A demo step failed; the message says which and why."""


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    floors: int = 9  # the last one is held out
    seed: int = 0
    rate: float = 8.0  # replay speed
    partitions: int = 40
    domain_id: int = 0  # 0: derived from the process id
    tour_poses: int | None = None  # replay only the first poses of the tour (tests)
    labels: str = "classifier"  # where visited places' evidence comes from: "classifier" or "rooms"

    def __post_init__(self) -> None:
        if self.labels not in LABEL_SOURCES:
            raise ValueError(f"labels must be one of {LABEL_SOURCES}, got {self.labels!r}")

    def environment(self) -> dict[str, str]:
        domain = self.domain_id or 101 + os.getpid() % 100
        return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def _say(text: str) -> None:
    print(f"demo: {text}", flush=True)


def train_model(bags: list[Path], model_path: Path, classifier_fed: bool) -> float:
    """Train the demo's template model on the mapper's own maps of the floors in ``bags``
    (mapped offline, labelled from the rooms). ``classifier_fed``: the model is for maps
    whose evidence is a place classifier's, so its novelty is also calibrated for them (one
    classifier per calibration fold, see
    :func:`~topo_spn.mapping.classifier_evidence.held_out_classifier_evidence`) and its
    beliefs are the instance SPN's prior mix, which beats map BP with such evidence (README,
    "Place classifier"). Returns the seconds it took."""
    category_set = load_category_set("thesis4")
    sequences = [read_sequence_bag(bag) for bag in bags]
    maps = [category_set.apply(map_sequence_offline(sequence)) for sequence in sequences]
    soft_evidence = held_out_classifier_evidence(sequences, maps, category_set) if classifier_fed else None
    config = TemplateConfig(
        train_partitions=10,
        fit=FitConfig(method="soft_em", epochs=20, progress=False),
        beliefs="partitions" if classifier_fed else "map",
        mixing="prior",
    )
    start = time.perf_counter()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # these SPNs are small: one thread is much faster than two
    try:
        TemplateModel.train(maps, config, category_set="thesis4", progress=False, soft_evidence=soft_evidence).save(model_path)
    finally:
        torch.set_num_threads(threads)
    return time.perf_counter() - start


def train_classifier(bags: list[Path], path: Path) -> float:
    """Train the demo's place classifier on the visited places of the floors in ``bags``
    (their grids and labelled maps; thesis4 with UN kept); returns the seconds it took."""
    start = time.perf_counter()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        samples = place_samples([read_sequence_bag(bag) for bag in bags], load_category_set("thesis4"))
        save_place_classifier(path, PlaceClassifier.train(samples, ClassifierConfig(), category_set="thesis4"))
    finally:
        torch.set_num_threads(threads)
    return time.perf_counter() - start


class _Children:
    """The demo's child processes, each in its own process group; all stopped on exit."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env, self.log_dir, self.running = env, log_dir, []

    def start(self, name: str, *args: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        child = subprocess.Popen([sys.executable, *args], env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.running.append((name, child, log))
        return child

    def interrupt(self, child: subprocess.Popen, timeout: float = 10.0) -> int:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGINT)
            try:
                child.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(child.pid, signal.SIGKILL)
                child.wait()
        return child.returncode

    def close(self) -> None:
        for _, child, log in self.running:
            self.interrupt(child)
            log.close()


def _settle(children: _Children, mapper: subprocess.Popen, inference: subprocess.Popen) -> None:
    """Give the nodes a grace period to answer the last poses, and check they are alive."""
    time.sleep(3.0)
    for name, child in (("topo_mapper", mapper), ("spn_inference", inference)):
        if child.poll() is not None:
            raise DemoError(f"{name} exited early (code {child.returncode}); see its log in {children.log_dir}")


def run_demo(config: DemoConfig) -> DemoReport:
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    category_set = load_category_set("thesis4")
    _say(f"generating {config.floors} synthetic floors (seed {config.seed}) into {out / 'floors'}")
    bags = write_floors(out / "floors", config.floors, config.seed, overwrite=True, progress=False)
    train_bags, held_out_bag = bags[:-1], bags[-1]
    held_out = read_sequence_bag(held_out_bag)
    if config.tour_poses:
        held_out.poses = held_out.poses[: config.tour_poses]
        held_out_bag = write_sequence_bag(held_out, out / "held_out_tour", overwrite=True)
    model_path = out / "model.tspn"
    seconds = train_model(train_bags, model_path, classifier_fed=config.labels == "classifier")
    _say(f"mapped and trained a template model on {len(train_bags)} floors in {seconds:.1f} s -> {model_path}")

    if config.labels == "classifier":
        classifier_path = out / "classifier.tspn"
        seconds = train_classifier(train_bags, classifier_path)
        _say(f"trained a place classifier on the same floors in {seconds:.1f} s -> {classifier_path}")
        labelling, replayed = ["-p", f"classifier_model_path:={classifier_path}"], ["/map", "/amcl_pose"]
    else:
        labelling, replayed = ["-p", "label_visited_from_rooms:=true"], ["/map", "/amcl_pose", "/rooms"]

    recorded = out / "recorded"
    shutil.rmtree(recorded, ignore_errors=True)
    children = _Children(config.environment(), out)
    try:
        mapper = children.start("topo_mapper", "-m", "topo_spn.ros.mapper_node", "--ros-args", *labelling)
        inference = children.start(
            "spn_inference", "-m", "topo_spn.ros.inference_node", "--ros-args",
            "-p", f"model_path:={model_path}", "-p", f"partitions:={config.partitions}",
        )
        recorder = children.start("record", "-m", "topo_spn.cli", "record", str(recorded), "--topics", *RECORDED_TOPICS, "--discovery-timeout", "30")
        _say(f"replaying {held_out.name} ({len(held_out.poses)} poses) at {config.rate:g}x through topo_mapper and spn_inference")
        replay = children.start(
            "replay", "-m", "topo_spn.cli", "replay", str(held_out_bag), "--rate", str(config.rate),
            "--topics", *replayed, "--wait-for-subscribers", "30", "--hold", "2",
        )
        if replay.wait(timeout=600) != 0:
            raise DemoError(f"replay failed (code {replay.returncode}); see {out / 'replay.log'}")
        _settle(children, mapper, inference)
        if children.interrupt(recorder) != 0:
            raise DemoError(f"recording failed; see {out / 'record.log'}")
    finally:
        children.close()
    model = load_model(model_path, "template")
    recording = Recording.read(recorded)
    report = evaluate(recording, held_out, category_set, model, config.partitions)
    _draw(recording, held_out, out / "semantic_map.png")
    return report


def _draw(recording: Recording, floor, path: Path) -> None:
    """PNG of the last map, places coloured by their category in the MPE completion."""
    final_map, answer = recording.final()
    mpe = answer.most_likely_by_id()
    categories = [mpe.get(pid, place.category) for pid, place in final_map.places.items()]
    draw_mapped_floor(floor.grid, final_map, path, path=floor.poses[:, 1:3],
                      title=f"{floor.name}: MPE completion (rings: placeholders)", categories=categories)
