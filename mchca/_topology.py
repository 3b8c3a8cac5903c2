"""The topology file: one TOML file describes a whole study.

Road, sections, ramps, toll, detectors, vehicle mix, model options and demand schedule.
It loads into frozen pydantic models. Every fault, from a misspelt key to a detector off the
road, becomes a :class:`~mchca.TopologyError` that names the file, the entry and the field.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mchca import _events, _units
from mchca._errors import TopologyError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    import numpy.typing as npt

DEFAULT_TOPOLOGY = "mexico_cuernavaca.toml"
"""Package-data file used when no topology is given (the paper's DI2 direction)."""

EXAMPLE_TOPOLOGY = "example_toll.toml"
"""Small package-data example: 5 km, one lane, a toll booth."""

PositiveFloat = Annotated[float, Field(gt=0)]
Share = Annotated[float, Field(ge=0, le=1)]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Road(_Frozen):
    """The road as a whole."""

    name: str = "unnamed road"
    length_m: PositiveFloat


class Section(_Frozen):
    """A stretch with a fixed number of lanes and a speed limit (km/h; none = no limit)."""

    name: str = ""
    start_m: Annotated[float, Field(ge=0)]
    end_m: PositiveFloat
    lanes: Annotated[int, Field(ge=1, le=16)]
    speed_limit_km_h: PositiveFloat | None = None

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

    id: str
    position_m: Annotated[float, Field(ge=0)]
    length_m: PositiveFloat = 150.0
    share: Share
    lane: Annotated[int, Field(ge=0)] = 0


class Toll(_Frozen):
    """The toll booth that closes the road: capacity over all booths (veh/h)."""

    capacity_veh_h: PositiveFloat
    booths: Annotated[int, Field(ge=1)]


class Detector(_Frozen):
    """A virtual detector: it covers all lanes of [position_m, position_m + length)."""

    id: str
    position_m: Annotated[float, Field(ge=0)]
    length_m: PositiveFloat | None = None


class Detection(_Frozen):
    """Detector settings shared by all detectors."""

    interval_s: PositiveFloat = 300.0
    length_m: PositiveFloat = 75.0

    @model_validator(mode="after")
    def _whole_steps(self) -> Detection:
        steps = self.interval_s / _units.STEP_S
        if not math.isclose(steps, round(steps), abs_tol=1e-9):
            msg = f"interval_s: must be a whole number of {_units.STEP_S:g} s steps"
            raise ValueError(msg)
        return self


class VehicleType(_Frozen):
    """One vehicle type: top speed (km/h) and anticipation strength alpha."""

    vmax_km_h: PositiveFloat
    alpha: Annotated[float, Field(ge=0, le=1)] = 0.75

    @model_validator(mode="after")
    def _at_least_one_cell(self) -> VehicleType:
        if _units.km_h_to_cells_per_step(self.vmax_km_h) < 1:
            msg = (
                f"vmax_km_h: {self.vmax_km_h:g} km/h is below one cell per step "
                f"({_units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)
        return self


class Vehicles(_Frozen):
    """The vehicle mix: a share of slow vehicles, the rest fast."""

    slow_share: Share = 0.2
    fast: VehicleType = VehicleType(vmax_km_h=135.0, alpha=0.75)
    slow: VehicleType = VehicleType(vmax_km_h=81.0, alpha=0.75)


class Model(_Frozen):
    """Model parameters and the named options of MODEL.md."""

    R: Annotated[float, Field(ge=0, le=1)] = 0.2
    update: Literal["ordered", "parallel"] = "ordered"
    blocked_inflow: Literal["queue", "drop"] = "queue"
    overtaking_ban: bool = True
    ban_min_speed_km_h: Annotated[float, Field(ge=0)] = 54.0
    lane_change_conflict: Literal["overtaker_first", "returner_first"] = "overtaker_first"
    lane_drop_side: Literal["left"] = "left"
    plaza_keep_right: bool = False


class Period(_Frozen):
    """One period of the demand schedule: a constant total inflow (veh/h) for a duration."""

    duration_min: PositiveFloat
    inflow_veh_h: Annotated[float, Field(ge=0)]


class Demand(_Frozen):
    """The demand schedule, preceded by a warm-up at the first period's inflow.

    ``warmup`` is a number of steps or the paper's ``"10L"`` (ten times the road's cells).
    """

    warmup: int | Literal["10L"] = "10L"
    periods: Annotated[tuple[Period, ...], Field(min_length=1)]

    @model_validator(mode="after")
    def _warmup_non_negative(self) -> Demand:
        if isinstance(self.warmup, int) and self.warmup < 0:
            msg = f'warmup: must be a number of steps >= 0 or "10L", got {self.warmup}'
            raise ValueError(msg)
        return self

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

    @model_validator(mode="after")
    def _consistent(self) -> Topology:
        _check_sections(self)
        for kind, ramps in (("on_ramps", self.on_ramps), ("off_ramps", self.off_ramps)):
            _check_ramps(self, kind, ramps)
        _check_toll(self)
        _check_detectors(self)
        _check_demand(self)
        return self

    @model_validator(mode="after")
    def _events_fit(self) -> Topology:
        _events.check_events(self)  # after the road itself is known to be whole
        return self

    # -- derived figures ---------------------------------------------------------------
    @property
    def cells(self) -> int:
        """Road length in cells."""
        return _units.m_to_cell(self.road.length_m)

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
        slow_m_s = _units.km_h_to_m_s(self.vehicles.slow.vmax_km_h)
        seconds = SHORT_WARMUP_TRAVERSALS * self.road.length_m / slow_m_s
        return _units.s_to_steps(60.0 * math.ceil(seconds / 60.0))

    @property
    def toll_plaza(self) -> Section | None:
        """The toll plaza: the last section, one lane per booth; None without a toll."""
        return self.sections[-1] if self.toll is not None else None

    def sha256(self) -> str:
        """Hash of the validated content (stable across formatting and comments)."""
        return hashlib.sha256(self.model_dump_json().encode()).hexdigest()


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
        if _units.m_to_cell(section.end_m) - _units.m_to_cell(section.start_m) < 1:
            msg = f"sections[{i}]: shorter than one cell ({_units.CELL_M:g} m)"
            raise ValueError(msg)
        if section.speed_limit_km_h is not None and (
            _units.km_h_to_cells_per_step(section.speed_limit_km_h) < 1
        ):
            msg = (
                f"sections[{i}].speed_limit_km_h: {section.speed_limit_km_h:g} km/h is below "
                f"one cell per step ({_units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)


def _check_ramps(topo: Topology, kind: str, ramps: Iterable[Ramp]) -> None:
    seen: set[str] = set()
    for i, ramp in enumerate(ramps):
        entry = f"{kind}[{i}]"
        if ramp.id in seen:
            msg = f"{entry}.id: duplicate ramp id {ramp.id!r}"
            raise ValueError(msg)
        seen.add(ramp.id)
        end = ramp.position_m + ramp.length_m
        if end > topo.road.length_m + 1e-6:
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


def _check_toll(topo: Topology) -> None:
    if topo.toll is None:
        return
    last = topo.sections[-1]
    if topo.toll.booths != last.lanes:
        msg = (
            f"toll.booths: the toll has {topo.toll.booths} booth lanes but the last section "
            f"(the plaza) has {last.lanes} lanes; make the last section {topo.toll.booths} "
            "lanes wide"
        )
        raise ValueError(msg)
    per_booth = topo.toll.capacity_veh_h / topo.toll.booths
    if per_booth >= _units.veh_per_step_to_veh_h(1.0):
        msg = (
            f"toll.capacity_veh_h: {per_booth:g} veh/h per booth is more than one vehicle "
            "per step; a toll that cannot bind should be left out"
        )
        raise ValueError(msg)


def _check_detectors(topo: Topology) -> None:
    seen: set[str] = set()
    for i, detector in enumerate(topo.detectors):
        if detector.id in seen:
            msg = f"detectors[{i}].id: duplicate detector id {detector.id!r}"
            raise ValueError(msg)
        seen.add(detector.id)
        end = detector.position_m + topo.detector_length_m(detector)
        if end > topo.road.length_m + 1e-6:
            msg = (
                f"detectors[{i}].position_m: the detector ({detector.position_m:g} to "
                f"{end:g} m) is off the road (length {topo.road.length_m:g} m)"
            )
            raise ValueError(msg)


def _check_demand(topo: Topology) -> None:
    max_entry = _units.veh_per_step_to_veh_h(1.0) * topo.entry_lanes
    for i, period in enumerate(topo.demand.periods):
        if period.inflow_veh_h > max_entry:
            msg = (
                f"demand.periods[{i}].inflow_veh_h: {period.inflow_veh_h:g} veh/h is more "
                f"than the {topo.entry_lanes} entry lane(s) can take ({max_entry:g} veh/h)"
            )
            raise ValueError(msg)
        for ramp_i, ramp in enumerate(topo.on_ramps):
            if ramp.share * period.inflow_veh_h > _units.veh_per_step_to_veh_h(1.0):
                msg = (
                    f"on_ramps[{ramp_i}].share: {ramp.share:g} of {period.inflow_veh_h:g} "
                    "veh/h is more than one vehicle per step"
                )
                raise ValueError(msg)


# -- loading -------------------------------------------------------------------------------


def _format_loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.startswith(("function-", "tagged-union", "literal[", "int", "float")):
            continue
        else:
            out += f".{part}" if out else part
    return out


def _first_error(source: str, err: ValidationError) -> TopologyError:
    first = err.errors(include_url=False)[0]
    entry = _format_loc(tuple(first["loc"]))
    message = str(first["msg"])
    if first["type"] == "extra_forbidden":
        message = "unknown key; check its spelling against docs/topology.md"
    elif first["type"] == "missing":
        message = "required entry is missing"
    elif message.startswith("Value error, "):
        message = message.removeprefix("Value error, ")
        head, sep, rest = message.partition(": ")
        if sep and " " not in head:
            entry = f"{entry}.{head}" if entry else head
            message = rest
    elif "input" in first and not isinstance(first["input"], dict | list):
        message = f"{message} (got {first['input']!r})"
    return TopologyError(source, entry, message)


def topology_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Topology:
    """Validate a parsed topology mapping; ``source`` names it in errors."""
    try:
        return Topology.model_validate(data)
    except ValidationError as err:
        raise _first_error(source, err) from None


def read_topology_dict(path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The raw mapping of a topology file (or the packaged default) and its display name."""
    if path is None:
        text = resources.files("mchca.data").joinpath(DEFAULT_TOPOLOGY).read_text("utf-8")
        source = f"<default: {DEFAULT_TOPOLOGY}>"
    else:
        file = Path(path)
        source = str(file)
        try:
            text = file.read_text("utf-8")
        except FileNotFoundError:
            raise TopologyError(source, "", "no such file; check the path") from None
        except (IsADirectoryError, PermissionError, UnicodeDecodeError) as err:
            raise TopologyError(source, "", f"cannot read it ({err.__class__.__name__})") from None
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
    (or a known optional one) is an error.
    """
    result: dict[str, Any] = copy.deepcopy(dict(data))
    for key, raw in overrides.items():
        value = _parse_value(raw)
        parts = key.split(".")
        node: Any = result
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise TopologyError(source, key, f"--set: {where!r}: no such list entry")
                index = int(part)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if part not in node and not _is_known_field(parts[: depth + 1]):
                    raise TopologyError(
                        source, key, f"--set: unknown key {where!r}; see docs/topology.md"
                    )
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                raise TopologyError(source, key, f"--set: {where!r} is not a table or list")
    return result


def _is_known_field(parts: list[str]) -> bool:
    """Whether a dotted path names a field of the schema (for entries left to defaults)."""
    model: Any = Topology
    for part in parts:
        fields = getattr(model, "model_fields", None)
        if fields is None or part not in fields:
            return False
        annotation = fields[part].annotation
        model = _model_of(annotation)
    return True


def _model_of(annotation: object) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def _parse_value(raw: str) -> object:
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def load_topology(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None
) -> Topology:
    """Load and validate a topology file (the packaged default when ``path`` is None).

    ``overrides`` maps dotted keys to values, as the CLI's ``--set KEY=VALUE`` does.
    """
    data, source = read_topology_dict(path)
    if overrides:
        data = apply_overrides(data, overrides, source)
    return topology_from_dict(data, source)
