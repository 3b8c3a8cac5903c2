"""When a detector interval, or a bin of the space-time grid, counts as jammed.

One rule for the whole distribution: the run's queue figures (:mod:`mchca.record.travel`)
and the comparison's jam onsets (``comparison``) both ask :func:`jammed_intervals` with a
:class:`JamCriteria`. An interval with no vehicle (NaN speed) counts as free by speed, and
NaN density as free by density. Defaults and reasons: docs/report.md, "Jams".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from mchca.errors import OptionError

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]

JamRule = Literal["speed", "density", "speed_or_density"]
JAM_RULES: tuple[JamRule, ...] = ("speed", "density", "speed_or_density")
"""The ways an interval can count as jammed (docs/report.md, "Jams")."""


@dataclass(frozen=True)
class JamCriteria:
    """When a detector interval counts as jammed (defaults and reasons in docs/report.md).

    ``rule``: ``speed`` (the default: mean speed below ``speed_below_km_h``), ``density``
    (density above ``density_above_veh_km_lane``, veh/km/lane) or ``speed_or_density``
    (either). ``min_intervals``: how many jammed intervals in a row make a jam's onset.
    """

    speed_below_km_h: float = 40.0
    density_above_veh_km_lane: float = 40.0
    min_intervals: int = 2
    rule: JamRule = "speed"

    def __post_init__(self) -> None:
        """Refuse criteria that cannot describe a jam."""
        if self.min_intervals < 1:
            msg = f"jam criteria: min_intervals must be >= 1, got {self.min_intervals}"
            raise OptionError(msg)
        if self.speed_below_km_h <= 0 or self.density_above_veh_km_lane <= 0:
            msg = "jam criteria: the speed and density thresholds must be positive"
            raise OptionError(msg)
        if self.rule not in JAM_RULES:
            msg = f"jam criteria: unknown rule {self.rule!r}; known ones: {', '.join(JAM_RULES)}"
            raise OptionError(msg)

    def describe(self) -> str:
        """One line for reports."""
        speed = f"speed < {self.speed_below_km_h:g} km/h"
        density = f"density > {self.density_above_veh_km_lane:g} veh/km/lane"
        test = {"speed": speed, "density": density, "speed_or_density": f"{speed} or {density}"}
        return f"{test[self.rule]} for at least {self.min_intervals} consecutive intervals"


def jammed_intervals(density: FloatArray, speed: FloatArray, criteria: JamCriteria) -> BoolArray:
    """Element-wise: is the interval jammed? (NaN speed = no vehicle = free by speed)."""
    slow = np.nan_to_num(speed, nan=np.inf) < criteria.speed_below_km_h
    dense = np.nan_to_num(density, nan=0.0) > criteria.density_above_veh_km_lane
    result: BoolArray = {"speed": slow, "density": dense, "speed_or_density": slow | dense}[
        criteria.rule
    ]
    return result
