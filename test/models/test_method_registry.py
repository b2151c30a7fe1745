"""A method registered at run time is found like the built-in ones: the train command
trains and writes it, ``load_model`` reads its file, the evaluation wraps it; and once
unregistered it is unknown again."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from fixtures.example_map import example_map

from topo_spn.cli import main
from topo_spn.data.synth import write_floors
from topo_spn.evaluation.methods import BaselineMethod, registered_methods
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.baselines import Majority
from topo_spn.models.errors import ModelError
from topo_spn.models.loading import Beliefs, ModelLoadError, load_model
from topo_spn.models.registry import MethodEntry, TrainInputs, method_names, register, unregister
from topo_spn.models.template.config import DataSettings

NAME = "majority_test"


@dataclass(frozen=True)
class MajorityModel:
    """The majority baseline as an inference model with a JSON file: every place gets the class prior."""

    majority: Majority
    method: ClassVar[str] = NAME

    @property
    def categories(self) -> tuple[str, ...]:
        return self.majority.categories

    def save(self, path: Path) -> None:
        path.write_text(json.dumps({"categories": list(self.categories), "prior": self.majority.prior.tolist()}))

    @classmethod
    def load(cls, path: Path) -> MajorityModel:
        data = json.loads(path.read_text())  # a JSONDecodeError is a ValueError
        if not isinstance(data, dict) or {"categories", "prior"} - set(data):
            raise ValueError("no majority model")
        return cls(Majority(tuple(data["categories"]), np.asarray(data["prior"])))

    def infer(self, topo_map: TopoMap, partitions: int | None = None, seed: int | None = 0) -> Beliefs:
        ids = topo_map.arrays().ids
        marginals = np.tile(self.majority.prior, (len(ids), 1))
        mpe = [self.categories[int(np.argmax(self.majority.prior))]] * len(ids)
        nan = np.full(len(ids), math.nan)
        return Beliefs(ids, self.categories, marginals, mpe, nan, math.nan, math.nan)


@dataclass(frozen=True)
class MajoritySettings:
    data: DataSettings = DataSettings()
    model: None = None


def _train(inputs: TrainInputs, config: None) -> MajorityModel:
    return MajorityModel(Majority.fit(inputs.maps, tuple(inputs.maps[0].categories)))


ENTRY = MethodEntry(
    name=NAME,
    load=MajorityModel.load,
    read_settings=lambda path: MajoritySettings(),
    default_settings_path=lambda: Path("majority.yaml"),  # never read: read_settings ignores it
    train=_train,
    describe=lambda model: [f"  prior {np.round(model.majority.prior, 3).tolist()}"],
    evaluation=lambda model: [BaselineMethod(model.majority)],
)


@pytest.fixture
def registered():
    register(ENTRY)
    yield ENTRY
    unregister(NAME)


def test_a_registered_method_trains_loads_and_evaluates(registered, tmp_path, capsys) -> None:
    assert method_names()[-1] == NAME
    with pytest.raises(ModelError, match="already registered"):
        register(ENTRY)
    bags = write_floors(tmp_path / "floors", 2, seed=3, progress=False)
    out = tmp_path / "majority.json"
    assert main(["train", str(bags[0].parent), "--method", NAME, "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith(f"train: {NAME} model on 2 maps") and printed[1].startswith("  prior [")
    model = load_model(out, NAME)
    assert model.method == NAME and model.categories == load_category_set("thesis4").categories()
    beliefs = model.infer(example_map())
    assert beliefs.marginals.shape == (7, 4) and len(set(beliefs.mpe)) == 1
    with pytest.raises(ModelLoadError, match=f"not a usable {NAME} model"):
        load_model(tmp_path / "floors" / bags[0].name / "metadata.yaml", NAME)

    maps = [example_map()]
    (method,) = registered_methods(NAME, TrainInputs(maps, load_category_set("thesis4"), progress=False), None)
    lam = np.ones((2, len(maps[0]), 4))
    assert method.name == "majority" and method.predict(maps[0], lam).shape == (2, len(maps[0]))


def test_an_unregistered_method_is_unknown_again(registered) -> None:
    unregister(NAME)
    try:
        assert NAME not in method_names()
        with pytest.raises(ModelLoadError, match="unknown method"):
            load_model(Path("x.json"), NAME)
    finally:
        register(ENTRY)  # the fixture unregisters it
