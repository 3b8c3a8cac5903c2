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

from mchca import units

# First: sets numba's cache directory before any kernel is compiled or loaded.
from mchca.ca import jit_cache as _jit_cache  # noqa: F401

if TYPE_CHECKING:
    from mchca.ca.capacity import (
        Bottleneck,
        Discharge,
        ca_capacities,
        ca_discharge,
        ca_fundamental_diagram,
        capacity_rows,
        cutout_topology,
        discharge_from_detectors,
        fd_topologies,
        find_bottlenecks,
        fundamental_diagram_points,
        peak_demand_veh_h,
        relative_gap,
    )
    from mchca.ca.model import ModelParams, RoadLayout, Simulation
    from mchca.ca.ring import fundamental_diagram, ring_flow, write_fd
    from mchca.ca.study import run_study, run_study_columns
    from mchca.errors import (
        MchcaError,
        OptionError,
        OutputError,
        OutputExistsError,
        RunDirError,
        SumoError,
        TopologyError,
    )
    from mchca.figures.plots import (
        PAPER_DETECTORS,
        density_figure,
        paper_detectors,
        plot_run,
        source_colour,
        spacetime_figure,
    )
    from mchca.figures.schematic import schematic_figure
    from mchca.record.jams import JAM_RULES, JamCriteria, JamRule, jammed_intervals
    from mchca.record.output import (
        DETECTOR_COLUMNS,
        check_output_dir,
        package_versions,
        publish_dir,
        read_csv_file,
        read_detectors_csv,
        scratch_beside,
        staged_files,
        write_json,
    )
    from mchca.record.run import RunMetadata, RunRecord, SpaceTime, read_run
    from mchca.record.travel import (
        ENTRANCE,
        ROAD_END,
        TRAVEL_CSV,
        TRIP_COLUMNS,
        read_travel_times,
        run_metrics,
        travel_times_table,
    )
    from mchca.topology.events import (
        LaneClosure,
        RampClosure,
        SpeedLimit,
        event_boxes,
        event_steps,
        event_timeline,
        ramp_index,
    )
    from mchca.topology.expectations import (
        TOLERANCE_MIN,
        EventQueueClears,
        EventQueueForms,
        EventTailReaches,
        Expectation,
        JamReaches,
        NeverJams,
        OnsetWindow,
        RiseReaches,
        VariantFree,
        VariantJamRemains,
    )
    from mchca.topology.schema import (
        SHORT_WARMUP_TRAVERSALS,
        Topology,
        apply_overrides,
        check_sumo_twin,
        load_topology,
        parse_value,
        read_topology_dict,
        sumo_gate_rate,
        sumo_toll_fault,
        topology_from_dict,
    )
    from mchca.topology.summary import topology_summary
    from mchca.topology.variants import (
        VARIANTS,
        applicable_variants,
        apply_variant,
        describe_variant,
    )
    from mchca.units import km_h_to_m_s, mph_to_km_h, occupancy_to_veh_km

_MODULE_OF = {
    # mchca.ca.capacity
    "Bottleneck": "ca.capacity",
    "ca_capacities": "ca.capacity",
    "ca_discharge": "ca.capacity",
    "ca_fundamental_diagram": "ca.capacity",
    "capacity_rows": "ca.capacity",
    "cutout_topology": "ca.capacity",
    "Discharge": "ca.capacity",
    "discharge_from_detectors": "ca.capacity",
    "fd_topologies": "ca.capacity",
    "find_bottlenecks": "ca.capacity",
    "fundamental_diagram_points": "ca.capacity",
    "peak_demand_veh_h": "ca.capacity",
    "relative_gap": "ca.capacity",
    # mchca.ca.model
    "ModelParams": "ca.model",
    "RoadLayout": "ca.model",
    "Simulation": "ca.model",
    # mchca.ca.ring
    "fundamental_diagram": "ca.ring",
    "ring_flow": "ca.ring",
    "write_fd": "ca.ring",
    # mchca.ca.study
    "run_study": "ca.study",
    "run_study_columns": "ca.study",
    # mchca.errors
    "MchcaError": "errors",
    "OptionError": "errors",
    "OutputError": "errors",
    "OutputExistsError": "errors",
    "RunDirError": "errors",
    "SumoError": "errors",
    "TopologyError": "errors",
    # mchca.figures.plots
    "PAPER_DETECTORS": "figures.plots",
    "density_figure": "figures.plots",
    "paper_detectors": "figures.plots",
    "plot_run": "figures.plots",
    "source_colour": "figures.plots",
    "spacetime_figure": "figures.plots",
    # mchca.figures.schematic
    "schematic_figure": "figures.schematic",
    # mchca.record.jams
    "JAM_RULES": "record.jams",
    "JamCriteria": "record.jams",
    "JamRule": "record.jams",
    "jammed_intervals": "record.jams",
    # mchca.record.output
    "DETECTOR_COLUMNS": "record.output",
    "check_output_dir": "record.output",
    "package_versions": "record.output",
    "publish_dir": "record.output",
    "read_csv_file": "record.output",
    "read_detectors_csv": "record.output",
    "scratch_beside": "record.output",
    "staged_files": "record.output",
    "write_json": "record.output",
    # mchca.record.run
    "read_run": "record.run",
    "RunMetadata": "record.run",
    "RunRecord": "record.run",
    "SpaceTime": "record.run",
    # mchca.record.travel
    "ENTRANCE": "record.travel",
    "ROAD_END": "record.travel",
    "TRAVEL_CSV": "record.travel",
    "TRIP_COLUMNS": "record.travel",
    "read_travel_times": "record.travel",
    "run_metrics": "record.travel",
    "travel_times_table": "record.travel",
    # mchca.topology.events
    "event_boxes": "topology.events",
    "event_steps": "topology.events",
    "event_timeline": "topology.events",
    "LaneClosure": "topology.events",
    "ramp_index": "topology.events",
    "RampClosure": "topology.events",
    "SpeedLimit": "topology.events",
    # mchca.topology.expectations
    "TOLERANCE_MIN": "topology.expectations",
    "EventQueueClears": "topology.expectations",
    "EventQueueForms": "topology.expectations",
    "EventTailReaches": "topology.expectations",
    "Expectation": "topology.expectations",
    "JamReaches": "topology.expectations",
    "NeverJams": "topology.expectations",
    "OnsetWindow": "topology.expectations",
    "RiseReaches": "topology.expectations",
    "VariantFree": "topology.expectations",
    "VariantJamRemains": "topology.expectations",
    # mchca.topology.schema
    "SHORT_WARMUP_TRAVERSALS": "topology.schema",
    "apply_overrides": "topology.schema",
    "check_sumo_twin": "topology.schema",
    "load_topology": "topology.schema",
    "parse_value": "topology.schema",
    "read_topology_dict": "topology.schema",
    "sumo_gate_rate": "topology.schema",
    "sumo_toll_fault": "topology.schema",
    "Topology": "topology.schema",
    "topology_from_dict": "topology.schema",
    # mchca.topology.summary
    "topology_summary": "topology.summary",
    # mchca.topology.variants
    "VARIANTS": "topology.variants",
    "applicable_variants": "topology.variants",
    "apply_variant": "topology.variants",
    "describe_variant": "topology.variants",
    # mchca.units
    "km_h_to_m_s": "units",
    "mph_to_km_h": "units",
    "occupancy_to_veh_km": "units",
}
"""Public name -> the module (under ``mchca``) that defines it."""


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


