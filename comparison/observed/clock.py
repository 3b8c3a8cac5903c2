"""Clock time of observed data: minutes after midnight as ``HH:MM``, and clock time axes.

Observed sources keep the clock (``Source.clock_t0_min``); their tables and grids count
minutes from it. Every text and figure that shows a clock goes through here.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.ticker import FixedLocator, FuncFormatter

from mchca.units import MIN_PER_DAY, MIN_PER_H

if TYPE_CHECKING:
    from matplotlib.axes import Axes


_TICK_STEPS_MIN = (15.0, 30.0, 60.0, 120.0, 180.0, 240.0, 360.0)
"""Clock ticks fall on these steps (min), the smallest giving at most ``_MAX_TICKS``."""
_MAX_TICKS = 9


def clock_text(minutes: float) -> str:
    """Minutes after midnight as ``HH:MM`` (past midnight the next day's hours wrap)."""
    whole = round(minutes) % round(MIN_PER_DAY)
    hours, rest = divmod(whole, round(MIN_PER_H))
    return f"{hours:02d}:{rest:02d}"


def clock_time(t_min: float, t0_min: float | None) -> str:
    """``t_min`` (min from ``t0_min``) as the clock shows it; minutes if there is no clock."""
    if not math.isfinite(t_min):
        return "-"
    if t0_min is None:
        return f"{t_min:g}"
    return clock_text(t_min + t0_min)


def clock_axis(ax: Axes, t0_min: float) -> None:
    """Label a time axis (min from ``t0_min``) in clock time, on whole quarter or hours."""
    lo, hi = ax.get_xlim()
    span = max(hi - lo, 1.0)
    step = next((s for s in _TICK_STEPS_MIN if span / s <= _MAX_TICKS), _TICK_STEPS_MIN[-1])
    first = math.ceil((lo + t0_min) / step) * step - t0_min
    ax.xaxis.set_major_locator(FixedLocator(np.arange(first, hi + 1e-9, step).tolist()))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: clock_time(value, t0_min)))
    ax.set_xlabel("clock time (HH:MM)")
