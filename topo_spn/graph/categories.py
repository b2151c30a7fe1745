"""Category sets: which raw place labels the models learn, and how raw labels fold into them.

Data (COLD, synthetic floors, bags) keeps the *raw* labels of the annotation
(:data:`RAW_LABELS`); experiments pick a category set (``config/categories/*.yaml``) that
maps every raw label to a class or to the unknown class ``UN``. Keeping the raw labels in
the data lets one recorded sequence serve every category set.

The unknown class is *not* in :attr:`CategorySet.classes`. :meth:`CategorySet.categories`
gives a map's category tuple: the classes alone when UN places are dropped (the thesis'
setting), the classes followed by the unknown class when they are kept.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from topo_spn.config_files import package_config_dirs
from topo_spn.graph.errors import GraphError
from topo_spn.graph.topo_map import Place, TopoMap

# The raw label vocabulary of the COLD annotations (all labels its README lists; the
# nodes.dat files use exactly these spellings). Order: the README's.
RAW_LABELS: tuple[str, ...] = (
    "DW",  # doorway
    "CR",  # corridor
    "1PO",  # one-person office
    "2PO",  # two-person office
    "MPO",  # multi-person office
    "PRO",  # professor's office
    "LO",  # large office
    "LAB",  # lab
    "RL",  # lab (robot lab)
    "LR",  # lab
    "TR",  # lab
    "BA",  # bathroom
    "KT",  # kitchen
    "MR",  # meeting room
    "LMR",  # large meeting room
    "CF",  # conference room
    "PT",  # printer room
    "PA",  # printer area
    "UT",  # utility room
    "WS",  # workshop
    "AT",  # anteroom
    "ST",  # stairs
    "EV",  # elevator
    "UN",  # unknown
)
UNKNOWN = "UN"


class CategorySetError(GraphError, ValueError):
    """A category set file is missing or malformed."""


class UnknownLabelError(CategorySetError):
    """Raw labels that a category set does not map; ``labels`` lists all of them."""

    def __init__(self, category_set: str, labels: Iterable[str]) -> None:
        self.labels = tuple(sorted(set(labels)))
        super().__init__(
            f"category set {category_set!r} has no mapping for raw label(s) {', '.join(map(repr, self.labels))}"
        )


@dataclass(frozen=True)
class CategorySet:
    """Classes in order (without the unknown class) and the raw label -> class mapping.

    ``mapping`` values are classes or ``unknown``; raw labels not in it are an error.
    """

    name: str
    classes: tuple[str, ...]
    mapping: Mapping[str, str]
    unknown: str = UNKNOWN
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "classes", tuple(self.classes))
        if len(set(self.classes)) != len(self.classes):
            raise CategorySetError(f"category set {self.name!r}: duplicate classes in {self.classes}")
        if self.unknown in self.classes:
            raise CategorySetError(f"category set {self.name!r}: the unknown class {self.unknown!r} is in classes")
        targets = set(self.classes) | {self.unknown}
        if bad := sorted({c for c in self.mapping.values() if c not in targets}):
            raise CategorySetError(f"category set {self.name!r}: raw labels map to undefined class(es) {bad}")
        object.__setattr__(self, "mapping", MappingProxyType(dict(self.mapping)))

    def categories(self, drop_unknown: bool = True) -> tuple[str, ...]:
        """Category tuple of a mapped map: the classes, plus the unknown class when kept."""
        return self.classes if drop_unknown else self.classes + (self.unknown,)

    def classify(self, raw: str) -> str:
        try:
            return self.mapping[raw]
        except KeyError:
            raise UnknownLabelError(self.name, [raw]) from None

    def classify_all(self, raws: Iterable[str]) -> list[str]:
        """Classes of ``raws``; an :class:`UnknownLabelError` names every unmapped label."""
        raws = list(raws)
        if unknown := [r for r in raws if r not in self.mapping]:
            raise UnknownLabelError(self.name, unknown)
        return [self.mapping[r] for r in raws]

    def apply(self, topo_map: TopoMap, drop_unknown: bool = True) -> TopoMap:
        """A copy of a raw-labelled map with classes as categories.

        With ``drop_unknown`` places of the unknown class are removed with their edges (as
        the thesis does); unlabelled places (category ``None``) are kept either way. Soft
        evidence over raw labels cannot be mapped to classes, so a map with evidence is an error.
        """
        if with_evidence := [p.id for p in topo_map.places.values() if p.evidence is not None]:
            raise CategorySetError(
                f"category set {self.name!r}: places {with_evidence[:5]} carry soft evidence over raw labels, "
                "which cannot be mapped to classes"
            )
        labelled = [p for p in topo_map.places.values() if p.category is not None]
        classes = dict(zip((p.id for p in labelled), self.classify_all(p.category for p in labelled)))
        result = TopoMap(self.categories(drop_unknown))
        for p in topo_map.places.values():
            cls = classes.get(p.id)
            if drop_unknown and cls == self.unknown:
                continue
            result.add_place(Place(p.id, p.x, p.y, p.placeholder, cls))
        for a, b, cost in topo_map.edges():
            if a in result and b in result:
                result.add_edge(a, b, cost)
        return result


# ---------------------------------------------------------------------- loading
def config_dirs() -> list[Path]:
    """Where named category sets live: the repository's ``config/categories`` (checkout or
    editable install), then the installed ``<prefix>/share/topo_spn/config/categories``."""
    return [d / "categories" for d in package_config_dirs()]


def available_category_sets() -> list[str]:
    return sorted({p.stem for d in config_dirs() if d.is_dir() for p in d.glob("*.yaml")})


def load_category_set(name_or_path: str | Path) -> CategorySet:
    """A category set by name (``"thesis4"``, ``"cold10"``) or from a YAML file path."""
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or "/" in text or text.endswith((".yaml", ".yml")):
        path = Path(name_or_path)
    else:
        found = [d / f"{text}.yaml" for d in config_dirs() if (d / f"{text}.yaml").is_file()]
        if not found:
            raise CategorySetError(
                f"no category set named {text!r}; available: {available_category_sets()} "
                f"(looked in {', '.join(str(d) for d in config_dirs())})"
            )
        path = found[0]
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise CategorySetError(f"{path}: cannot read category set: {exc}") from exc
    return category_set_from_dict(data, source=str(path))


def category_set_from_dict(data: Any, source: str = "<dict>") -> CategorySet:
    """Build a set from the YAML layout: ``name``, optional ``description`` and ``unknown``
    (default ``UN``), and ``classes``: class -> list of raw labels, in class order, where the
    unknown class may be listed too (it is not one of :attr:`CategorySet.classes`)."""

    def fail(why: str) -> CategorySetError:
        return CategorySetError(f"{source}: {why}")

    if not isinstance(data, dict):
        raise fail("a category set must be a mapping")
    name, unknown, classes = data.get("name"), data.get("unknown", UNKNOWN), data.get("classes")
    if not isinstance(name, str) or not name:
        raise fail("'name' must be a non-empty string")
    if not isinstance(unknown, str):
        raise fail("'unknown' must be a string")
    if not isinstance(classes, dict) or not classes:
        raise fail("'classes' must map class names to lists of raw labels")
    mapping: dict[str, str] = {}
    for cls, raws in classes.items():
        if not isinstance(cls, str):
            raise fail(f"class name {cls!r} is not a string (quote it in YAML)")
        if not isinstance(raws, list) or not raws:
            raise fail(f"class {cls!r} must list its raw labels")
        for raw in raws:
            if not isinstance(raw, str):
                raise fail(f"raw label {raw!r} of class {cls!r} is not a string (quote it in YAML)")
            if raw in mapping:
                raise fail(f"raw label {raw!r} is in both {mapping[raw]!r} and {cls!r}")
            mapping[raw] = cls
    return CategorySet(
        name=name,
        classes=tuple(c for c in classes if c != unknown),
        mapping=mapping,
        unknown=unknown,
        description=str(data.get("description", "")),
    )
