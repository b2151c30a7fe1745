"""COLD buildings and sequences found from the folder: the real buildings as they were when
hard-coded, a third building imported from a renamed copy of a real one (skipped without the
data), and folders in other layouts rejected naming the folder (always run)."""

from __future__ import annotations

import fnmatch
import re
import shutil
from pathlib import Path

import pytest

from topo_spn.cli import main
from topo_spn.data.bags import read_sequence_bag
from topo_spn.data.cold import (
    ColdFormatError,
    ColdSequenceFiles,
    cold_buildings,
    find_cold_sequences,
    groundtruth_candidates,
    iter_cold_sequences,
    load_cold_topo_map,
)

# The sequences the hard-coded building list found in ../shared/data/cold, in that order.
STOCKHOLM = [
    "floor4_cloudy_a1", "floor4_cloudy_a2", "floor4_cloudy_b", "floor4_cloudy_c",
    "floor4_night_a1", "floor4_night_a2", "floor4_night_b", "floor4_night_c",
    "floor5_cloudy_a1", "floor5_cloudy_a2", "floor5_cloudy_b", "floor5_cloudy_c",
    "floor5_night_a1", "floor5_night_a2", "floor5_night_b", "floor5_night_c",
    "floor6_base_cloudy_a1", "floor6_base_cloudy_a2", "floor6_base_cloudy_b", "floor6_base_cloudy_c",
    "floor6_base_night_a1", "floor6_base_night_a2", "floor6_base_night_b", "floor6_base_night_c",
    "floor6_base_sunny_a1", "floor6_base_sunny_a2", "floor6_cloudy_a1", "floor6_cloudy_a2",
    "floor6_cloudy_b", "floor6_cloudy_c", "floor6_night_a1", "floor6_night_a2",
    "floor6_night_b", "floor6_night_c", "floor7_cloudy_a1", "floor7_cloudy_a2",
    "floor7_cloudy_b", "floor7_cloudy_c", "floor7_night_a1", "floor7_night_a2",
    "floor7_night_b", "floor7_night_c",
]  # fmt: skip
FREIBURG = [
    "seq1_cloudy1", "seq1_cloudy2", "seq1_cloudy3", "seq1_night1", "seq1_night2", "seq1_night3",
    "seq1_sunny1", "seq1_sunny2", "seq1_sunny3", "seq1_sunny4",
    "seq2_cloudy1", "seq2_cloudy2", "seq2_cloudy3", "seq2_night1", "seq2_night2", "seq2_night3",
    "seq2_sunny1", "seq2_sunny2", "seq2_sunny3", "seq2_sunny4",
    "seq3_cloudy1", "seq3_cloudy2", "seq3_cloudy3", "seq3_sunny1", "seq3_sunny2", "seq3_sunny3",
]  # fmt: skip
NEW_BUILDING = "Ljubljana"


# ---------------------------------------------------------------------- real data
def test_real_buildings_as_hard_coded(cold_dir: Path) -> None:
    assert cold_buildings(cold_dir) == ("Stockholm", "Freiburg")
    sequences = find_cold_sequences(cold_dir)
    assert [f.name for f in sequences] == [f"Stockholm/{s}" for s in STOCKHOLM] + [f"Freiburg/{s}" for s in FREIBURG]
    assert len(STOCKHOLM) == 42 and len(FREIBURG) == 26
    # the old rule: the ground-truth folder is the first '_'-separated part of the name
    assert all(f.groundtruth_dir == cold_dir / "groundtruth" / f.building / f.sequence.split("_")[0] for f in sequences)


def copy_building(cold_dir: Path, building: str, dest: Path) -> Path:
    """A COLD folder at ``dest`` holding only ``building`` of the real data, renamed NEW_BUILDING."""
    for part in ("topomaps", "groundtruth"):
        shutil.copytree(cold_dir / part / building, dest / part / NEW_BUILDING)
    return dest


@pytest.mark.parametrize(
    ("building", "pattern"),
    [
        ("Stockholm", "floor[4-7]_cloudy_a1"),  # ground truth named after floors; one run per floor
        ("Freiburg", "seq?_cloudy1"),  # ground truth named after sequences; one run per sequence
    ],
)
def test_third_building_imports(
    cold_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture, building: str, pattern: str
) -> None:
    copy = copy_building(cold_dir, building, tmp_path / "cold")
    original = find_cold_sequences(cold_dir, building)
    found = find_cold_sequences(copy)
    assert [f.sequence for f in found] == [f.sequence for f in original]
    assert [f.groundtruth_dir.name for f in found] == [f.groundtruth_dir.name for f in original]

    out = tmp_path / "bags"
    rc = main(["import-cold", str(copy), str(out), "--sequences", pattern, "--storage", "sqlite3", "--no-progress"])
    assert rc == 0
    imported = [f for f in original if fnmatch.fnmatchcase(f.sequence, pattern)]
    assert len({f.groundtruth_dir for f in imported}) == len(imported) > 1  # each floor plan once
    assert f"wrote {len(imported)} bags" in capsys.readouterr().out
    assert sorted(p.name for p in (out / NEW_BUILDING).iterdir()) == [f.sequence for f in imported]
    for files in imported:
        bag = read_sequence_bag(out / NEW_BUILDING / files.sequence)
        expected = load_cold_topo_map(files)
        assert bag.name == f"{NEW_BUILDING}/{files.sequence}"
        assert [(p.id, p.category, p.placeholder) for p in bag.topo_map.places.values()] == [
            (p.id, p.category, p.placeholder) for p in expected.places.values()
        ]
        assert bag.topo_map.edges() == expected.edges()
        assert bag.topo_map.categories == expected.categories


