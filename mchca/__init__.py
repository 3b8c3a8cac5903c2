"""mchca: the multi-lane variable-anticipation traffic cellular automaton.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from mchca._errors import MchcaError, OptionError, TopologyError
from mchca._topology import (
    Topology,
    load_topology,
    topology_from_dict,
)

__all__ = [
    "MchcaError",
    "OptionError",
    "Topology",
    "TopologyError",
    "load_topology",
    "topology_from_dict",
]
