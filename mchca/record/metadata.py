"""The run metadata of ``run.json``, built in one place for the CA and the SUMO twin.

Each model counts its vehicles its own way and fills a :class:`VehicleCounts`;
:func:`run_metadata` adds what every run records alike (seed, options, the topology and
its hash, package versions), so both models' ``run.json`` files share one builder.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from mchca.record.run import RunMetadata
from mchca.record.versions import package_versions

if TYPE_CHECKING:
    from collections.abc import Mapping

    from mchca.topology.schema import Topology


@dataclass(frozen=True)
class VehicleCounts:
    """What one run counted, in whole vehicles (each as in :class:`~mchca.RunMetadata`)."""

    vehicle_updates: int
    """Vehicle-steps simulated (one vehicle advanced by one 1 s step)."""
    inserted: int
    exited: int
    present_at_end: int
    inserted_entrance: int
    inserted_on_ramps: int
    inserted_during_warmup: int
    exited_end: int
    exited_off_ramps: int
    backlog_at_end: int
    dropped: int


def run_metadata(
    source: str,
    topology: Topology,
    *,
    seed: int | None,
    options: Mapping[str, Any] | None,
    sim_seconds: float,
    wall_seconds: float,
    warmup_steps: int,
    counts: VehicleCounts,
    toll_outflow_veh_h: float | None,
    extras: Mapping[str, Any],
) -> RunMetadata:
    """The :class:`~mchca.RunMetadata` of one run of ``topology`` by model ``source``.

    ``sim_seconds`` includes the warm-up (s); ``wall_seconds`` is the whole run's (s);
    ``options`` are recorded verbatim; ``extras`` are the model's own keys.
    """
    return RunMetadata(
        source=source,
        seed=seed,
        options=dict(options or {}),
        topology_name=topology.road.name,
        topology_sha256=topology.sha256(),
        topology=topology.model_dump(mode="json"),
        versions=package_versions(),
        sim_seconds=sim_seconds,
        wall_seconds=wall_seconds,
        warmup_steps=warmup_steps,
        toll_outflow_veh_h=toll_outflow_veh_h,
        extras=dict(extras),
        **asdict(counts),
    )
