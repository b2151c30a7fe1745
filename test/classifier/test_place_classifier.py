"""Place classifier: ray casting and laser resampling against hand-made inputs, the
likelihood contract (positive, max 1, prior divided out), the model file, and learning on
synthetic floors (COLD only where present)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from topo_spn.classifier import (
    ClassifierConfig,
    ClassifierError,
    ClassifierFileError,
    PlaceClassifier,
    PlaceSamples,
    RayEnd,
    Scan,
    ScanConfig,
    ScanError,
    cast_scans,
    load_place_classifier,
    place_likelihoods,
    place_samples,
    resample_laser_scan,
    save_place_classifier,
)
from topo_spn.classifier.evaluation import expected_calibration_error, score_classifier
from topo_spn.classifier.features import FEATURE_NAMES, scan_features
from topo_spn.classifier.model import likelihoods_from_posteriors, softmax
from topo_spn.classifier.samples import labelled_places
from topo_spn.data.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from topo_spn.data.sequence import Sequence
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.spn import SPN, SPNConfig, save_spn

RES = 0.05
ROOM = 5.0  # m: the room's outer size; walls one cell thick
INNER = ROOM / 2 - RES  # distance from the room's centre to the walls' inner faces
CONFIG = ScanConfig(num_rays=72, max_range=8.0)
ANGLES = CONFIG.angles()


def room_grid(extra_cols: int = 0) -> np.ndarray:
    """A closed 5 m x 5 m room (walls one cell thick) whose lower-left corner is the grid
    origin; ``extra_cols`` free columns east of it."""
    n = round(ROOM / RES)
    data = np.full((n, n + extra_cols), FREE, dtype=np.int8)
    data[[0, -1], :n] = OCCUPIED
    data[:, [0, n - 1]] = OCCUPIED
    return data


def square_distance(angles: np.ndarray, half: float) -> np.ndarray:
    """Distance from a square's centre to its boundary (half-size ``half``) along ``angles``."""
    return half / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))


# ---------------------------------------------------------------------- ray casting
def test_closed_room_ranges_are_the_wall_distances() -> None:
    grid = OccupancyGrid(room_grid(), RES)
    scan = cast_scans(grid, np.array([[ROOM / 2, ROOM / 2], [1.5, 2.0]]), CONFIG)
    assert scan.ranges.shape == scan.ends.shape == (2, 72)
    assert np.abs(scan.ranges[0] - square_distance(ANGLES, INNER)).max() <= RES
    # Off-centre: the distance to the nearest wall along each ray, any wall.
    x, y = 1.5, 2.0
    lo, hi = RES, ROOM - RES
    with np.errstate(divide="ignore"):
        tx = np.where(np.cos(ANGLES) > 0, (hi - x) / np.cos(ANGLES), (lo - x) / np.cos(ANGLES))
        ty = np.where(np.sin(ANGLES) > 0, (hi - y) / np.sin(ANGLES), (lo - y) / np.sin(ANGLES))
    expected = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
    assert np.abs(scan.ranges[1] - expected).max() <= RES
    assert (scan.ends == RayEnd.OCCUPIED).all()


def test_rays_through_a_doorway_go_further() -> None:
    data = room_grid(extra_cols=round(9.0 / RES))
    door = slice(round(2.0 / RES), round(3.0 / RES))  # a 1 m gap in the east wall, y in [2, 3)
    data[door, round(ROOM / RES) - 1] = FREE
    scan = cast_scans(OccupancyGrid(data, RES), np.array([[ROOM / 2, ROOM / 2]]), CONFIG)
    through = np.abs(np.arctan2(np.sin(ANGLES), np.cos(ANGLES))) < math.atan(0.45 / INNER)
    assert through.sum() >= 3  # rays at 0 and +-5 degrees
    assert np.allclose(scan.ranges[0, through], CONFIG.max_range)
    assert (scan.ends[0, through] == RayEnd.MAX_RANGE).all()
    walls = np.abs(np.arctan2(np.sin(ANGLES), np.cos(ANGLES))) > math.atan(0.55 / INNER)
    assert np.abs(scan.ranges[0, walls] - square_distance(ANGLES[walls], INNER)).max() <= RES
    assert (scan.ends[0, walls] == RayEnd.OCCUPIED).all()


