"""The COLD topological maps and floor plans (``../shared/data/cold``, format in its README).

Layout: ``topomaps/<building>/<sequence>/{nodes,rooms}.dat`` and
``groundtruth/<building>/<floor or sequence>/{map.yaml,map.png,labels.json}``. Buildings and
sequences are the folders found there, so a building added in this layout needs no code. A
sequence's ground-truth folder is the longest ``_``-prefix of its name that is a folder:
Stockholm names them after floors (``floor6_base_cloudy_a1`` -> ``floor6``), Freiburg after
the sequence a run belongs to (``seq2_night1`` -> ``seq2``), and a folder named after the
whole sequence would be found too.

Choices, checked against the data:

* Place categories come from nodes.dat column 8. rooms.dat gives each place a room id
  ``<floor>-<CATEGORY>-<n>`` whose middle part agrees with column 8 on every place of every
  sequence; the loader checks that, so a disagreement is a :class:`ColdFormatError`.
  Placeholders carry labels too (the room they lie in) and keep them.
* Edges are the union over both ends of the eight view groups: the README says each edge
  appears from both ends, but ~0.5 % of them are listed from one end only (476 in the
  Stockholm maps, 222 in Freiburg). Where both ends list an edge, the lengths are equal.
* The pose stream visits the non-placeholder places in order of their scan timestamps
  (column 9), facing the next place; equal timestamps are spread 1 ms apart so that the
  stream's time strictly increases.
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from topo_spn.data.errors import DataError
from topo_spn.data.grid import OccupancyGrid, load_map_server_yaml
from topo_spn.data.sequence import Room, Sequence
from topo_spn.graph.categories import RAW_LABELS
from topo_spn.graph.topo_map import Place, TopoMap

# The buildings of the published dataset, in its order: discovery lists them first, in this
# order, so that every list of sequences over both stays as it always was.
BUILDINGS: tuple[str, ...] = ("Stockholm", "Freiburg")
LAYOUT = "topomaps/<building>/<sequence>/{nodes,rooms}.dat"  # what error messages say was expected
SEQUENCE_FILES = ("nodes.dat", "rooms.dat")
VIEWS = 8  # neighbour groups per nodes.dat line, one per 45-degree sector
NODES_COLUMNS = 10 + 3 * VIEWS
SAME_TIME_STEP = 1e-3  # s between poses whose scans have equal timestamps
_RAW_LABEL_SET = frozenset(RAW_LABELS)


class ColdFormatError(DataError, ValueError):
    """A COLD file is missing or malformed; the message names the file (and line)."""


@dataclass(frozen=True)
class ColdNode:
    """One nodes.dat line. ``neighbours``: (neighbour id, edge length m) of the views that have one."""

    id: int
    placeholder: bool
    x: float
    y: float
    label: str
    timestamp: float
    neighbours: tuple[tuple[int, float], ...]
    line: int


@dataclass(frozen=True)
class ColdSequenceFiles:
    """Where the files of one COLD sequence are."""

    building: str
    sequence: str
    topomap_dir: Path
    groundtruth_dir: Path

    @classmethod
    def from_dir(cls, seq_dir: Path | str) -> ColdSequenceFiles:
        """Files of ``<root>/topomaps/<building>/<sequence>``.

        The ground-truth folder is the most specific of :func:`groundtruth_candidates` that
        exists; where none does, the shortest, so that loading the floor plan reports it
        missing (:func:`check_groundtruth`) while the topological map still loads.
        """
        seq_dir = Path(seq_dir)
        building, root = seq_dir.parent.name, seq_dir.parent.parent.parent
        folder = root / "groundtruth" / building
        names = groundtruth_candidates(seq_dir.name)
        groundtruth = next((folder / n for n in names if (folder / n).is_dir()), folder / names[-1])
        return cls(building, seq_dir.name, seq_dir, groundtruth)

    @property
    def name(self) -> str:
        """Sequence name, also the bag's path below an import's output folder."""
        return f"{self.building}/{self.sequence}"

    @property
    def nodes(self) -> Path:
        return self.topomap_dir / "nodes.dat"

    @property
    def rooms(self) -> Path:
        return self.topomap_dir / "rooms.dat"

    @property
    def map_yaml(self) -> Path:
        return self.groundtruth_dir / "map.yaml"

    @property
    def labels(self) -> Path:
        return self.groundtruth_dir / "labels.json"


def groundtruth_candidates(sequence: str) -> list[str]:
    """Names the ground-truth folder of ``sequence`` may have, most specific first: the whole
    name, then each shorter ``_``-prefix (``seq2_night1`` -> ``seq2_night1``, ``seq2``). A floor
    and the sequence a run belongs to are both such prefixes in the COLD naming."""
    parts = sequence.split("_")
    return ["_".join(parts[:n]) for n in range(len(parts), 0, -1)]


def check_groundtruth(files: ColdSequenceFiles) -> None:
    """The ground-truth folder of a sequence must exist: its floor plan is part of the sequence."""
    if not files.groundtruth_dir.is_dir():
        names = " or ".join(groundtruth_candidates(files.sequence))
        raise ColdFormatError(
            f"{files.topomap_dir}: no ground-truth folder in {files.groundtruth_dir.parent}: expected one "
            f"named {names} (the floor or sequence of the run: its name or a '_'-prefix of it)"
        )


def cold_buildings(root: Path | str) -> tuple[str, ...]:
    """The buildings under ``root``: the folders in its ``topomaps/``, Stockholm and Freiburg
    first (see :data:`BUILDINGS`), any other by name."""
    root = Path(root)
    if not (root / "topomaps").is_dir():
        raise ColdFormatError(f"{root}: not a COLD data folder (no topomaps/; expected {LAYOUT})")
    buildings = [d.name for d in _subfolders(root / "topomaps")]
    if not buildings:
        raise ColdFormatError(f"{root / 'topomaps'}: no building folders (expected {LAYOUT})")
    known = {name: i for i, name in enumerate(BUILDINGS)}
    return tuple(sorted(buildings, key=lambda b: (known.get(b, len(known)), b)))


def find_cold_sequences(
    root: Path | str, building: str | None = None, pattern: str = "*"
) -> list[ColdSequenceFiles]:
    """Sequences under ``root`` (the folder holding ``topomaps/``), by building then name.

    ``building`` restricts to one building; ``pattern`` is a shell pattern on sequence names.
    Only ``topomaps/`` is needed: the floor plans are checked when they are loaded.
    """
    root = Path(root)
    buildings = cold_buildings(root)
    if building is not None and building not in buildings:
        raise ColdFormatError(
            f"unknown COLD building {building!r}: no folder {root / 'topomaps' / building}; "
            f"the buildings are {list(buildings)}"
        )
    return [
        ColdSequenceFiles.from_dir(d)
        for b in (buildings if building is None else (building,))
        for d in _sequence_folders(root / "topomaps" / b, pattern)
    ]


def _sequence_folders(building_dir: Path, pattern: str) -> list[Path]:
    """The sequence folders of a building whose names match ``pattern``, each checked to hold
    nodes.dat and rooms.dat, so that a building laid out otherwise (a folder level more or
    less) fails here, naming the folder, rather than as a missing file later."""
    folders = _subfolders(building_dir)
    if not folders:
        raise ColdFormatError(f"{building_dir}: no sequence folders (expected {LAYOUT})")
    matching = [d for d in folders if fnmatch.fnmatchcase(d.name, pattern)]
    for folder in matching:
        if missing := [name for name in SEQUENCE_FILES if not (folder / name).is_file()]:
            raise ColdFormatError(
                f"{folder}: not a COLD sequence folder (no {' or '.join(missing)}; expected {LAYOUT})"
            )
    return matching


def _subfolders(folder: Path) -> list[Path]:
    """The folders in ``folder`` by name, hidden ones (``.git``, ``.cache``) left out."""
    return sorted(d for d in folder.iterdir() if d.is_dir() and not d.name.startswith("."))


# ---------------------------------------------------------------------- nodes.dat / rooms.dat
def parse_nodes(path: Path) -> list[ColdNode]:
    """The places of a nodes.dat file, checked line by line."""
    nodes: list[ColdNode] = []
    seen: set[int] = set()
    for lineno, text in _lines(path):
        fields = text.split()
        where = f"{path}:{lineno}"
        if len(fields) != NODES_COLUMNS:
            raise ColdFormatError(f"{where}: expected {NODES_COLUMNS} columns, found {len(fields)}")
        try:
            node_id, placeholder = int(fields[0]), int(fields[1])
            x, y, timestamp = float(fields[2]), float(fields[3]), float(fields[9])
            views = [(int(fields[c]), float(fields[c + 1])) for c in range(10, NODES_COLUMNS, 3)]
            for c in range(4, 8):  # scan and anchor poses: unused, but part of a well-formed line
                float(fields[c])
            for c in range(12, NODES_COLUMNS, 3):  # view numbers: likewise
                int(fields[c])
        except ValueError as exc:
            raise ColdFormatError(f"{where}: {exc}") from None
        label = fields[8]
        if node_id < 0 or node_id in seen:
            raise ColdFormatError(f"{where}: {'duplicate' if node_id in seen else 'negative'} place id {node_id}")
        if placeholder not in (0, 1):
            raise ColdFormatError(f"{where}: placeholder flag must be 0 or 1, got {placeholder}")
        if not all(map(math.isfinite, (x, y, timestamp))):
            raise ColdFormatError(f"{where}: non-finite position or timestamp")
        if label not in _RAW_LABEL_SET:
            raise ColdFormatError(f"{where}: unknown category label {label!r}; known: {' '.join(RAW_LABELS)}")
        neighbours = []
        for nbr, length in views:
            if nbr == -1:
                continue
            if nbr < 0 or nbr == node_id or not (math.isfinite(length) and length >= 0):
                raise ColdFormatError(f"{where}: invalid neighbour {nbr} with edge length {length}")
            neighbours.append((nbr, length))
        seen.add(node_id)
        nodes.append(ColdNode(node_id, bool(placeholder), x, y, label, timestamp, tuple(neighbours), lineno))
    if not nodes:
        raise ColdFormatError(f"{path}: no places")
    return nodes


def parse_rooms(path: Path) -> dict[int, tuple[str, int]]:
    """rooms.dat: place id -> (room id, line number)."""
    rooms: dict[int, tuple[str, int]] = {}
    for lineno, text in _lines(path):
        fields = text.split()
        if len(fields) != 2 or not fields[0].lstrip("-").isdigit():
            raise ColdFormatError(f"{path}:{lineno}: expected '<place id> <room id>', got {text.strip()!r}")
        room_category(fields[1], f"{path}:{lineno}")
        place_id = int(fields[0])
        if place_id in rooms:
            raise ColdFormatError(f"{path}:{lineno}: place {place_id} is listed twice")
        rooms[place_id] = (fields[1], lineno)
    return rooms


def room_category(room_id: str, where: str) -> str:
    """The category part of a room id ``<floor>-<CATEGORY>-<n>``."""
    parts = room_id.split("-")
    if len(parts) != 3 or not all(parts):
        raise ColdFormatError(f"{where}: room id {room_id!r} is not <floor>-<CATEGORY>-<n>")
    return parts[1]


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(1-based line number, text) of the non-blank lines (the files have CRLF line ends)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ColdFormatError(f"{path}: cannot read: {exc}") from exc
    for lineno, line in enumerate(text.splitlines(), start=1):
        if line.strip():
            yield lineno, line


def cold_topo_map(nodes: list[ColdNode], source: Path) -> TopoMap:
    """The raw-labelled map of parsed nodes (edges: union of both ends' views)."""
    topo_map = TopoMap(RAW_LABELS)
    for n in nodes:
        topo_map.add_place(Place(n.id, n.x, n.y, n.placeholder, n.label))
    for n in nodes:
        for nbr, length in n.neighbours:
            if nbr not in topo_map:
                raise ColdFormatError(f"{source}:{n.line}: neighbour {nbr} of place {n.id} is not a place")
            known = topo_map.adjacency[n.id].get(nbr)
            if known is None:
                topo_map.add_edge(n.id, nbr, length)
            elif abs(known - length) > 1e-6:
                raise ColdFormatError(
                    f"{source}:{n.line}: edge {n.id}-{nbr} has length {length}, the other end says {known}"
                )
    return topo_map


def check_rooms_agree(nodes: list[ColdNode], rooms: dict[int, tuple[str, int]], source: Path) -> None:
    """rooms.dat must list every place once, with the category of nodes.dat's column 8."""
    ids = {n.id for n in nodes}
    if extra := sorted(set(rooms) - ids):
        raise ColdFormatError(f"{source}:{rooms[extra[0]][1]}: place {extra[0]} is not in nodes.dat")
    for n in nodes:
        if n.id not in rooms:
            raise ColdFormatError(f"{source}: place {n.id} has no room")
        room_id, lineno = rooms[n.id]
        if (category := room_category(room_id, f"{source}:{lineno}")) != n.label:
            raise ColdFormatError(
                f"{source}:{lineno}: room {room_id} of place {n.id} says {category}, nodes.dat says {n.label}"
            )


def cold_poses(nodes: list[ColdNode]) -> np.ndarray:
    """[T, 4] (t, x, y, yaw): the visited places in scan-timestamp order, each facing the next."""
    visited = sorted((n for n in nodes if not n.placeholder), key=lambda n: (n.timestamp, n.id))
    poses = np.zeros((len(visited), 4))
    for i, n in enumerate(visited):
        t = n.timestamp if i == 0 else max(n.timestamp, poses[i - 1, 0] + SAME_TIME_STEP)
        poses[i, :3] = (t, n.x, n.y)
    yaw = 0.0
    for i in range(len(poses) - 1):
        dx, dy = poses[i + 1, 1:3] - poses[i, 1:3]
        if dx or dy:  # two places at one spot: keep the heading
            yaw = math.atan2(dy, dx)
        poses[i, 3] = yaw
    if len(poses) > 1:
        poses[-1, 3] = poses[-2, 3]  # the last place keeps the heading it arrived with
    return poses


# ---------------------------------------------------------------------- floor plans
def parse_room_outlines(path: Path) -> list[Room]:
    """labels.json rooms; the wall segments of a room are chained in order, so the outline is
    the segments' start points."""
    try:
        data = json.loads(path.read_text())
        rooms = data["rooms"]
        result = []
        for room_id, room in rooms.items():
            segments = room["outline"]
            outline = np.array([[float(s[0][0]), float(s[0][1])] for s in segments], dtype=np.float64)
            if outline.shape[0] < 3:
                raise ValueError(f"room {room_id} has {outline.shape[0]} wall segments")
            result.append(Room(room_id, room_category(room_id, str(path)), outline.reshape(-1, 2)))
    except ColdFormatError:
        raise
    except (OSError, json.JSONDecodeError) as exc:
        raise ColdFormatError(f"{path}: cannot read room outlines: {exc}") from exc
    except (KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
        raise ColdFormatError(f"{path}: malformed room outlines: {type(exc).__name__}: {exc}") from exc
    return result


# ---------------------------------------------------------------------- sequences
def _files(seq: ColdSequenceFiles | Path | str) -> ColdSequenceFiles:
    return seq if isinstance(seq, ColdSequenceFiles) else ColdSequenceFiles.from_dir(seq)


def load_cold_nodes(files: ColdSequenceFiles) -> list[ColdNode]:
    """The places of nodes.dat, checked against rooms.dat."""
    nodes = parse_nodes(files.nodes)
    check_rooms_agree(nodes, parse_rooms(files.rooms), files.rooms)
    return nodes


def load_cold_topo_map(seq: ColdSequenceFiles | Path | str) -> TopoMap:
    """The raw-labelled topological map of one sequence, without the (slow) floor plan."""
    files = _files(seq)
    return cold_topo_map(load_cold_nodes(files), files.nodes)


def load_cold_sequence(
    seq: ColdSequenceFiles | Path | str, grids: dict[Path, OccupancyGrid] | None = None
) -> Sequence:
    """One COLD sequence (a ``topomaps/<building>/<sequence>`` folder) as a :class:`Sequence`.

    ``grids`` caches the floor grids by map.yaml path: the images are large (up to
    4992 x 4992) and shared by all sequences of a floor, so pass one dict when loading
    many; sequences of one floor then share one (read-only) grid object.
    """
    files = _files(seq)
    check_groundtruth(files)
    nodes = load_cold_nodes(files)
    grid = None if grids is None else grids.get(files.map_yaml)
    if grid is None:
        grid = load_map_server_yaml(files.map_yaml)
        if grids is not None:
            grids[files.map_yaml] = grid
    return Sequence(
        name=files.name,
        grid=grid,
        poses=cold_poses(nodes),
        topo_map=cold_topo_map(nodes, files.nodes),
        rooms=parse_room_outlines(files.labels),
    )


def iter_cold_sequences(
    root: Path | str, building: str | None = None, pattern: str = "*", progress: bool = True
) -> Iterator[Sequence]:
    """Every sequence under ``root`` (see :func:`find_cold_sequences`), with a progress bar.

    Every ground-truth folder is checked before the first sequence is loaded, so that an
    import into bags stops on a layout error before writing any.
    """
    grids: dict[Path, OccupancyGrid] = {}
    sequences = find_cold_sequences(root, building, pattern)
    for files in sequences:
        check_groundtruth(files)
    for files in tqdm(sequences, desc="COLD sequences", unit="seq", disable=not progress):
        yield load_cold_sequence(files, grids)
