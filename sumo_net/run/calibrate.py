"""Matching the SUMO twin's capacity to the CA's (``--match capacity``), with a cache.

The literal twin (1 s step, tau = 1 s) discharges about 30 % less than the CA from a lane
drop: Krauss keeps a time gap of tau behind its leader, the CA none beyond one cell. A
smaller tau needs a step no longer than tau (else Krauss vehicles collide), so the matched
twin runs at ``STEP_S`` = 0.5 s and tau is searched in [``TAU_MIN_S``, ``TAU_MAX_S``]:

1. The bottlenecks to match are the lane drops (else the on-ramp merges); the decisive one
   is the one whose CA discharge (veh/h/lane) is lowest: it is the first to queue.
2. Target: the CA's discharge on its cut-out (:func:`mchca.ca_discharge`), and the literal
   twin's. If the peak demand at every such bottleneck stays ``UNREACHED_MARGIN`` below
   both, none ever queues: nothing is matched and the literal twin runs.
3. SUMO's discharge D(tau) on the same cut-out. 1/D is nearly linear in tau (a
   vehicle's headway in a saturated queue is about tau plus a constant), so the secant
   on 1/D from tau = 0.5 and 0.8 s lands within a few per cent; it goes on until
   |D - target| <= ``TOLERANCE`` x target or ``MAX_RUNS`` SUMO runs. A run with a
   collision or a teleport is never chosen. Where even tau = 0.5 s discharges less than
   the target, the search is repeated at ``FINER_STEP_S`` = 0.25 s (tau from 0.25 s).
   Krauss's sigma follows the step (:func:`sumo_net.net.demand.dawdle_sigma`).
4. The other matched bottlenecks are measured once with the chosen tau (the record says
   how close they are).

The result, its cost (wall s, runs) and every measured point go into a record that is
cached in ``$XDG_CACHE_HOME/mchca`` (or ``~/.cache/mchca``), keyed by a hash of everything
it depends on; a cache that cannot be read or written only costs the calibration's time.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mchca import (
    Bottleneck,
    Discharge,
    ca_discharge,
    ca_fundamental_diagram,
    check_output_dir,
    cutout_topology,
    fd_topologies,
    find_bottlenecks,
    package_versions,
    peak_demand_veh_h,
    relative_gap,
)
from sumo_net.net.demand import LITERAL_TWIN, TwinTuning, check_car_following, check_match
from sumo_net.run.capacity import sumo_discharge, sumo_fundamental_diagram
from sumo_net.run.study import run_sumo_study

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

    from mchca import Topology

PROCEDURE_VERSION = 4
"""Bumped whenever the procedure below changes, so old cache entries are not reused."""
STEP_S = 0.5
"""SUMO step of the matched twin (s)."""
FINER_STEP_S = 0.25
"""Step tried next when even tau = 0.5 s discharges less than the CA (s)."""
TAU_MIN_S = 0.5
"""Smallest tau tried (s): one step; below it Krauss vehicles collide."""
TAU_MAX_S = 2.0
"""Largest tau tried (s)."""
TAU_START_S = (0.5, 0.8)
"""The secant's first two points (s)."""
TOLERANCE = 0.02
"""Stop when SUMO's discharge is within 2 % of the CA's (the issue allows 5 %; the rest is
left for the measurement noise, about 1 % on a cut-out)."""
MAX_RUNS = 5
"""Most SUMO runs of the search."""
CALIBRATION_SEED = 1
"""Seed of every capacity measurement, the CA's and SUMO's alike: the cut-outs' discharges
and the fundamental diagrams of the match and of its report (the CA's toll has its own,
``toll_calibration_seed`` in ``run.json``)."""
UNREACHED_MARGIN = 0.05
"""A bottleneck whose peak demand stays this far below both models' discharge never
queues in either: it decides nothing, and is not matched."""


@dataclass(frozen=True)
class CapacityMatch:
    """The outcome of matching: the tuning SUMO runs with and the record of how it was found."""

    tuning: TwinTuning
    record: dict[str, Any]