__all__ = [  # noqa: RUF022 - grouped by module, as the table above
    "units",
    # mchca.ca.capacity
    "Bottleneck",
    "ca_capacities",
    "ca_discharge",
    "ca_fundamental_diagram",
    "capacity_rows",
    "cutout_topology",
    "Discharge",
    "discharge_from_detectors",
    "fd_topologies",
    "find_bottlenecks",
    "fundamental_diagram_points",
    "peak_demand_veh_h",
    "relative_gap",
    # mchca.ca.model
    "ModelParams",
    "RoadLayout",
    "Simulation",
    # mchca.ca.ring
    "fundamental_diagram",
    "ring_flow",
    "write_fd",
    # mchca.ca.study
    "run_study",
    "run_study_columns",
    # mchca.errors
    "MchcaError",
    "OptionError",
    "OutputError",
    "OutputExistsError",
    "RunDirError",
    "SumoError",
    "TopologyError",
    # mchca.figures.plots
    "PAPER_DETECTORS",
    "density_figure",
    "paper_detectors",
    "plot_run",
    "source_colour",
    "spacetime_figure",
    # mchca.figures.schematic
    "schematic_figure",
    # mchca.record.jams
    "JAM_RULES",
    "JamCriteria",
    "JamRule",
    "jammed_intervals",
    # mchca.record.output
    "DETECTOR_COLUMNS",
    "check_output_dir",
    "package_versions",
    "publish_dir",
    "read_csv_file",
    "read_detectors_csv",
    "scratch_beside",
    "staged_files",
    "write_json",
    # mchca.record.run
    "read_run",
    "RunMetadata",
    "RunRecord",
    "SpaceTime",
    # mchca.record.travel
    "ENTRANCE",
    "ROAD_END",
    "TRAVEL_CSV",
    "TRIP_COLUMNS",
    "read_travel_times",
    "run_metrics",
    "travel_times_table",
    # mchca.topology.events
    "event_boxes",
    "event_steps",
    "event_timeline",
    "LaneClosure",
    "ramp_index",
    "RampClosure",
    "SpeedLimit",
    # mchca.topology.expectations
    "TOLERANCE_MIN",
    "EventQueueClears",
    "EventQueueForms",
    "EventTailReaches",
    "Expectation",
    "JamReaches",
    "NeverJams",
    "OnsetWindow",
    "RiseReaches",
    "VariantFree",
    "VariantJamRemains",
    # mchca.topology.schema
    "SHORT_WARMUP_TRAVERSALS",
    "apply_overrides",
    "check_sumo_twin",
    "load_topology",
    "parse_value",
    "read_topology_dict",
    "sumo_gate_rate",
    "sumo_toll_fault",
    "Topology",
    "topology_from_dict",
    # mchca.topology.summary
    "topology_summary",
    # mchca.topology.variants
    "VARIANTS",
    "applicable_variants",
    "apply_variant",
    "describe_variant",
    # mchca.units
    "km_h_to_m_s",
    "mph_to_km_h",
    "occupancy_to_veh_km",
]
