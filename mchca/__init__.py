"""mchca: the multi-lane variable-anticipation traffic cellular automaton.

The public API; the implementation lives in private modules. A study in a notebook::

    import mchca
    topology = mchca.load_topology()              # the Mexico City-Cuernavaca default
    record = mchca.run_study(topology, seed=7)    # a RunRecord, in memory
    record.detectors                              # pandas DataFrame, one row per interval
    record.metadata.vehicle_updates               # counters, seed, versions, topology hash
    record.write("results/ca")                    # detectors.csv, spacetime.npz, run.json
    mchca.read_run("results/ca")                  # the same record, checked, read back

Each public name is imported from its module on first use (``mchca.X`` or
``from mchca import X``), so a command imports only what it runs: ``mchca run`` never
loads matplotlib or the capacity and fundamental-diagram code.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from mchca import _jit_cache  # noqa: F401 - first: sets numba's cache before any kernel

if TYPE_CHECKING:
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

_MODULE_OF = {
    "Bottleneck": "_capacity",
    "ca_discharge": "_capacity",
    "cutout_topology": "_capacity",
    "find_bottlenecks": "_capacity",
    "MchcaError": "_errors",
    "OptionError": "_errors",
    "OutputError": "_errors",
    "OutputExistsError": "_errors",
    "RunDirError": "_errors",
    "SumoError": "_errors",
    "TopologyError": "_errors",
    "LaneClosure": "_events",
    "RampClosure": "_events",
    "SpeedLimit": "_events",
    "event_timeline": "_events",
    "fundamental_diagram": "_fd",
    "ring_flow": "_fd",
    "ModelParams": "_model",
    "RoadLayout": "_model",
    "Simulation": "_model",
    "DETECTOR_COLUMNS": "_output",
    "read_detectors_csv": "_output",
    "RunMetadata": "_record",
    "RunRecord": "_record",
    "SpaceTime": "_record",
    "read_run": "_record",
    "run_study": "_study",
    "Topology": "_topology",
    "load_topology": "_topology",
    "topology_from_dict": "_topology",
}
"""Public name -> the private module that defines it."""


def __getattr__(name: str) -> object:
    """A public name, imported from its module on first use and kept here after."""
    module = _MODULE_OF.get(name)
    if module is None:
        msg = f"module 'mchca' has no attribute {name!r}"
        raise AttributeError(msg)
    value = getattr(importlib.import_module(f"mchca.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's own names and every public one (lazy or not)."""
    return sorted({*globals(), *__all__})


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
