"""Map a recorded sequence offline, the way the topo_mapper node maps it live.

Training a model on the maps the mapper makes (rather than on a dataset's own maps) lets
it learn the structure it will be asked about: the mapper's place spacing, its edges and
its placeholders. Places are labelled from the sequence's room annotations.
"""

from __future__ import annotations

from topo_spn.data.sequence import Sequence
from topo_spn.graph.categories import RAW_LABELS
from topo_spn.graph.topo_map import TopoMap
from topo_spn.mapping.config import MapperConfig
from topo_spn.mapping.labelling import label_places_from_rooms
from topo_spn.mapping.mapper import TopologicalMapper
from topo_spn.mapping.thinning import thin_path


def map_sequence_offline(sequence: Sequence, config: MapperConfig | None = None) -> TopoMap:
    """The mapper's map of ``sequence`` (at the poses :func:`thin_path` keeps at
    ``config.min_update_distance``), every place and placeholder labelled with the raw
    category of the room it lies in."""
    config = config or MapperConfig()
    mapper = TopologicalMapper(RAW_LABELS, config)
    for position in thin_path(sequence.poses[:, 1:3], config.min_update_distance):
        mapper.update(sequence.grid, position)
    topo_map = mapper.topo_map
    for place_id, raw in label_places_from_rooms(topo_map, sequence.rooms).items():
        topo_map.set_category(place_id, raw)
    return topo_map
