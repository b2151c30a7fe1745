"""The SPN engine: batched, log-space sum-product networks in torch (thesis 3.1).

No graphs and no ROS here.  Build a random-decomposition SPN from an :class:`SPNConfig`,
query it with evidence tensors ``lam [batch, vars, states]`` (see :mod:`.evidence`), train it
with :func:`fit` and store it with :func:`save_spn` / :func:`load_spn`.
"""

from topo_spn.spn.evidence import MISSING, check_evidence, evidence_from_states, unknown_evidence
from topo_spn.spn.io import (
    Archive,
    SPNCorruptFileError,
    SPNFormatError,
    SPNKindError,
    SPNShapeError,
    SPNVersionError,
    load_spn,
    read_archive,
    save_spn,
    spn_from_state,
    spn_to_state,
    write_archive,
)
from topo_spn.spn.learning import FitConfig, fit, mean_log_likelihood
from topo_spn.spn.model import SPN, LayerTrace, LogWeights, MPEResult, Trace
from topo_spn.spn.structure import RegionGraph, SPNConfig, SPNShape, generate_region_graph

__all__ = [
    "MISSING",
    "SPN",
    "Archive",
    "FitConfig",
    "LayerTrace",
    "LogWeights",
    "MPEResult",
    "RegionGraph",
    "SPNConfig",
    "SPNCorruptFileError",
    "SPNFormatError",
    "SPNKindError",
    "SPNShape",
    "SPNShapeError",
    "SPNVersionError",
    "Trace",
    "check_evidence",
    "evidence_from_states",
    "fit",
    "generate_region_graph",
    "load_spn",
    "mean_log_likelihood",
    "read_archive",
    "save_spn",
    "spn_from_state",
    "spn_to_state",
    "unknown_evidence",
    "write_archive",
]