def test_rays_stop_at_unknown_space_and_say_so() -> None:
    data = room_grid()
    data[:, : round(1.0 / RES)] = UNKNOWN  # the room's west metre is unexplored
    data[round(2.5 / RES), round(3.5 / RES)] = UNKNOWN  # one stray unknown pixel east of the centre
    scan = cast_scans(OccupancyGrid(data, RES), np.array([[ROOM / 2, ROOM / 2]]), CONFIG)
    west, east = 36, 0  # rays at 180 and 0 degrees
    assert scan.ends[0, west] == RayEnd.UNKNOWN
    assert abs(scan.ranges[0, west] - 1.5) <= RES
    # A single unknown pixel is shorter than unknown_depth: the ray passes it to the wall.
    assert scan.ends[0, east] == RayEnd.OCCUPIED and abs(scan.ranges[0, east] - INNER) <= RES
    assert set(np.unique(scan.ends[0])) == {RayEnd.OCCUPIED, RayEnd.UNKNOWN}


def test_outside_the_grid_is_unknown_and_occupancy_uses_the_threshold() -> None:
    data = np.full((40, 40), FREE, dtype=np.int8)  # a 2 m free square, nothing around it
    data[:, 30] = 30  # "probably free": passed
    data[:, 10] = 70  # "probably occupied": stops the westward ray
    origin = (-1.0, -1.0)
    grid = OccupancyGrid(data, RES, *origin)
    scan = cast_scans(grid, np.array([[0.0, 0.0]]), CONFIG)
    assert scan.ends[0, 0] == RayEnd.UNKNOWN and abs(scan.ranges[0, 0] - 1.0) <= RES
    assert scan.ends[0, 36] == RayEnd.OCCUPIED and abs(scan.ranges[0, 36] - 0.45) <= RES
    assert scan.ends[0, 18] == RayEnd.UNKNOWN and abs(scan.ranges[0, 18] - 1.0) <= RES


def test_cast_scans_rejects_bad_positions_and_settings() -> None:
    grid = OccupancyGrid(room_grid(), RES)
    with pytest.raises(ScanError, match=r"\[N, 2\]"):
        cast_scans(grid, np.zeros(3))
    with pytest.raises(ScanError, match="finite"):
        cast_scans(grid, np.array([[np.nan, 1.0]]))
    with pytest.raises(ScanError, match="multiple of 4"):
        ScanConfig(num_rays=30)


# ---------------------------------------------------------------------- laser scans
def test_laser_scan_is_resampled_to_sector_minima() -> None:
    # A 270-degree laser at 1-degree steps from -135 degrees, everything 3 m away except:
    ranges = np.full(271, 3.0)
    ranges[135] = 1.0  # 0 degrees: ray 0's sector [-2.5, 2.5)
    ranges[135 + 12] = 9.0  # 12 degrees: beyond range_max, no return; ray 2 keeps 3 m from its others
    ranges[135 + 30 : 135 + 35] = np.inf  # 30..34 degrees: ray 6's sector [27.5, 32.5) is left with 28, 29 deg
    ranges[135 + 58 : 135 + 63] = np.nan  # ray 12's sector [57.5, 62.5): 58..62 degrees, all invalid
    ranges[135 - 90] = 0.01  # -90 degrees: below range_min, no return
    scan = resample_laser_scan(ranges, -3 * math.pi / 4, math.pi / 180, range_max=5.6, config=CONFIG,
                               range_min=0.05)
    assert scan.ranges.shape == (1, 72)
    assert scan.ranges[0, 0] == 1.0 and scan.ends[0, 0] == RayEnd.OCCUPIED
    assert scan.ranges[0, 2] == 3.0 and scan.ranges[0, 6] == 3.0 and scan.ranges[0, 54] == 3.0
    assert scan.ranges[0, 12] == CONFIG.max_range and scan.ends[0, 12] == RayEnd.MAX_RANGE
    behind = (ANGLES > math.radians(137.5)) & (ANGLES < math.radians(222.5))  # sectors the laser misses
    assert np.all(scan.ranges[0, behind] == CONFIG.max_range)
    assert np.all(scan.ends[0, behind] == RayEnd.MAX_RANGE)
    assert (scan.ends[0] == RayEnd.OCCUPIED).sum() == 72 - behind.sum() - 1