def cache_dir() -> Path:
    """The user's cache directory for mchca (``$XDG_CACHE_HOME/mchca`` or ``~/.cache/mchca``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mchca"


def matched_bottlenecks(topology: Topology) -> list[Bottleneck]:
    """The bottlenecks the match is about: the lane drops, else the on-ramp merges."""
    found = find_bottlenecks(topology)
    drops = [b for b in found if b.kind == "lane_drop"]
    return drops or [b for b in found if b.kind == "merge"]


def cache_key(topology: Topology, match: str, car_following: str) -> str:
    """Hash of everything the record depends on.

    The cut-outs and fundamental-diagram roads (so the topology's geometry, mix, CA
    parameters and options), the procedure and its constants, package versions (SUMO's
    included), the car-following model and the match mode.
    """
    matched = matched_bottlenecks(topology)
    cutouts = [cutout_topology(topology, b).sha256() for b in matched]
    demands = [peak_demand_veh_h(topology, b.position_m) for b in matched]
    fd = [road.sha256() for _, road in fd_topologies(topology)]
    payload = {
        "procedure": PROCEDURE_VERSION,
        "match": match,
        "car_following": car_following,
        "cutouts": cutouts,
        "peak_demand_veh_h": demands,
        "fd": fd,
        "versions": package_versions(),
        "seed": CALIBRATION_SEED,
        "step_s": [STEP_S, FINER_STEP_S],
        "tau_range_s": [TAU_MIN_S, TAU_MAX_S],
        "tolerance": TOLERANCE,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _read_cache(path: Path) -> dict[str, Any] | None:
    """The cached record, or None when it is missing, unreadable or malformed."""
    try:
        record = json.loads(path.read_text("utf-8"))
        _tuning_from_record(record)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return record if isinstance(record, dict) else None


def _write_cache(path: Path, record: Mapping[str, Any]) -> str | None:
    """Write the record atomically; return None, or why it could not be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".capacity-", suffix=".json", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(record, handle, indent=1, allow_nan=True)
        Path(tmp).replace(path)
    except OSError as err:
        with contextlib.suppress(OSError, UnboundLocalError):
            Path(tmp).unlink()
        return f"{err.__class__.__name__}: {err}"
    return None


def _tuning_from_record(record: Mapping[str, Any]) -> TwinTuning:
    tuning = record["tuning"]
    return TwinTuning(
        step_length_s=float(tuning["step_length_s"]),
        tau_s=float(tuning["tau_s"]),
        vtype=tuple((str(k), float(v)) for k, v in dict(tuning["vtype"]).items()),
    )


def _bottleneck_entry(b: Bottleneck) -> dict[str, Any]:
    return {
        "bottleneck": b.name,
        "kind": b.kind,
        "position_m": b.position_m,
        "lanes_before": b.lanes_before,
        "lanes_after": b.lanes_after,
    }


def _secant_tau(points: list[tuple[float, float]], target: float, tau_min: float) -> float:
    """Next tau: the secant of 1/D through the two nearest points, clipped to the range."""
    ranked = sorted(points, key=lambda p: abs(p[1] - target))[:2]
    (t0, d0), (t1, d1) = ranked
    y0, y1, y = 1.0 / d0, 1.0 / d1, 1.0 / target
    if math.isclose(y0, y1) or math.isclose(t0, t1):
        return min(TAU_MAX_S, max(tau_min, 0.5 * (t0 + t1)))
    tau = t0 + (y - y0) * (t1 - t0) / (y1 - y0)
    return round(min(TAU_MAX_S, max(tau_min, tau)), 3)


def _search_tau(
    cutout: Topology, target: float, car_following: str, step_s: float
) -> tuple[float, list[dict[str, Any]]]:
    """Search tau (s) at ``step_s`` whose SUMO discharge on ``cutout`` is ``target`` veh/h.

    tau >= the step (below it Krauss vehicles collide); starts at the step and 0.3 s more.
    """
    tried: list[dict[str, Any]] = []
    points: list[tuple[float, float]] = []
    tau_min = max(step_s, min(TAU_MIN_S, step_s))

    def measure(tau: float) -> None:
        m = sumo_discharge(
            cutout,
            tuning=TwinTuning(step_length_s=step_s, tau_s=tau),
            seed=CALIBRATION_SEED,
            car_following=car_following,
        )
        tried.append(
            {
                "step_length_s": step_s,
                "tau_s": tau,
                "discharge_veh_h": m.discharge.veh_h,
                "stderr_veh_h": m.discharge.stderr_veh_h,
                "collisions": m.collisions,
                "teleports": m.teleports,
                "wall_s": m.wall_s,
            }
        )
        if m.collisions == 0 and m.teleports == 0 and m.discharge.veh_h > 0:
            points.append((tau, m.discharge.veh_h))

    def off(point: tuple[float, float]) -> float:
        return abs(relative_gap(target, point[1]))

    for offset in TAU_START_S:
        measure(round(tau_min + offset - TAU_START_S[0], 3))
    while len(tried) < MAX_RUNS and len(points) >= 2:  # noqa: PLR2004 - a secant needs two
        if off(min(points, key=off)) <= TOLERANCE:
            break
        tau = _secant_tau(points, target, tau_min)
        if any(math.isclose(tau, p[0]) for p in points):
            break  # clipped to a range end already measured: nothing closer to find
        measure(tau)
    return (min(points, key=off)[0] if points else TAU_MAX_S), tried


