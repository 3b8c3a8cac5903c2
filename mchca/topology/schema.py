"""The topology file: one TOML file describes a whole study.

Road, sections, ramps, toll, detectors, vehicle mix, model options and demand schedule.
It loads into frozen pydantic models. Every fault, from a misspelt key to a detector off the
road, becomes a :class:`~mchca.TopologyError` that names the file, the entry and the field.
This is the one place where topologies are validated: what the CA would refuse is refused
on loading, and :func:`sumo_twin_faults` lists what only the SUMO twin cannot build.
Types are strict (no strings for numbers or booleans, no floats for whole numbers; a whole
number is fine for a float), numbers finite, and sizes bounded (the ``MAX_*`` limits).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import math
import tomllib
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    model_validator,
)

from mchca import units
from mchca.errors import TopologyError
from mchca.topology import events as _events
from mchca.topology.expectations import Expectation, check_expectations

if TYPE_CHECKING:
    from collections.abc import Mapping

    import numpy.typing as npt

DEFAULT_TOPOLOGY = "mexico_cuernavaca.toml"
"""Package-data file used when no topology is given (the paper's DI2 direction)."""

EXAMPLE_TOPOLOGY = "example_toll.toml"
"""Small package-data example: 5 km, one lane, a toll booth."""

# -- documented limits (docs/topology.md, "Limits") -------------------------------------------

MAX_ROAD_M = 1_000_000.0
"""Longest road (m): 1000 km."""
MAX_LANES = 16
"""Most lanes of any section (a toll plaza has one lane per booth)."""
MAX_SPEED_KM_H = 300.0
"""Highest top speed, speed limit or overtaking-ban speed (km/h): 11 cells per step."""
MAX_SCHEDULE_MIN = 7 * 24 * 60.0
"""Longest demand schedule (min): seven days."""
MAX_WARMUP_STEPS = 2_000_000
"""Longest explicit warm-up (steps): about 23 days, more than "10L" of the longest road."""
MAX_SPACETIME_VALUES = 50_000_000
"""Most values per space-time array (lanes x 100 m bins x one-minute frames): 400 MB each."""
MAX_DETECTOR_ROWS = 1_000_000
"""Most rows of the detector table (detectors x intervals)."""
MAX_ID_CHARS = 64
"""Longest ramp or detector id."""

SPACETIME_BIN_M = 100.0
"""The CA study's space-time bin (m); the same figure as :data:`mchca.ca.study.SPACETIME_BIN_M`."""
SPACETIME_INTERVAL_S = 60.0
"""The CA study's space-time frame (s); as :data:`mchca.ca.study.SPACETIME_INTERVAL_S`."""

SUMO_MAX_BOOTH_VEH_H = 1800.0
"""The SUMO gate releases at most one vehicle per booth every 2 s (1 s green, 1 s yellow)."""
SUMO_MAX_CYCLE_S = 3600
"""Longest SUMO gate cycle (s) tried when matching the toll capacity with whole seconds."""
SUMO_CAPACITY_TOLERANCE = 1e-3
"""Largest relative error allowed between the SUMO gate's capacity and the topology's."""
SUMO_ONLY = " (SUMO twin only; the CA accepts it)"
"""Ends the message of every fault that only the SUMO twin refuses."""

_EPS_M = 1e-6
"""Tolerance of position comparisons (m)."""


def _at_most(limit: float, unit: str, note: str = "") -> AfterValidator:
    """A validator refusing values above ``limit`` with a message that states the limit."""

    def check(value: float) -> float:
        if value > limit:
            extra = f" ({note})" if note else ""
            msg = f"{value:g} {unit} is above the limit of {limit:g} {unit}{extra}"
            raise ValueError(msg)
        return value

    return AfterValidator(check)


def _valid_id(value: str) -> str:
    if not value.strip():
        msg = "must not be empty"
        raise ValueError(msg)
    if value != value.strip():
        msg = f"{value!r} starts or ends with a space"
        raise ValueError(msg)
    if len(value) > MAX_ID_CHARS:
        msg = f"longer than {MAX_ID_CHARS} characters"
        raise ValueError(msg)
    if not value.isprintable() or "," in value:
        msg = f"{value!r} holds a comma or a control character; leave them out"
        raise ValueError(msg)
    return value


def _valid_warmup(value: object) -> object:
    if value == "10L" and isinstance(value, str):
        return value
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= MAX_WARMUP_STEPS:
        return value
    msg = f'must be a whole number of steps from 0 to {MAX_WARMUP_STEPS} or "10L", got {value!r}'
    raise ValueError(msg)


Int = Annotated[int, Strict()]
"""A whole number (floats, strings and booleans are refused)."""
Bool = Annotated[bool, Strict()]
"""true or false (strings and numbers are refused)."""
Text = Annotated[str, Strict()]
Id = Annotated[str, Strict(), AfterValidator(_valid_id)]
"""A ramp or detector id: printable, no commas, no surrounding spaces, 1-64 characters."""
PositiveFloat = Annotated[float, Strict(), Field(gt=0)]
"""A number > 0: a whole number is fine, strings and booleans are not (nor inf, nan)."""
Position = Annotated[float, Strict(), Field(ge=0), _at_most(MAX_ROAD_M, "m", "1000 km")]
Length = Annotated[float, Strict(), Field(gt=0), _at_most(MAX_ROAD_M, "m", "1000 km")]
Speed = Annotated[float, Strict(), Field(gt=0), _at_most(MAX_SPEED_KM_H, "km/h")]
Share = Annotated[float, Strict(), Field(ge=0, le=1)]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Road(_Frozen):
    """The road as a whole."""

    name: Text = "unnamed road"
    length_m: Length


class Section(_Frozen):
    """A stretch with a fixed number of lanes and a speed limit (km/h; none = no limit)."""

    name: Text = ""
    start_m: Position
    end_m: Length
    lanes: Annotated[Int, Field(ge=1, le=MAX_LANES)]
    speed_limit_km_h: Speed | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Section:
        if self.end_m <= self.start_m:
            msg = f"end_m: must be greater than start_m ({self.start_m:g}), got {self.end_m:g}"
            raise ValueError(msg)
        return self


class Ramp(_Frozen):
    """An on- or off-ramp carrying ``share`` of the main inflow.

    Its first cell is at ``position_m``; it is ``length_m`` long, on ``lane`` (0 = rightmost).
    """

    id: Id
    position_m: Position
    length_m: Length = 150.0
    share: Share
    lane: Annotated[Int, Field(ge=0, lt=MAX_LANES)] = 0


class Toll(_Frozen):
    """The toll booth that closes the road: capacity over all booths (veh/h)."""

    capacity_veh_h: PositiveFloat
    booths: Annotated[Int, Field(ge=1, le=MAX_LANES)]


class Detector(_Frozen):
    """A virtual detector: it covers all lanes of [position_m, position_m + length)."""

    id: Id
    position_m: Position
    length_m: Length | None = None


class Detection(_Frozen):
    """Detector settings shared by all detectors."""

    interval_s: Annotated[PositiveFloat, _at_most(MAX_SCHEDULE_MIN * 60, "s", "seven days")] = 300.0
    length_m: Length = 75.0

    @model_validator(mode="after")
    def _whole_steps(self) -> Detection:
        steps = self.interval_s / units.STEP_S
        if not math.isclose(steps, round(steps), abs_tol=1e-9):
            msg = f"interval_s: must be a whole number of {units.STEP_S:g} s steps"
            raise ValueError(msg)
        return self


class VehicleType(_Frozen):
    """One vehicle type: top speed (km/h) and anticipation strength alpha."""

    vmax_km_h: Speed
    alpha: Share = 0.75

    @model_validator(mode="after")
    def _at_least_one_cell(self) -> VehicleType:
        if units.km_h_to_cells_per_step(self.vmax_km_h) < 1:
            msg = (
                f"vmax_km_h: {self.vmax_km_h:g} km/h is below one cell per step "
                f"({units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)
        return self


class Vehicles(_Frozen):
    """The vehicle mix: a share of slow vehicles, the rest fast."""

    slow_share: Share = 0.2
    fast: VehicleType = VehicleType(vmax_km_h=135.0, alpha=0.75)
    slow: VehicleType = VehicleType(vmax_km_h=81.0, alpha=0.75)


class Model(_Frozen):
    """Model parameters and the named options of docs/model.md."""

    R: Share = 0.2
    update: Literal["ordered", "parallel"] = "ordered"
    blocked_inflow: Literal["queue", "drop"] = "queue"
    overtaking_ban: Bool = True
    ban_min_speed_km_h: Annotated[
        float, Strict(), Field(ge=0), _at_most(MAX_SPEED_KM_H, "km/h")
    ] = 54.0
    lane_change_conflict: Literal["overtaker_first", "returner_first"] = "overtaker_first"
    lane_drop_side: Literal["left"] = "left"
    plaza_keep_right: Bool = False


class Period(_Frozen):
    """One period of the demand schedule: a constant total inflow (veh/h) for a duration."""

    duration_min: Annotated[PositiveFloat, _at_most(MAX_SCHEDULE_MIN, "min", "seven days")]
    inflow_veh_h: Annotated[float, Strict(), Field(ge=0)]


class Demand(_Frozen):
    """The demand schedule, preceded by a warm-up at the first period's inflow.

    ``warmup`` is a number of steps or the paper's ``"10L"`` (ten times the road's cells).
    """

    warmup: Annotated[int | Literal["10L"], BeforeValidator(_valid_warmup)] = "10L"
    periods: Annotated[tuple[Period, ...], Field(min_length=1)]

    @property
    def duration_min(self) -> float:
        """Length of the whole schedule (min), warm-up not included."""
        return sum(p.duration_min for p in self.periods)

    def schedule(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Step-function vertices of the total inflow: period edges (min from 0), veh/h."""
        edges = np.concatenate([[0.0], np.cumsum([p.duration_min for p in self.periods])])
        return edges, np.array([p.inflow_veh_h for p in self.periods], dtype=float)


SHORT_WARMUP_TRAVERSALS = 2
"""The paired studies' warm-up: this many road crossings by a slow vehicle at top speed."""


class Topology(_Frozen):
    """A whole study, validated. Positions are metres from the entrance."""

    road: Road
    sections: Annotated[tuple[Section, ...], Field(min_length=1)]
    on_ramps: tuple[Ramp, ...] = ()
    off_ramps: tuple[Ramp, ...] = ()
    toll: Toll | None = None
    detectors: tuple[Detector, ...] = ()
    detection: Detection = Detection()
    vehicles: Vehicles = Vehicles()
    model: Model = Model()
    events: tuple[_events.Event, ...] = ()
    demand: Demand
    expectations: tuple[Expectation, ...] = ()
    """What the study should show (mchca/topology/expectations.py); it does not change a run."""

    @model_validator(mode="after")
    def _consistent(self) -> Topology:
        _check_sections(self)
        _check_vehicles(self)
        for kind, ramps in (("on_ramps", self.on_ramps), ("off_ramps", self.off_ramps)):
            _check_ramps(self, kind, ramps)
        _check_toll(self)
        _check_demand(self)
        _check_detection(self)
        _check_detectors(self)
        _check_sizes(self)
        return self

    @model_validator(mode="after")
    def _events_fit(self) -> Topology:
        _events.check_events(self)  # after the road itself is known to be whole
        check_expectations(
            self.expectations,
            {d.id for d in self.detectors},
            has_toll=self.toll is not None,
            event_kinds={e.name: e.kind for e in self.events if e.name},
        )
        return self

    # -- derived figures ---------------------------------------------------------------
    @property
    def cells(self) -> int:
        """Road length in cells."""
        return units.m_to_cell(self.road.length_m)

    def lanes_at(self, position_m: float) -> int:
        """Number of lanes at ``position_m``."""
        for section in self.sections:
            if section.start_m <= position_m < section.end_m:
                return section.lanes
        return self.sections[-1].lanes

    @property
    def max_lanes(self) -> int:
        """The largest number of lanes of any section."""
        return max(s.lanes for s in self.sections)

    @property
    def entry_lanes(self) -> int:
        """Lanes at the entrance (where the main inflow arrives)."""
        return self.sections[0].lanes

    def detector_length_m(self, detector: Detector) -> float:
        """The detector's own length, or the shared default (m)."""
        return detector.length_m if detector.length_m is not None else self.detection.length_m

    @property
    def warmup_steps(self) -> int:
        """Warm-up steps, with ``"10L"`` resolved.

        The one owner of the warm-up: the CA runs it, the SUMO twin rounds it up to whole
        detector intervals, and :attr:`short_warmup_steps` is the paired studies' shorter one.
        """
        if self.demand.warmup == "10L":
            return 10 * self.cells
        return self.demand.warmup

    @property
    def short_warmup_steps(self) -> int:
        """A warm-up of ``SHORT_WARMUP_TRAVERSALS`` road crossings by a slow vehicle (steps).

        At its top speed, rounded up to a whole minute: long enough for the first period's
        flow to fill the road and settle, far shorter than 10 L on a long road.
        """
        slow_m_s = units.km_h_to_m_s(self.vehicles.slow.vmax_km_h)
        seconds = SHORT_WARMUP_TRAVERSALS * self.road.length_m / slow_m_s
        return units.s_to_steps(60.0 * math.ceil(seconds / 60.0))

    @property
    def toll_plaza(self) -> Section | None:
        """The toll plaza: the last section, one lane per booth; None without a toll."""
        return self.sections[-1] if self.toll is not None else None

    def sha256(self) -> str:
        """Hash of the validated content (stable across formatting and comments).

        The expectations are left out: they say what to look for, not what is run.
        """
        return hashlib.sha256(self.model_dump_json(exclude={"expectations"}).encode()).hexdigest()


# -- cross-field checks: each raises ValueError("entry.field: what is wrong") -------------


def _check_sections(topo: Topology) -> None:
    expected = 0.0
    for i, section in enumerate(topo.sections):
        if not math.isclose(section.start_m, expected, abs_tol=1e-6):
            what = "overlaps the section before" if section.start_m < expected else "leaves a gap"
            msg = (
                f"sections[{i}].start_m: {what}: starts at {section.start_m:g} m but the road "
                f"so far ends at {expected:g} m; sections must be contiguous and in order"
            )
            raise ValueError(msg)
        expected = section.end_m
    if not math.isclose(expected, topo.road.length_m, abs_tol=1e-6):
        last = len(topo.sections) - 1
        msg = (
            f"sections[{last}].end_m: the sections end at {expected:g} m but road.length_m "
            f"is {topo.road.length_m:g} m; they must cover the whole road"
        )
        raise ValueError(msg)
    for i, section in enumerate(topo.sections):
        if units.m_to_cell(section.end_m) - units.m_to_cell(section.start_m) < 1:
            msg = f"sections[{i}]: shorter than one cell ({units.CELL_M:g} m)"
            raise ValueError(msg)
        if section.speed_limit_km_h is not None and (
            units.km_h_to_cells_per_step(section.speed_limit_km_h) < 1
        ):
            msg = (
                f"sections[{i}].speed_limit_km_h: {section.speed_limit_km_h:g} km/h is below "
                f"one cell per step ({units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)


def _modelled_end_m(topo: Topology) -> float:
    """Where the CA's road ends: the end of its last whole cell (m)."""
    return units.cell_to_m(topo.cells)


def _check_start_in_whole_cell(topo: Topology, entry: str, position_m: float) -> None:
    """Refuse a position in the road's last partial cell, which the CA does not model."""
    if units.m_to_cell(position_m) >= topo.cells:
        end = _modelled_end_m(topo)
        msg = (
            f"{entry}.position_m: {position_m:g} m is in the road's last partial cell: the "
            f"road is modelled as {topo.cells} cells = {end:g} m (the last "
            f"{topo.road.length_m - end:g} m are dropped); place it before {end:g} m"
        )
        raise ValueError(msg)


def _check_at_least_a_cell(entry: str, length_m: float) -> None:
    if length_m < units.CELL_M - _EPS_M:
        msg = f"{entry}: {length_m:g} m is shorter than one cell ({units.CELL_M:g} m)"
        raise ValueError(msg)


def _check_vehicles(topo: Topology) -> None:
    fast, slow = topo.vehicles.fast, topo.vehicles.slow
    if slow.vmax_km_h > fast.vmax_km_h:
        msg = (
            f"vehicles.slow.vmax_km_h: {slow.vmax_km_h:g} km/h is faster than the fast type "
            f"({fast.vmax_km_h:g} km/h); swap them or lower it"
        )
        raise ValueError(msg)
    vmax = units.km_h_to_cells_per_step(fast.vmax_km_h)
    if vmax >= topo.cells:
        msg = (
            f"vehicles.fast.vmax_km_h: {fast.vmax_km_h:g} km/h = {vmax} cells per step, not "
            f"shorter than the whole road ({topo.cells} cells); the road must be longer "
            "than one step at top speed"
        )
        raise ValueError(msg)


def _ramp_cells(topo: Topology, ramp: Ramp) -> tuple[int, int]:
    """The ramp's cells [first, end) as the CA lays them out."""
    first = units.m_to_cell(ramp.position_m)
    return first, min(topo.cells, first + units.m_to_cells(ramp.length_m))


def _check_ramps(topo: Topology, kind: str, ramps: tuple[Ramp, ...]) -> None:
    seen: set[str] = set()
    for i, ramp in enumerate(ramps):
        entry = f"{kind}[{i}]"
        if ramp.id in seen:
            msg = f"{entry}.id: duplicate ramp id {ramp.id!r}"
            raise ValueError(msg)
        seen.add(ramp.id)
        _check_at_least_a_cell(f"{entry}.length_m", ramp.length_m)
        _check_start_in_whole_cell(topo, entry, ramp.position_m)
        end = ramp.position_m + ramp.length_m
        if end > topo.road.length_m + _EPS_M:
            msg = (
                f"{entry}.position_m: the ramp ({ramp.position_m:g} to {end:g} m) runs past "
                f"the road end ({topo.road.length_m:g} m)"
            )
            raise ValueError(msg)
        for section_index, section in enumerate(topo.sections):
            if (
                section.start_m < end
                and section.end_m > ramp.position_m
                and (ramp.lane >= section.lanes)
            ):
                msg = (
                    f"{entry}.lane: lane {ramp.lane} does not exist in sections"
                    f"[{section_index}] ({section.lanes} lanes, 0 = rightmost)"
                )
                raise ValueError(msg)
    for (i, a), (j, b) in itertools.combinations(enumerate(ramps), 2):
        a_first, a_end = _ramp_cells(topo, a)
        b_first, b_end = _ramp_cells(topo, b)
        if a.lane == b.lane and a_first < b_end and b_first < a_end:
            msg = (
                f"{kind}[{j}].position_m: ramp {b.id!r} shares cells of lane {b.lane} with "
                f"{kind}[{i}] ({a.id!r}); two ramps of a kind cannot be in one place"
            )
            raise ValueError(msg)


def _check_toll(topo: Topology) -> None:
    if topo.toll is None:
        return
    plaza = topo.toll_plaza
    if plaza is not None and topo.toll.booths != plaza.lanes:
        msg = (
            f"toll.booths: the toll has {topo.toll.booths} booth lanes but the last section "
            f"(the plaza) has {plaza.lanes} lanes; make the last section {topo.toll.booths} "
            "lanes wide"
        )
        raise ValueError(msg)
    per_booth = topo.toll.capacity_veh_h / topo.toll.booths
    if per_booth >= units.veh_per_step_to_veh_h(1.0):
        msg = (
            f"toll.capacity_veh_h: {per_booth:g} veh/h per booth is more than one vehicle "
            "per step; a toll that cannot bind should be left out"
        )
        raise ValueError(msg)


def _check_detection(topo: Topology) -> None:
    _check_at_least_a_cell("detection.length_m", topo.detection.length_m)
    if topo.detection.length_m > topo.road.length_m + _EPS_M:
        msg = (
            f"detection.length_m: {topo.detection.length_m:g} m is longer than the road "
            f"({topo.road.length_m:g} m)"
        )
        raise ValueError(msg)
    schedule_s = topo.demand.duration_min * 60.0
    if topo.detection.interval_s > schedule_s + 1e-9:
        msg = (
            f"detection.interval_s: {topo.detection.interval_s:g} s is longer than the whole "
            f"schedule ({schedule_s:g} s); no interval would be reported"
        )
        raise ValueError(msg)


def _check_detectors(topo: Topology) -> None:
    seen: set[str] = set()
    for i, detector in enumerate(topo.detectors):
        entry = f"detectors[{i}]"
        if detector.id in seen:
            msg = f"{entry}.id: duplicate detector id {detector.id!r}"
            raise ValueError(msg)
        seen.add(detector.id)
        length = topo.detector_length_m(detector)
        if detector.length_m is not None:
            _check_at_least_a_cell(f"{entry}.length_m", length)
        _check_start_in_whole_cell(topo, entry, detector.position_m)
        end = detector.position_m + length
        if end > topo.road.length_m + _EPS_M:
            msg = (
                f"{entry}.position_m: the detector ({detector.position_m:g} to "
                f"{end:g} m) is off the road (length {topo.road.length_m:g} m)"
            )
            raise ValueError(msg)
    # The CA's cells: detectors (in order of position) must not share one.
    order = sorted(range(len(topo.detectors)), key=lambda k: topo.detectors[k].position_m)
    for before, after in itertools.pairwise(order):
        a, b = topo.detectors[before], topo.detectors[after]
        a_end = units.m_to_cell(a.position_m) + units.m_to_cells(topo.detector_length_m(a))
        if units.m_to_cell(b.position_m) < a_end:
            msg = (
                f"detectors[{after}].position_m: detector {b.id!r} shares cells with "
                f"{a.id!r}; detectors must not overlap"
            )
            raise ValueError(msg)


def _check_demand(topo: Topology) -> None:
    if topo.demand.duration_min > MAX_SCHEDULE_MIN:
        msg = (
            f"demand.periods: the schedule lasts {topo.demand.duration_min:g} min, above the "
            f"limit of {MAX_SCHEDULE_MIN:g} min (seven days)"
        )
        raise ValueError(msg)
    one_step = units.veh_per_step_to_veh_h(1.0)
    max_entry = one_step * topo.entry_lanes
    for i, period in enumerate(topo.demand.periods):
        if units.min_to_steps(period.duration_min) < 1:
            msg = (
                f"demand.periods[{i}].duration_min: {period.duration_min:g} min is shorter "
                f"than one step ({units.STEP_S:g} s)"
            )
            raise ValueError(msg)
        if period.inflow_veh_h > max_entry:
            msg = (
                f"demand.periods[{i}].inflow_veh_h: {period.inflow_veh_h:g} veh/h is more "
                f"than the {topo.entry_lanes} entry lane(s) can take ({max_entry:g} veh/h)"
            )
            raise ValueError(msg)
        for kind, ramps in (("on_ramps", topo.on_ramps), ("off_ramps", topo.off_ramps)):
            for ramp_i, ramp in enumerate(ramps):
                if ramp.share * period.inflow_veh_h > one_step:
                    msg = (
                        f"{kind}[{ramp_i}].share: {ramp.share:g} of {period.inflow_veh_h:g} "
                        "veh/h is more than one vehicle per step"
                    )
                    raise ValueError(msg)


def _check_sizes(topo: Topology) -> None:
    """Refuse runs whose outputs could not be held in memory."""
    bins = math.ceil(topo.cells * units.CELL_M / SPACETIME_BIN_M)
    frames = math.ceil(topo.demand.duration_min * 60.0 / SPACETIME_INTERVAL_S)
    values = topo.max_lanes * bins * frames
    if values > MAX_SPACETIME_VALUES:
        msg = (
            f"demand.periods: the space-time grid ({topo.max_lanes} lanes x {bins} bins of "
            f"{SPACETIME_BIN_M:g} m x {frames} one-minute frames = {values:.3g} values) is "
            f"above the limit of {MAX_SPACETIME_VALUES:.3g}; shorten the road or the schedule"
        )
        raise ValueError(msg)
    intervals = math.ceil(topo.demand.duration_min * 60.0 / topo.detection.interval_s)
    rows = len(topo.detectors) * intervals
    if rows > MAX_DETECTOR_ROWS:
        msg = (
            f"detection.interval_s: {len(topo.detectors)} detectors x {intervals} intervals "
            f"= {rows:.3g} rows, above the limit of {MAX_DETECTOR_ROWS:.3g}; use a longer "
            "interval or fewer detectors"
        )
        raise ValueError(msg)


# -- what only the SUMO twin refuses ------------------------------------------------------------


def sumo_gate_rate(capacity_veh_h: float, booths: int) -> Fraction | None:
    """The SUMO gate's releases per second per booth as k / C with C <= 3600 s.

    None when no such fraction is within :data:`SUMO_CAPACITY_TOLERANCE` of the capacity.
    """
    per_lane_per_s = capacity_veh_h / (3600.0 * booths)
    rate = Fraction(per_lane_per_s).limit_denominator(SUMO_MAX_CYCLE_S)
    if rate.numerator == 0 or abs(float(rate) / per_lane_per_s - 1) > SUMO_CAPACITY_TOLERANCE:
        return None
    return rate


def _sumo_ramp_faults(topo: Topology) -> list[tuple[str, str]]:
    faults: list[tuple[str, str]] = []
    stretches: list[tuple[float, float, str]] = []
    plaza = topo.toll_plaza
    for kind, ramps in (("on_ramps", topo.on_ramps), ("off_ramps", topo.off_ramps)):
        for i, ramp in enumerate(ramps):
            entry = f"{kind}[{i}]"
            end = ramp.position_m + ramp.length_m
            stretches.append((ramp.position_m, end, entry))
            if ramp.lane != 0:
                msg = (
                    f"lane {ramp.lane}: the SUMO twin builds ramps only on the rightmost "
                    "lane; set lane = 0 or leave this study to the CA"
                )
                faults.append((f"{entry}.lane", msg))
            if end > topo.road.length_m - _EPS_M:
                msg = (
                    f"the ramp ends at the road end ({topo.road.length_m:g} m); the SUMO "
                    "twin needs some road after it: move it upstream"
                )
                faults.append((f"{entry}.position_m", msg))
            elif plaza is not None and end > plaza.start_m + _EPS_M:
                msg = (
                    f"the ramp reaches into the toll plaza (the last section, from "
                    f"{plaza.start_m:g} m); the SUMO twin needs it to end before the plaza"
                )
                faults.append((f"{entry}.position_m", msg))
    stretches.sort()
    for (s0, e0, entry0), (s1, _e1, entry1) in itertools.pairwise(stretches):
        if s1 < e0 - _EPS_M:
            msg = (
                f"its auxiliary lane (from {s1:g} m) overlaps that of {entry0} "
                f"({s0:g}-{e0:g} m); the SUMO twin needs them apart"
            )
            faults.append((f"{entry1}.position_m", msg))
    off_total = sum(r.share for r in topo.off_ramps)
    if off_total > 1 + 1e-9:
        faults.append(("off_ramps", f"the shares add up to {off_total:g} > 1 of the main inflow"))
    return faults


def sumo_toll_fault(capacity_veh_h: float, booths: int) -> str:
    """Why the SUMO gate cannot give ``capacity_veh_h`` over ``booths`` ('' when it can)."""
    if capacity_veh_h / booths > SUMO_MAX_BOOTH_VEH_H + 1e-9:
        return (
            f"{capacity_veh_h:g} veh/h over {booths} booth(s) is more than the SUMO gate's "
            f"{SUMO_MAX_BOOTH_VEH_H:g} veh/h per booth (one 1 s green + 1 s yellow "
            "release every 2 s); add booths or lower the capacity"
        )
    if sumo_gate_rate(capacity_veh_h, booths) is None:
        return (
            f"{capacity_veh_h:g} veh/h cannot be matched within "
            f"{SUMO_CAPACITY_TOLERANCE:.1%} by a SUMO gate cycle of at most "
            f"{SUMO_MAX_CYCLE_S} s"
        )
    return ""


def sumo_twin_faults(topology: Topology) -> list[tuple[str, str]]:
    """What the SUMO twin cannot build of a valid topology, as (entry, message) pairs."""
    toll = topology.toll
    fault = "" if toll is None else sumo_toll_fault(toll.capacity_veh_h, toll.booths)
    return _sumo_ramp_faults(topology) + ([("toll.capacity_veh_h", fault)] if fault else [])


def check_sumo_twin(topology: Topology, source: str = "<topology>") -> None:
    """Raise a :class:`TopologyError` for the first fault the SUMO twin cannot build."""
    faults = sumo_twin_faults(topology)
    if faults:
        entry, message = faults[0]
        raise TopologyError(source, entry, message + SUMO_ONLY)


# -- loading -------------------------------------------------------------------------------

_UNION_TAGS = frozenset({"int", "float", "str", "bool", "none"})
"""Location parts pydantic adds for the members of a union (not entries of the file)."""
_UNION_TAG_PREFIXES = ("function-", "tagged-union[", "literal[")


def _format_loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _UNION_TAGS or part.startswith(_UNION_TAG_PREFIXES):
            continue
        else:
            out += f".{part}" if out else part
    return out


def _model_at(loc: tuple[int | str, ...]) -> type[BaseModel] | None:
    """The schema model that holds the entry at ``loc`` (list indices skipped)."""
    model: type[BaseModel] | None = Topology
    for part in loc:
        if isinstance(part, int):
            continue
        if model is None or part not in model.model_fields:
            return None
        model = _model_of(model.model_fields[part].annotation)
    return model


def _unknown_entry(loc: tuple[int | str, ...]) -> str:
    """'unknown entry', with the closest known name of the same table when one is close."""
    model = _model_at(loc[:-1])
    known = list(model.model_fields) if model is not None else []
    by_lower = {name.lower(): name for name in known}
    close = difflib.get_close_matches(str(loc[-1]).lower(), by_lower, n=1, cutoff=0.6)
    if close:
        return f"unknown entry; did you mean {by_lower[close[0]]!r}?"
    if known:
        return f"unknown entry; the known ones here are {', '.join(known)}"
    return "unknown entry; see docs/topology.md"


_TYPE_MESSAGES = {
    "float_type": "must be a number",
    "int_type": "must be a whole number (no decimal point, no quotes)",
    "bool_type": "must be true or false (no quotes)",
    "string_type": "must be a quoted string",
    "finite_number": "must be a finite number",
    "tuple_type": "must be a list of entries ([[...]] tables or [...])",
    "model_type": "must be a table ([...] or {...})",
    "model_attributes_type": "must be a table ([...] or {...})",
    "too_short": "must have at least one entry",
}


def _first_error(source: str, err: ValidationError) -> TopologyError:
    errors = err.errors(include_url=False)
    # A misspelt key also makes its correct spelling "missing": report the misspelling.
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    entry = _format_loc(tuple(first["loc"]))
    message = str(first["msg"])
    given = first.get("input")
    if first["type"] == "extra_forbidden":
        message = _unknown_entry(tuple(first["loc"]))
    elif first["type"] == "missing":
        message = "required entry is missing"
    elif message.startswith("Value error, "):
        message = message.removeprefix("Value error, ")
        head, sep, rest = message.partition(": ")
        if sep and " " not in head:
            entry = f"{entry}.{head}" if entry else head
            message = rest
    else:
        message = _TYPE_MESSAGES.get(first["type"], message)
        if not isinstance(given, dict | list):
            message = f"{message} (got {given!r})"
    return TopologyError(source, entry, message)


def topology_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Topology:
    """Validate a parsed topology mapping; ``source`` names it in errors."""
    try:
        return Topology.model_validate(data)
    except ValidationError as err:
        raise _first_error(source, err) from None


def _read_text(file: Path) -> str:
    """The file's text (UTF-8, a leading byte-order mark dropped), or a TopologyError."""
    source = str(file)
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise TopologyError(source, "", "no such file; check the path") from None
    except IsADirectoryError:
        raise TopologyError(source, "", "is a directory, not a topology file") from None
    except OSError as err:
        raise TopologyError(source, "", f"cannot read it ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        msg = (
            f"not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); save it as UTF-8"
        )
        raise TopologyError(source, "", msg) from None
    return text.removeprefix("\ufeff")


def read_topology_dict(path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The raw mapping of a topology file (or the packaged default) and its display name."""
    if path is None:
        text = resources.files("mchca.data").joinpath(DEFAULT_TOPOLOGY).read_text("utf-8")
        source = f"<default: {DEFAULT_TOPOLOGY}>"
    else:
        source = str(path)
        text = _read_text(Path(path))
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as err:
        raise TopologyError(source, "", f"not valid TOML: {err}") from None


def packaged_topology_path(name: str) -> Path:
    """Filesystem path of a packaged topology (``mexico_cuernavaca.toml``, ...)."""
    return Path(str(resources.files("mchca.data").joinpath(name)))


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, str], source: str
) -> dict[str, Any]:
    """Apply ``KEY=VALUE`` overrides (dotted keys, list indices as numbers) to a copy.

    Values are parsed as TOML values (``3``, ``0.25``, ``true``, ``"queue"``); a bare word
    that is not valid TOML is taken as a string. A key that does not name an existing entry
    (or a known optional one) is an error; the value is checked with the whole topology.
    """
    result: dict[str, Any] = copy.deepcopy(dict(data))
    for key, raw in overrides.items():
        value = parse_value(raw)
        parts = key.split(".")
        node: Any = result
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    parent = ".".join(parts[:depth])
                    msg = (
                        f"override: no such list entry {where!r} ({parent!r} has {len(node)}, "
                        "numbered from 0)"
                    )
                    raise TopologyError(source, key, msg)
                index = int(part)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if part not in node and not _is_known_field(parts[: depth + 1]):
                    raise TopologyError(source, key, _unknown_override(parts[: depth + 1]))
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                msg = f"override: {where!r} is a value, not a table or list"
                raise TopologyError(source, key, msg)
    return result


def _unknown_override(parts: list[str]) -> str:
    loc = tuple(int(p) if p.isdigit() else p for p in parts)
    return f"override: {_unknown_entry(loc)}"


def _is_known_field(parts: list[str]) -> bool:
    """Whether a dotted path names a field of the schema (for entries left to defaults)."""
    names = [p for p in parts if not p.isdigit()]
    model = _model_at(tuple(names[:-1]))
    return model is not None and names[-1] in model.model_fields


def _model_of(annotation: object) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def parse_value(raw: str) -> object:
    """A ``--set`` value as TOML reads it (a number, boolean, list...), else the text."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def load_topology(
    path: str | Path | None = None,
    overrides: Mapping[str, str] | None = None,
    *,
    sumo_twin: bool = False,
) -> Topology:
    """Load and validate a topology file (the packaged default when ``path`` is None).

    ``overrides`` maps dotted keys to values, as the CLI's ``--set KEY=VALUE`` does.
    ``sumo_twin``: also refuse what only the SUMO twin cannot build (:func:`sumo_twin_faults`).
    """
    data, source = read_topology_dict(path)
    if overrides:
        data = apply_overrides(data, overrides, source)
    topology = topology_from_dict(data, source)
    if sumo_twin:
        check_sumo_twin(topology, source)
    return topology
