"""sumo_net: the SUMO twin of a topology, run through libsumo, with the CA's outputs.

Network, demand, toll gate and detectors all come from the same topology file.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from sumo_net.binaries import sumo_binary
from sumo_net.net.demand import (
    CAR_FOLLOWING_MODELS,
    LITERAL_TWIN,
    TwinTuning,
    dawdle_sigma,
    vehicle_types,
    write_routes,
)
from sumo_net.net.detectors import detector_plans
from sumo_net.net.events import EventPlan, event_plan
from sumo_net.net.network import Layout, TollGate, build_network, road_layout, toll_gate
from sumo_net.output.detectors import detector_table
from sumo_net.run.calibrate import (
    CALIBRATION_SEED,
    MATCH_CHOICES,
    CapacityMatch,
    cache_dir,
    capacity_match,
    run_sumo_twin,
)
from sumo_net.run.capacity import sumo_capacities, sumo_discharge, sumo_fundamental_diagram
from sumo_net.run.study import SumoFiles, run_sumo_study, write_sumo_files

__all__ = [  # noqa: RUF022 - grouped by module
    # sumo_net.net.demand
    "CAR_FOLLOWING_MODELS",
    "LITERAL_TWIN",
    "dawdle_sigma",
    "TwinTuning",
    "vehicle_types",
    "write_routes",
    # sumo_net.net.detectors
    "detector_plans",
    # sumo_net.net.events
    "event_plan",
    "EventPlan",
    # sumo_net.net.network
    "build_network",
    "Layout",
    "road_layout",
    "toll_gate",
    "TollGate",
    # sumo_net.output.detectors
    "detector_table",
    # sumo_net.binaries
    "sumo_binary",
    # sumo_net.run.calibrate
    "CALIBRATION_SEED",
    "cache_dir",
    "capacity_match",
    "CapacityMatch",
    "MATCH_CHOICES",
    "run_sumo_twin",
    # sumo_net.run.capacity
    "sumo_capacities",
    "sumo_discharge",
    "sumo_fundamental_diagram",
    # sumo_net.run.study
    "run_sumo_study",
    "SumoFiles",
    "write_sumo_files",
]