def test_laser_scan_sweeping_clockwise_gives_the_same_rays() -> None:
    angles = np.radians(np.arange(0, 360, 0.5))
    ranges = 2.0 + np.cos(angles)  # one bulge towards 0 degrees
    forward = resample_laser_scan(ranges, 0.0, math.radians(0.5), 10.0, CONFIG)
    backward = resample_laser_scan(ranges[::-1], angles[-1], -math.radians(0.5), 10.0, CONFIG)
    assert np.array_equal(forward.ranges, backward.ranges)
    assert forward.ranges[0, 0] == pytest.approx(3.0, abs=0.01) and forward.ranges[0, 36] == pytest.approx(1.0)


def test_laser_scan_rejects_bad_fields() -> None:
    with pytest.raises(ScanError, match="angle_increment"):
        resample_laser_scan(np.ones(10), 0.0, 0.0, 5.0)
    with pytest.raises(ScanError, match="range limits"):
        resample_laser_scan(np.ones(10), 0.0, 0.1, -1.0)
    with pytest.raises(ScanError, match="shape"):
        resample_laser_scan(np.ones((2, 3, 4)), 0.0, 0.1, 5.0)


# ---------------------------------------------------------------------- features
def test_features_of_a_square_room_and_a_rotation() -> None:
    grid = OccupancyGrid(room_grid(), RES)
    scan = cast_scans(grid, np.array([[ROOM / 2, ROOM / 2]]), CONFIG)
    features = dict(zip(FEATURE_NAMES, scan_features(scan)[0]))
    assert features["free_area"] == pytest.approx((2 * INNER) ** 2, rel=0.05)
    assert features["clearance"] == pytest.approx(INNER, abs=RES)
    assert features["narrowest_chord"] == pytest.approx(2 * INNER, abs=2 * RES)
    assert features["elongation"] == pytest.approx(1.0, abs=0.02)  # a square: no principal axis
    assert features["fourier_1"] < 0.05 and features["fourier_4"] > 0.2  # the four-fold symmetry
    assert features["openness"] == 0.0
    rotated = type(scan)(np.roll(scan.ranges, 7, axis=1), np.roll(scan.ends, 7, axis=1), scan.max_range)
    assert np.allclose(scan_features(rotated), scan_features(scan))


def test_a_scaled_scan_keeps_open_rays_open() -> None:
    ends = np.array([[RayEnd.OCCUPIED, RayEnd.UNKNOWN, RayEnd.OCCUPIED, RayEnd.MAX_RANGE]], dtype=np.int8)
    scan = Scan(np.array([[1.0, 2.0, 7.0, 8.0]]), ends, 8.0)
    larger, smaller = scan.scaled(1.25), scan.scaled(0.5)
    assert larger.ranges.tolist() == [[1.25, 2.5, 8.0, 8.0]]
    assert larger.ends.tolist() == [[RayEnd.OCCUPIED, RayEnd.UNKNOWN, RayEnd.MAX_RANGE, RayEnd.MAX_RANGE]]
    assert smaller.ranges.tolist() == [[0.5, 1.0, 3.5, 8.0]] and smaller.ends.tolist() == ends.tolist()
    with pytest.raises(ScanError, match="max range"):
        Scan(np.array([[9.0]]), np.zeros((1, 1), np.int8), 8.0)
    with pytest.raises(ScanError, match="finite"):
        Scan(np.array([[np.nan]]), np.zeros((1, 1), np.int8), 8.0)


# ---------------------------------------------------------------------- training and likelihoods
THESIS4 = load_category_set("thesis4")
SMALL = ClassifierConfig(kind="mlp", epochs=200, scales=(0.9, 1.0, 1.1), min_likelihood=1e-3)