def calibrate(topology: Topology, car_following: str = "krauss") -> CapacityMatch:
    """Find the tuning whose SUMO discharge matches the CA's (no cache; see module doc)."""
    started = time.perf_counter()
    check_car_following(car_following)
    bottlenecks = matched_bottlenecks(topology)
    record: dict[str, Any] = {
        "match": "capacity",
        "procedure_version": PROCEDURE_VERSION,
        "car_following": car_following,
        "step_length_s": STEP_S,
    }
    note = None
    if not bottlenecks:
        note = "no lane drop or on-ramp merge: nothing to match; the literal twin runs"
    elif car_following == "nasch":
        note = "SUMO's NaSch is a cellular model of the 1 s step: not matched, literal twin"
    if note is not None:
        record.update(
            tuning=LITERAL_TWIN.as_dict(),
            note=note,
            bottlenecks=[],
            sumo_runs=0,
            wall_s=time.perf_counter() - started,
        )
        return CapacityMatch(LITERAL_TWIN, record)
    literal = measure_literal(topology, car_following)
    demands = [peak_demand_veh_h(topology, b.position_m) for b in bottlenecks]
    if all(
        demand < (1 - UNREACHED_MARGIN) * min(e["target_veh_h"], e["achieved_veh_h"])
        for demand, e in zip(demands, literal.record["bottlenecks"], strict=True)
    ):
        record.update(
            tuning=LITERAL_TWIN.as_dict(),
            note=(
                f"The peak demand at the lane drops or merges ({max(demands):.0f} veh/h) stays "
                "below both models' discharge there: none queues, so none decides the "
                "study; not matched, the literal twin runs (its gap is in the table)"
            ),
            bottlenecks=literal.record["bottlenecks"],
            sumo_runs=literal.record["sumo_runs"],
            wall_s=time.perf_counter() - started,
        )
        return CapacityMatch(LITERAL_TWIN, record)
    cutouts = [cutout_topology(topology, b) for b in bottlenecks]
    targets = [
        Discharge(e["target_veh_h"], e["target_stderr_veh_h"], 0)
        for e in literal.record["bottlenecks"]
    ]
    per_lane = [t.veh_h / b.lanes_after for t, b in zip(targets, bottlenecks, strict=True)]
    decisive = min(range(len(bottlenecks)), key=lambda i: per_lane[i])
    goal = targets[decisive].veh_h
    tried: list[dict[str, Any]] = []
    for step in (STEP_S, FINER_STEP_S):
        tau, tried_here = _search_tau(cutouts[decisive], goal, car_following, step)
        tried += tried_here
        chosen = next(t for t in reversed(tried_here) if math.isclose(t["tau_s"], tau))
        if chosen["discharge_veh_h"] >= (1 - TOLERANCE) * goal:
            break  # a shorter step only helps where SUMO discharges too little at tau = step
    tuning = TwinTuning(step_length_s=step, tau_s=tau)
    record["step_length_s"] = step
    runs = len(tried) + literal.record["sumo_runs"]
    entries = []
    zipped = zip(bottlenecks, cutouts, targets, literal.record["bottlenecks"], strict=True)
    for i, (b, cutout, target, before) in enumerate(zipped):
        if i == decisive:
            achieved, stderr = chosen["discharge_veh_h"], chosen["stderr_veh_h"]
            collisions, teleports = chosen["collisions"], chosen["teleports"]
        else:
            m = sumo_discharge(
                cutout, tuning=tuning, seed=CALIBRATION_SEED, car_following=car_following
            )
            runs += 1
            achieved, stderr = m.discharge.veh_h, m.discharge.stderr_veh_h
            collisions, teleports = m.collisions, m.teleports
        entries.append(
            {
                **_bottleneck_entry(b),
                "decisive": i == decisive,
                "target_veh_h": target.veh_h,
                "target_stderr_veh_h": target.stderr_veh_h,
                "achieved_veh_h": achieved,
                "achieved_stderr_veh_h": stderr,
                "gap": relative_gap(target.veh_h, achieved),
                "collisions": collisions,
                "teleports": teleports,
                "literal_veh_h": before["achieved_veh_h"],
                "literal_stderr_veh_h": before["achieved_stderr_veh_h"],
                "literal_gap": before["gap"],
            }
        )
    record.update(
        tuning=tuning.as_dict(),
        bottlenecks=entries,
        search=tried,
        sumo_runs=runs,
        wall_s=time.perf_counter() - started,
    )
    return CapacityMatch(tuning, record)


