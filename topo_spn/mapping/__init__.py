"""Topological mapping: P(E|G) potentials, placeholder selection, affordance edges and the
incremental mapper (thesis §3.2-3.3; docs/design.md §5). No ROS imports: ``topo_spn.ros`` wraps it."""

from topo_spn.mapping.changes import MapUpdate
from topo_spn.mapping.config import MapperConfig
from topo_spn.mapping.mapper import GridPatch, MapperInputError, TopologicalMapper, grid_from_flat

__all__ = ["GridPatch", "MapUpdate", "MapperConfig", "MapperInputError", "TopologicalMapper", "grid_from_flat"]
