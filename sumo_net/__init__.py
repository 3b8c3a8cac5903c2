"""sumo_net: the SUMO twin of a topology, run through libsumo, with the CA's outputs.

Network, demand, toll gate and detectors all come from the same topology file.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mchca import lazy_surface

if TYPE_CHECKING:
    from sumo_net.binaries import sumo_binary
    from sumo_net.net.demand import (
        CAR_FOLLOWING_MODELS,
        LITERAL_TWIN,
        MATCH_CHOICES,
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
        CapacityMatch,
        cache_dir,
        capacity_match,
        run_sumo_twin,
    )
    from sumo_net.run.capacity import sumo_capacities, sumo_discharge, sumo_fundamental_diagram
    from sumo_net.run.study import SumoFiles, run_sumo_study, write_sumo_files

_MODULE_OF = {
    # sumo_net.binaries
    "sumo_binary": "binaries",
    # sumo_net.net.demand
    "CAR_FOLLOWING_MODELS": "net.demand",
    "LITERAL_TWIN": "net.demand",
    "dawdle_sigma": "net.demand",
    "TwinTuning": "net.demand",
    "vehicle_types": "net.demand",
    "write_routes": "net.demand",
    # sumo_net.net.detectors
    "detector_plans": "net.detectors",
    # sumo_net.net.events
    "event_plan": "net.events",
    "EventPlan": "net.events",
    # sumo_net.net.network
    "build_network": "net.network",
    "Layout": "net.network",
    "road_layout": "net.network",
    "toll_gate": "net.network",
    "TollGate": "net.network",
    # sumo_net.output.detectors
    "detector_table": "output.detectors",
    # sumo_net.run.calibrate
    "CALIBRATION_SEED": "run.calibrate",
    "MATCH_CHOICES": "net.demand",
    "cache_dir": "run.calibrate",
    "capacity_match": "run.calibrate",
    "CapacityMatch": "run.calibrate",
    "run_sumo_twin": "run.calibrate",
    # sumo_net.run.capacity
    "sumo_capacities": "run.capacity",
    "sumo_discharge": "run.capacity",
    "sumo_fundamental_diagram": "run.capacity",
    # sumo_net.run.study
    "run_sumo_study": "run.study",
    "SumoFiles": "run.study",
    "write_sumo_files": "run.study",
}
"""Public name -> the module (under ``sumo_net``) that defines it."""

__all__ = [  # noqa: RUF022 - grouped by module, as the table above
    # sumo_net.binaries
    "sumo_binary",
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
    # sumo_net.run.calibrate
    "CALIBRATION_SEED",
    "MATCH_CHOICES",
    "cache_dir",
    "capacity_match",
    "CapacityMatch",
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

__getattr__, __dir__ = lazy_surface(__name__, _MODULE_OF, globals(), __all__)
