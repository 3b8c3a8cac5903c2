"""Paper-style figures of finished runs (``mchca plot DIR``), shared with the paired report.

Figures are built with matplotlib's object API (no pyplot), so importing this module never
changes a notebook's backend.

- density against time at chosen detectors, the inflow schedule on a right-hand axis (the
  paper's Figures 3 and 4);
- a space-time diagram of speed over the whole road (time across, position up).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib as mpl
import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from mchca.errors import OptionError
from mchca.figures.boxes import EventBox, event_boxes
from mchca.record.run import SpaceTime, read_run
from mchca.record.staging import staged_files

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh

    from mchca.topology.schema import Topology

SPEED_SCALE_KM_H = (0.0, 140.0)
"""Colour scale of every space-time speed diagram (km/h), so diagrams compare at a glance."""

PAPER_DETECTORS = ("D1", "D10", "D15", "D17")
"""The detectors of the paper's Figures 3 and 4 (the default of ``mchca plot``)."""

SPEED_CMAP = "RdYlGn"
DENSITY_FIGURE = "density_detectors.png"
SPACETIME_FIGURE = "spacetime_speed.png"
_SOURCE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


def source_colour(index: int) -> str:
    """Return a stable colour for the ``index``-th source of a figure."""
    return _SOURCE_COLOURS[index % len(_SOURCE_COLOURS)]


def paper_detectors(detectors: Sequence[str]) -> list[str]:
    """Return D1, D10, D15, D17 if the run has them all, else its first four detectors."""
    if all(d in detectors for d in PAPER_DETECTORS):
        return list(PAPER_DETECTORS)
    return list(detectors[:4])


def draw_density_panel(
    ax: Axes,
    tables: Mapping[str, pd.DataFrame],
    detector: str,
    topology: Topology | None,
) -> None:
    """Density against time at one detector for each source, inflow on a right-hand axis."""
    for index, (name, table) in enumerate(tables.items()):
        rows = table[table["detector"] == detector].sort_values("t_start_min")
        t_mid = (rows["t_start_min"] + rows["t_end_min"]).to_numpy(dtype=float) / 2
        ax.plot(
            t_mid,
            rows["density_veh_km_lane"].to_numpy(dtype=float),
            marker=".",
            markersize=3,
            linewidth=1.0,
            color=source_colour(index),
            label=name,
        )
    position = _detector_position(tables, detector)
    where = f" at {position / 1e3:.1f} km" if position is not None else ""
    ax.set_title(f"{detector}{where}", fontsize=9, loc="left")
    ax.set_ylabel("density (veh/km/lane)")
    ax.set_ylim(bottom=0)
    ax.grid(visible=True, alpha=0.3)
    if topology is not None:
        times, flows = topology.demand.schedule()
        right = ax.twinx()
        right.stairs(flows, times, color="black", linewidth=2.2, label="inflow (entrance)")
        right.set_ylabel("inflow (veh/h)")
        right.set_ylim(0, max(float(flows.max()) * 1.15, 1.0))
        handles, labels = ax.get_legend_handles_labels()
        handles2, labels2 = right.get_legend_handles_labels()
        ax.legend(handles + handles2, labels + labels2, fontsize=7, loc="upper left")
    else:
        ax.legend(fontsize=7, loc="upper left")


def _detector_position(tables: Mapping[str, pd.DataFrame], detector: str) -> float | None:
    for table in tables.values():
        rows = table.loc[table["detector"] == detector, "position_m"]
        if not rows.empty:
            return float(rows.iloc[0])
    return None


def density_figure(
    tables: Mapping[str, pd.DataFrame], detectors: Sequence[str], topology: Topology | None
) -> Figure:
    """One panel per detector, stacked, sharing the time axis (min)."""
    fig = Figure(figsize=(9, 2.4 * len(detectors) + 0.6))
    axes = fig.subplots(len(detectors), 1, sharex=True, squeeze=False)
    for ax, detector in zip(axes[:, 0], detectors, strict=True):
        draw_density_panel(ax, tables, detector, topology)
    axes[-1, 0].set_xlabel("time since the first demand period (min)")
    fig.suptitle("Local density (5-min averages) and the inflow schedule", fontsize=10)
    fig.tight_layout()
    return fig


