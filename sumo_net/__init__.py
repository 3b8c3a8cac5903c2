"""sumo_net: the SUMO twin of a topology, run through libsumo, with the CA's outputs.

Network, demand, toll gate and detectors all come from the same topology file.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from sumo_net._binaries import sumo_binary
from sumo_net._calibrate import CapacityMatch, cache_dir, capacity_match, run_sumo_twin
from sumo_net._capacity import sumo_capacities, sumo_discharge
from sumo_net._demand import (
    CAR_FOLLOWING_MODELS,
    TwinTuning,
    dawdle_sigma,
    vehicle_types,
    write_routes,
)
from sumo_net._detectors import detector_plans, detector_table
from sumo_net._events import EventPlan, event_plan
from sumo_net._network import Layout, TollGate, build_network, road_layout, toll_gate
from sumo_net._run import SumoFiles, run_sumo_study, write_sumo_files

__all__ = [
    "CAR_FOLLOWING_MODELS",
    "CapacityMatch",
    "EventPlan",
    "Layout",
    "SumoFiles",
    "TollGate",
    "TwinTuning",
    "build_network",
    "cache_dir",
    "capacity_match",
    "dawdle_sigma",
    "detector_plans",
    "detector_table",
    "event_plan",
    "road_layout",
    "run_sumo_study",
    "run_sumo_twin",
    "sumo_binary",
    "sumo_capacities",
    "sumo_discharge",
    "toll_gate",
    "vehicle_types",
    "write_routes",
    "write_sumo_files",
]