def measure_literal(topology: Topology, car_following: str = "krauss") -> CapacityMatch:
    """The literal twin, with both models' capacities measured for the record.

    So a report of an unmatched pair can show the capacity gap.
    """
    started = time.perf_counter()
    entries = []
    runs = 0
    for b in matched_bottlenecks(topology):
        cutout = cutout_topology(topology, b)
        target = ca_discharge(cutout, CALIBRATION_SEED)
        m = sumo_discharge(cutout, seed=CALIBRATION_SEED, car_following=car_following)
        runs += 1
        entries.append(
            {
                **_bottleneck_entry(b),
                "decisive": False,
                "target_veh_h": target.veh_h,
                "target_stderr_veh_h": target.stderr_veh_h,
                "achieved_veh_h": m.discharge.veh_h,
                "achieved_stderr_veh_h": m.discharge.stderr_veh_h,
                "gap": relative_gap(target.veh_h, m.discharge.veh_h),
                "collisions": m.collisions,
                "teleports": m.teleports,
            }
        )
    record = {
        "match": "none",
        "procedure_version": PROCEDURE_VERSION,
        "car_following": car_following,
        "tuning": LITERAL_TWIN.as_dict(),
        "bottlenecks": entries,
        "sumo_runs": runs,
        "wall_s": time.perf_counter() - started,
    }
    return CapacityMatch(LITERAL_TWIN, record)


def _with_fd(match: CapacityMatch, topology: Topology, car_following: str) -> CapacityMatch:
    """Add both models' plain-section fundamental diagrams to the record (for the report)."""
    started = time.perf_counter()
    record = dict(match.record)
    record["fd"] = {
        "ca": ca_fundamental_diagram(topology, CALIBRATION_SEED),
        "sumo": sumo_fundamental_diagram(
            topology, tuning=match.tuning, seed=CALIBRATION_SEED, car_following=car_following
        ),
    }
    record["fd_wall_s"] = time.perf_counter() - started
    return CapacityMatch(match.tuning, record)


def capacity_match(
    topology: Topology,
    match: str = "capacity",
    *,
    car_following: str = "krauss",
    use_cache: bool = True,
    with_fd: bool = True,
) -> CapacityMatch:
    """The tuning for ``match`` (``capacity`` or ``none``) and its record, cached.

    The record says whether it came from the cache (``cache``: ``hit``, ``miss``,
    ``unwritable: ...``) and where the cache file is.
    """
    check_match(match)
    check_car_following(car_following)
    key = cache_key(topology, match, car_following)
    path = cache_dir() / f"capacity-{key[:32]}.json"
    if use_cache:
        cached = _read_cache(path)
        if (
            cached is not None
            and cached.get("cache_key") == key
            and (not with_fd or not cached.get("bottlenecks") or "fd" in cached)
        ):
            cached["cache"] = "hit"
            cached["cache_file"] = str(path)
            return CapacityMatch(_tuning_from_record(cached), cached)
    if match == "capacity":
        result = calibrate(topology, car_following)
    else:
        result = measure_literal(topology, car_following)
    if with_fd and result.record["bottlenecks"]:
        result = _with_fd(result, topology, car_following)
    record = {**result.record, "cache_key": key}
    problem = _write_cache(path, record) if use_cache else "not used"
    record["cache"] = "miss" if problem is None else f"unwritable: {problem}"
    record["cache_file"] = str(path)
    return CapacityMatch(result.tuning, record)


def run_sumo_twin(
    topology: Topology,
    out_dir: str | Path,
    *,
    match: str = "none",
    measure: bool = True,
    seed: int = 1,
    car_following: str = "krauss",
    progress: bool = False,
    options: Mapping[str, Any] | None = None,
    replace: bool = False,
    on_progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Run the SUMO twin, its capacity matched to the CA's first when ``match="capacity"``.

    The matching record (tuning, targets, achieved capacities, cost, both fundamental
    diagrams) goes into ``run.json`` under ``calibration``; with ``match="none"`` it is
    measured only when ``measure`` (the pair's report shows the gap), else left out.
    ``replace``, ``on_progress``: as for :func:`~sumo_net.run_sumo_study`.
    """
    check_match(match)
    check_output_dir(out_dir, replace=replace)  # before the calibration's minutes
    tuning, record = LITERAL_TWIN, None
    if match == "capacity" or measure:
        result = capacity_match(topology, match, car_following=car_following)
        tuning, record = result.tuning, result.record
    return run_sumo_study(
        topology,
        out_dir,
        seed=seed,
        car_following=car_following,
        progress=progress,
        options=options,
        replace=replace,
        on_progress=on_progress,
        tuning=tuning,
        calibration=record,
    )