@dataclass(frozen=True)
class Trained:
    classifier: PlaceClassifier
    train: PlaceSamples
    test: PlaceSamples
    floors: list[Sequence]


@pytest.fixture(scope="module")
def synthetic() -> Trained:
    """A classifier trained on six synthetic floors, and the two held-out floors' samples."""
    floors = generate_floors(8, seed=1)
    train, test = place_samples(floors[:6], THESIS4), place_samples(floors[6:], THESIS4)
    return Trained(PlaceClassifier.train(train, SMALL, category_set="thesis4"), train, test, floors)


def test_training_beats_the_majority_on_a_held_out_floor(synthetic: Trained) -> None:
    assert synthetic.classifier.categories == ("DW", "CR", "1PO", "2PO", "UN")
    test = synthetic.test
    scores = score_classifier(synthetic.classifier, test)
    majority = test.class_counts().max() / len(test)
    assert scores.accuracy.overall >= majority + 0.15
    assert scores.accuracy.per_class["CR"] > 0.8 and scores.accuracy.per_class["DW"] > 0.5


def test_training_is_deterministic(synthetic: Trained) -> None:
    small = synthetic.train.subset(synthetic.train.groups < 2)  # two floors: quicker, same code
    first, second = (PlaceClassifier.train(small, SMALL) for _ in range(2))
    assert first.temperature == second.temperature
    assert np.array_equal(first.likelihoods(synthetic.test.scans), second.likelihoods(synthetic.test.scans))


def test_likelihood_rows_are_positive_with_max_one(synthetic: Trained) -> None:
    likelihoods = synthetic.classifier.likelihoods(synthetic.test.scans)
    assert likelihoods.shape == (len(synthetic.test), 5)
    assert np.isfinite(likelihoods).all() and likelihoods.min() >= SMALL.min_likelihood
    assert np.allclose(likelihoods.max(axis=1), 1.0)


def test_likelihood_times_prior_is_the_posterior(synthetic: Trained) -> None:
    classifier, scans = synthetic.classifier, synthetic.test.scans
    counts = synthetic.train.class_counts()
    assert np.array_equal(classifier.prior, counts / counts.sum())
    posteriors, likelihoods = classifier.posteriors(scans), classifier.likelihoods(scans)
    unfloored = likelihoods.min(axis=1) > SMALL.min_likelihood
    assert unfloored.sum() > len(scans.ranges) / 4
    joint = likelihoods[unfloored] * classifier.prior
    assert np.allclose(joint / joint.sum(axis=1, keepdims=True), posteriors[unfloored], rtol=1e-9, atol=1e-12)
    assert np.allclose(posteriors.sum(axis=1), 1.0)
    assert np.allclose(softmax(classifier.logits(scans)), posteriors)


def test_a_class_missing_from_training_gets_the_floor() -> None:
    posteriors = np.array([[0.5, 0.3, 0.2, 0.0], [0.1, 0.1, 0.8, 0.0]])
    prior = np.array([0.5, 0.25, 0.25, 0.0])
    likelihoods = likelihoods_from_posteriors(posteriors, prior, min_likelihood=0.01)
    assert np.allclose(likelihoods, [[0.5 / 0.5 / 1.2, 1.0, 0.8 / 1.2, 0.01], [0.2 / 3.2, 0.4 / 3.2, 1.0, 0.01]])


def test_place_likelihoods_on_a_grid_match_the_samples(synthetic: Trained) -> None:
    floor = synthetic.floors[7]
    positions, _ = labelled_places(floor, THESIS4)
    grid = floor.grid
    classifier = synthetic.classifier
    batch = place_likelihoods(classifier, grid.data, grid.resolution, (grid.origin_x, grid.origin_y), positions)
    assert np.array_equal(batch, classifier.likelihoods(place_samples([floor], THESIS4).scans))
    with pytest.raises(ValueError, match="2-D"):
        place_likelihoods(classifier, grid.data[0], grid.resolution, (0.0, 0.0), positions)


