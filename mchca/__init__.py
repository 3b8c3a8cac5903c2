"""mchca: the multi-lane variable-anticipation traffic cellular automaton.

The public API; the implementation lives in private modules. A study in a notebook::

    import mchca
    topology = mchca.load_topology()              # the Mexico City-Cuernavaca default
    result = mchca.run_study(topology, seed=7)
    result.detectors                              # pandas DataFrame, one row per interval
    mchca.write_study(result, "results/ca")
"""

from __future__ import annotations

from mchca._capacity import Bottleneck, ca_discharge, cutout_topology, find_bottlenecks
from mchca._errors import MchcaError, OptionError, TopologyError
from mchca._fd import fundamental_diagram, ring_flow
from mchca._model import ModelParams, RoadLayout, Simulation
from mchca._output import DETECTOR_COLUMNS, read_detectors_csv
from mchca._study import SpaceTime, StudyResult, run_study, write_study
from mchca._topology import Topology, load_topology, topology_from_dict

__all__ = [
    "DETECTOR_COLUMNS",
    "Bottleneck",
    "MchcaError",
    "ModelParams",
    "OptionError",
    "RoadLayout",
    "Simulation",
    "SpaceTime",
    "StudyResult",
    "Topology",
    "TopologyError",
    "ca_discharge",
    "cutout_topology",
    "find_bottlenecks",
    "fundamental_diagram",
    "load_topology",
    "read_detectors_csv",
    "ring_flow",
    "run_study",
    "topology_from_dict",
    "write_study",
]