def draw_spacetime(
    ax: Axes,
    spacetime: SpaceTime,
    norm: Normalize,
    title: str,
    events: Sequence[EventBox] = (),
) -> QuadMesh:
    """Draw a space-time speed diagram, a dashed box per event; returns the mesh."""
    t_edges = np.append(spacetime.t_start_min, spacetime.t_start_min[-1] + spacetime.t_step_min)
    x_edges = np.append(spacetime.position_m, spacetime.position_m[-1] + spacetime.bin_m) / 1e3
    cmap = mpl.colormaps[SPEED_CMAP].with_extremes(bad="#f0f0f0")
    masked = np.ma.masked_invalid(spacetime.speed_km_h.T)
    mesh = ax.pcolormesh(
        t_edges, x_edges, masked, cmap=cmap, norm=norm, shading="flat", rasterized=True
    )
    for box in events:
        ax.add_patch(
            Rectangle(
                (box.start_min, box.from_m / 1e3),
                box.end_min - box.start_min,
                max(box.to_m - box.from_m, 0.004 * (x_edges[-1] - x_edges[0]) * 1e3) / 1e3,
                fill=False,
                edgecolor="black",
                linestyle="--",
                linewidth=1.0,
            )
        )
        ax.annotate(box.label, (box.end_min, box.to_m / 1e3), fontsize=6, va="bottom")
    ax.set_xlabel("time since the first demand period (min)")
    ax.set_ylabel("position from the entrance (km)")
    ax.set_title(title, fontsize=9)
    return mesh


def spacetime_figure(
    spacetimes: Mapping[str, SpaceTime], events: Sequence[EventBox] = ()
) -> Figure:
    """Space-time speed diagrams side by side on one colour scale (km/h), events boxed."""
    count = max(len(spacetimes), 1)
    fig = Figure(figsize=(5.2 * count + 1.2, 4.6))
    axes = fig.subplots(1, count, squeeze=False, sharey=True)
    norm = Normalize(*SPEED_SCALE_KM_H)
    mesh = None
    for ax, (name, spacetime) in zip(axes[0], spacetimes.items(), strict=False):
        mesh = draw_spacetime(ax, spacetime, norm, f"{name}: speed", events)
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes[0]), fraction=0.03, pad=0.02)
        bar.set_label("speed (km/h); grey = no vehicle")
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Save ``fig`` as a PNG (no pyplot: a notebook's backend and figures are untouched)."""
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def plot_run(run_dir: Path, *, detectors: list[str], out_dir: Path | None) -> list[Path]:
    """Write the density and space-time figures of a run directory; returns the PNGs.

    ``detectors`` empty: the paper's D1, D10, D15, D17 where the run has them, else its
    first four.
    """
    record = read_run(run_dir)
    known = list(dict.fromkeys(record.detectors["detector"].astype(str)))
    detectors = detectors or paper_detectors(known)
    unknown = [d for d in detectors if d not in known]
    if unknown:
        msg = (
            f"{run_dir / 'detectors.csv'}: no detector {', '.join(unknown)}; "
            f"it has {', '.join(known)}"
        )
        raise OptionError(msg)
    target = out_dir if out_dir is not None else run_dir
    name = record.metadata.source
    spacetime = record.spacetime or SpaceTime.from_detectors(record.detectors)
    density = density_figure({name: record.detectors}, detectors, record.topology())
    with staged_files(target) as staging:
        save_figure(density, staging / DENSITY_FIGURE)
        boxes = event_boxes(record.topology())
        save_figure(spacetime_figure({name: spacetime}, boxes), staging / SPACETIME_FIGURE)
    return [target / DENSITY_FIGURE, target / SPACETIME_FIGURE]
