"""The reconstruction of observed data written alone: ``spacetime.npz`` and its figure."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from comparison.observed.clock import clock_axis
from mchca import SPACETIME_FILE, OptionError, publish_dir, spacetime_figure

if TYPE_CHECKING:
    from pathlib import Path

    from matplotlib.figure import Figure

    from comparison.observed.source import ObservedData
    from mchca import SpaceTime

FIGURE_FILE = "spacetime.png"
"""The reconstruction's figure, beside its ``spacetime.npz``."""


def reconstruction_figure(spacetime: SpaceTime, clock_t0_min: float | None, title: str) -> Figure:
    """The field's speed: km on the y axis, clock time (or minutes) on the x axis, km/h bar."""
    fig = spacetime_figure({title: spacetime})
    ax = fig.axes[0]
    ax.set_title(f"{title}: speed reconstructed by adaptive smoothing", fontsize=9)
    ax.set_ylabel("position along the road (km)")
    if clock_t0_min is None:
        ax.set_xlabel("time (min)")
        return fig
    clock_axis(ax, clock_t0_min)
    return fig


def write_reconstruction(data: ObservedData, out_dir: Path, *, replace: bool = False) -> Path:
    """Write ``spacetime.npz`` (a run's arrays) and ``spacetime.png`` into ``out_dir``, whole.

    Returns the path of ``spacetime.npz``; refused for a source of one station.
    """
    if data.spacetime is None:
        msg = f"{data.name}: one station only; a space-time field needs at least two"
        raise OptionError(msg)
    fig = reconstruction_figure(data.spacetime, data.clock_t0_min, data.name)
    with publish_dir(out_dir, replace=replace) as staging:
        # Typed loosely: numpy's stub types ``**kwds`` as if they held ``allow_pickle``.
        arrays: dict[str, Any] = dict(data.spacetime.arrays())
        np.savez_compressed(staging / SPACETIME_FILE, **arrays)
        fig.savefig(staging / FIGURE_FILE, dpi=110, bbox_inches="tight")
    return out_dir / SPACETIME_FILE