def test_a_scan_with_other_rays_is_refused(synthetic: Trained) -> None:
    scan = resample_laser_scan(np.ones(360), 0.0, math.radians(1), 5.0, ScanConfig(num_rays=36))
    with pytest.raises(ClassifierError, match="36 rays"):
        synthetic.classifier.likelihoods(scan)
    laser = resample_laser_scan(np.ones(360), 0.0, math.radians(1), 5.0)
    assert synthetic.classifier.likelihoods(laser).shape == (1, 5)


def test_expected_calibration_error_of_known_cases() -> None:
    labels = np.array([0, 0, 1, 1])
    confident_right = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    assert expected_calibration_error(confident_right, labels) == 0.0
    # Confidence 0.9 everywhere, half right: |0.5 - 0.9| in the one bin.
    half = np.array([[0.9, 0.1], [0.1, 0.9], [0.9, 0.1], [0.1, 0.9]])
    assert expected_calibration_error(half, labels) == pytest.approx(0.4)


# ---------------------------------------------------------------------- model file
def test_file_round_trip_gives_the_same_likelihoods(synthetic: Trained, tmp_path: Path) -> None:
    classifier, scans = synthetic.classifier, synthetic.test.scans
    path = tmp_path / "places.tpc"
    save_place_classifier(path, classifier)
    assert [p.name for p in tmp_path.iterdir()] == ["places.tpc"]  # no temporary left behind
    loaded = load_place_classifier(path, categories=classifier.categories)
    assert loaded.config == classifier.config and loaded.category_set == "thesis4"
    assert np.array_equal(loaded.likelihoods(scans), classifier.likelihoods(scans))


def test_a_failed_save_leaves_no_file(synthetic: Trained, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    classifier = synthetic.classifier

    def fail(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", fail)
    with pytest.raises(OSError, match="disk full"):
        save_place_classifier(tmp_path / "places.tpc", classifier)
    assert list(tmp_path.iterdir()) == []


def test_wrong_or_corrupt_files_raise_the_file_error(synthetic: Trained, tmp_path: Path) -> None:
    classifier = synthetic.classifier
    path = tmp_path / "places.tpc"
    save_place_classifier(path, classifier)
    with pytest.raises(ClassifierFileError, match=r"categories \['DW'.*expected \['CR'"):
        load_place_classifier(path, categories=("CR", "DW", "1PO", "2PO", "UN"))
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    (tmp_path / "damaged.tpc").write_bytes(bytes(data))
    with pytest.raises(ClassifierFileError, match="checksum"):
        load_place_classifier(tmp_path / "damaged.tpc")
    (tmp_path / "short.tpc").write_bytes(path.read_bytes()[:40])
    with pytest.raises(ClassifierFileError, match="damaged.tpc|short.tpc"):
        load_place_classifier(tmp_path / "short.tpc")
    (tmp_path / "text.tpc").write_text("a text file, long enough for the preamble")
    with pytest.raises(ClassifierFileError, match="not a topo_spn model file"):
        load_place_classifier(tmp_path / "text.tpc")
    save_spn(tmp_path / "spn.tspn", SPN(SPNConfig(num_vars=2, num_states=2)))
    with pytest.raises(ClassifierFileError, match="holds 'topo_spn.spn'"):
        load_place_classifier(tmp_path / "spn.tspn")
    with pytest.raises(ClassifierFileError, match="no such classifier file"):
        load_place_classifier(tmp_path / "missing.tpc")
    assert issubclass(ClassifierFileError, ValueError)


# ---------------------------------------------------------------------- COLD (real data)
def test_cold_corridors_are_longer_than_offices(cold_dir: Path) -> None:
    from topo_spn.data.cold import find_cold_sequences, load_cold_sequence

    sequence = load_cold_sequence(find_cold_sequences(cold_dir, "Stockholm", "floor4_cloudy_a1")[0])
    samples = place_samples([sequence], THESIS4)
    assert len(samples) == 91 and samples.class_counts().tolist() == [8, 19, 12, 11 + 11, 30]
    along = scan_features(samples.scans)[:, FEATURE_NAMES.index("chord_across_narrowest")]  # a corridor's length
    corridor, office = samples.categories.index("CR"), samples.categories.index("1PO")
    assert np.median(along[samples.labels == corridor]) > 2 * np.median(along[samples.labels == office])