# ---------------------------------------------------------------------- synthetic folders
def make_sequences(root: Path, *names: str) -> Path:
    """Sequence folders ``topomaps/<building>/<sequence>`` with (empty) nodes.dat and rooms.dat:
    discovery looks at the layout only."""
    for name in names:
        folder = root / "topomaps" / name
        folder.mkdir(parents=True)
        for file in ("nodes.dat", "rooms.dat"):
            (folder / file).touch()
    return root


def test_building_order(tmp_path: Path) -> None:
    root = make_sequences(tmp_path, "Aachen/a_1", "Freiburg/seq1_x", "Stockholm/floor4_x", "Bern/b_1")
    (root / "topomaps" / ".git").mkdir()
    (root / "topomaps" / "notes.txt").touch()
    assert cold_buildings(root) == ("Stockholm", "Freiburg", "Aachen", "Bern")
    assert [f.name for f in find_cold_sequences(root, "Bern")] == ["Bern/b_1"]


def test_groundtruth_folder_is_the_longest_existing_prefix(tmp_path: Path) -> None:
    assert groundtruth_candidates("floor6_base_cloudy_a1") == [
        "floor6_base_cloudy_a1", "floor6_base_cloudy", "floor6_base", "floor6"
    ]  # fmt: skip
    root = make_sequences(tmp_path, "B/floor6_base_x", "B/floor6_y", "B/run7", "B/floor8_z")
    for name in ("floor6", "floor6_base", "run7"):
        (root / "groundtruth" / "B" / name).mkdir(parents=True)
    folders = {f.sequence: f.groundtruth_dir.name for f in find_cold_sequences(root)}
    assert folders == {"floor6_base_x": "floor6_base", "floor6_y": "floor6", "run7": "run7", "floor8_z": "floor8"}
    with pytest.raises(ColdFormatError, match=r"floor8_z: no ground-truth folder in .*groundtruth/B: expected one "
                       r"named floor8_z or floor8 \(the floor or sequence"):  # fmt: skip
        next(iter_cold_sequences(root, pattern="floor8_z", progress=False))


@pytest.mark.parametrize(
    ("sequences", "message"),
    [
        ((), r"{root}/topomaps: no building folders \(expected topomaps/<building>/<sequence>/"),
        (("B/nodes.dat",), r"{root}/topomaps/B: no sequence folders \(expected topomaps/<building>/<sequence>/"),
        (("B/floor1/seq_a",), r"{root}/topomaps/B/floor1: not a COLD sequence folder \(no nodes.dat or rooms.dat"),
    ],
)
def test_unknown_layouts(tmp_path: Path, sequences: tuple[str, ...], message: str) -> None:
    root = tmp_path / "cold"
    (root / "topomaps").mkdir(parents=True)
    for name in sequences:
        if name.endswith(".dat"):  # a building holding the files itself, one level too high
            (root / "topomaps" / name).parent.mkdir(parents=True)
            (root / "topomaps" / name).touch()
        else:
            make_sequences(root, name)
    with pytest.raises(ColdFormatError, match=message.format(root=re.escape(str(root)))):
        find_cold_sequences(root)


def test_not_a_cold_folder(tmp_path: Path) -> None:
    with pytest.raises(ColdFormatError, match=rf"{re.escape(str(tmp_path))}: not a COLD data folder \(no topomaps/; expected"):
        find_cold_sequences(tmp_path)
    make_sequences(tmp_path, "B/s_1")
    with pytest.raises(ColdFormatError, match=r"unknown COLD building 'Paris': no folder .*topomaps/Paris; .*\['B'\]"):
        find_cold_sequences(tmp_path, "Paris")


def test_import_stops_before_writing_on_missing_groundtruth(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    root = make_sequences(tmp_path / "cold", "B/floor1_a", "B/floor2_a")
    (root / "groundtruth" / "B" / "floor1").mkdir(parents=True)
    out = tmp_path / "bags"
    assert main(["import-cold", str(root), str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert f"{root / 'topomaps' / 'B' / 'floor2_a'}: no ground-truth folder in {root / 'groundtruth' / 'B'}" in err
    assert "expected one named floor2_a or floor2" in err
    assert not out.exists()
    assert ColdSequenceFiles.from_dir(root / "topomaps" / "B" / "floor1_a").groundtruth_dir.name == "floor1"
