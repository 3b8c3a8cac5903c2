"""mchca: the multi-lane variable-anticipation traffic cellular automaton.

The public API; the implementation lives in private modules. A study in a notebook::

    import mchca
    topology = mchca.load_topology()              # the Mexico City-Cuernavaca default
    record = mchca.run_study(topology, seed=7)    # a RunRecord, in memory
    record.detectors                              # pandas DataFrame, one row per interval
    record.metadata.vehicle_updates               # counters, seed, versions, topology hash
    record.write("results/ca")                    # detectors.csv, spacetime.npz, run.json
    mchca.read_run("results/ca")                  # the same record, checked, read back
"""

from __future__ import annotations

from mchca import _jit_cache  # noqa: F401 - first: sets numba's cache before any kernel
from mchca._capacity import Bottleneck, ca_discharge, cutout_topology, find_bottlenecks
from mchca._errors import (
    MchcaError,
    OptionError,
    OutputError,
    OutputExistsError,
    RunDirError,
    SumoError,
    TopologyError,
)
from mchca._events import LaneClosure, RampClosure, SpeedLimit, event_timeline
from mchca._fd import fundamental_diagram, ring_flow
from mchca._model import ModelParams, RoadLayout, Simulation
from mchca._output import DETECTOR_COLUMNS, read_detectors_csv
from mchca._record import RunMetadata, RunRecord, SpaceTime, read_run
from mchca._study import run_study
from mchca._topology import Topology, load_topology, topology_from_dict

__all__ = [
    "DETECTOR_COLUMNS",
    "Bottleneck",
    "LaneClosure",
    "MchcaError",
    "ModelParams",
    "OptionError",
    "OutputError",
    "OutputExistsError",
    "RampClosure",
    "RoadLayout",
    "RunDirError",
    "RunMetadata",
    "RunRecord",
    "Simulation",
    "SpaceTime",
    "SpeedLimit",
    "SumoError",
    "Topology",
    "TopologyError",
    "ca_discharge",
    "cutout_topology",
    "event_timeline",
    "find_bottlenecks",
    "fundamental_diagram",
    "load_topology",
    "read_detectors_csv",
    "read_run",
    "ring_flow",
    "run_study",
    "topology_from_dict",
]
