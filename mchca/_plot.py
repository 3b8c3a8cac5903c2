"""Paper-style figures of finished runs (``mchca plot DIR``), shared with the paired report.

- density against time at chosen detectors, the inflow schedule on a right-hand axis (the
  paper's Figures 3 and 4);
- a space-time diagram of speed over the whole road (time across, position up).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import matplotlib as mpl

mpl.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.colors import Normalize

from mchca._errors import MchcaError, OptionError
from mchca._output import read_detectors_csv, staged_output_dir
from mchca._topology import Topology, topology_from_dict

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh
    from matplotlib.figure import Figure

FloatArray = npt.NDArray[np.float64]

SPEED_SCALE_KM_H = (0.0, 140.0)
"""Colour scale of every space-time speed diagram (km/h), so diagrams compare at a glance."""

PAPER_DETECTORS = ("D1", "D10", "D15", "D17")
"""The detectors of the paper's Figures 3 and 4 (the default of ``mchca plot``)."""

SPEED_CMAP = "RdYlGn"
DENSITY_FIGURE = "density_detectors.png"
SPACETIME_FIGURE = "spacetime_speed.png"
_SOURCE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


@dataclass(frozen=True)
class SpaceTime:
    """Speed (km/h) on a grid: ``speed_km_h[t, x]`` over interval starts and bin starts."""

    t_start_min: FloatArray
    position_m: FloatArray
    speed_km_h: FloatArray
    t_step_min: float
    bin_m: float


@dataclass(frozen=True)
class RunData:
    """What a run directory holds (``run`` is ``run.json``; absent parts are None)."""

    path: Path
    table: pd.DataFrame
    run: dict[str, Any] | None
    spacetime: SpaceTime | None
    topology: Topology | None


def source_colour(index: int) -> str:
    """Return a stable colour for the ``index``-th source of a figure."""
    return _SOURCE_COLOURS[index % len(_SOURCE_COLOURS)]


def read_run_dir(run_dir: Path) -> RunData:
    """Read ``detectors.csv`` (required), ``run.json`` and ``spacetime.npz`` of a run."""
    if not run_dir.is_dir():
        msg = f"{run_dir}: not a run directory (expected detectors.csv and run.json inside)"
        raise OptionError(msg)
    table = read_detectors_csv(run_dir / "detectors.csv")
    run: dict[str, Any] | None = None
    run_json = run_dir / "run.json"
    if run_json.exists():
        try:
            run = json.loads(run_json.read_text("utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            msg = f"{run_json}: not valid JSON ({err})"
            raise OptionError(msg) from None
    topology = None
    if run is not None and isinstance(run.get("topology"), dict):
        try:
            topology = topology_from_dict(run["topology"], str(run_json))
        except MchcaError:
            topology = None
    spacetime = _read_spacetime(run_dir / "spacetime.npz")
    return RunData(run_dir, table, run, spacetime, topology)


def _read_spacetime(path: Path) -> SpaceTime | None:
    if not path.exists():
        return None
    try:
        with np.load(path) as data:
            t = np.asarray(data["t_start_min"], dtype=float)
            x = np.asarray(data["position_m"], dtype=float)
            speed = np.asarray(data["speed_km_h"], dtype=float)
    except (OSError, KeyError, ValueError) as err:
        msg = f"{path}: not a space-time file ({err})"
        raise OptionError(msg) from None
    if speed.shape != (t.size, x.size):
        msg = f"{path}: speed_km_h has shape {speed.shape}, expected ({t.size}, {x.size})"
        raise OptionError(msg)
    return SpaceTime(t, x, speed, _step(t, 1.0), _step(x, 100.0))


def _step(values: FloatArray, default: float) -> float:
    return float(np.median(np.diff(values))) if values.size > 1 else default


def spacetime_from_detectors(table: pd.DataFrame) -> SpaceTime:
    """Build a coarse space-time grid from a detector table (one row per detector)."""
    pivot = table.pivot_table(
        index="t_start_min", columns="position_m", values="speed_km_h", dropna=False
    )
    t = pivot.index.to_numpy(dtype=float)
    x = pivot.columns.to_numpy(dtype=float)
    return SpaceTime(t, x, pivot.to_numpy(dtype=float), _step(t, 5.0), _step(x, 1000.0))


def paper_detectors(detectors: Sequence[str]) -> list[str]:
    """Return D1, D10, D15, D17 if the run has them all, else its first four detectors."""
    if all(d in detectors for d in PAPER_DETECTORS):
        return list(PAPER_DETECTORS)
    return list(detectors[:4])


def inflow_schedule(topology: Topology) -> tuple[FloatArray, FloatArray]:
    """Step-function vertices of the road's total inflow (min, veh/h) from time 0."""
    times = [0.0]
    flows: list[float] = []
    for period in topology.demand.periods:
        flows.append(period.inflow_veh_h)
        times.append(times[-1] + period.duration_min)
    return np.asarray(times, dtype=float), np.asarray(flows, dtype=float)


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
        times, flows = inflow_schedule(topology)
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
    fig, axes = plt.subplots(
        len(detectors), 1, figsize=(9, 2.4 * len(detectors) + 0.6), sharex=True, squeeze=False
    )
    for ax, detector in zip(axes[:, 0], detectors, strict=True):
        draw_density_panel(ax, tables, detector, topology)
    axes[-1, 0].set_xlabel("time since the first demand period (min)")
    fig.suptitle("Local density (5-min averages) and the inflow schedule", fontsize=10)
    fig.tight_layout()
    return fig


def draw_spacetime(ax: Axes, spacetime: SpaceTime, norm: Normalize, title: str) -> QuadMesh:
    """Draw a space-time speed diagram; returns the mesh (for a shared colour bar)."""
    t_edges = np.append(spacetime.t_start_min, spacetime.t_start_min[-1] + spacetime.t_step_min)
    x_edges = np.append(spacetime.position_m, spacetime.position_m[-1] + spacetime.bin_m) / 1e3
    cmap = plt.get_cmap(SPEED_CMAP).with_extremes(bad="#f0f0f0")
    masked = np.ma.masked_invalid(spacetime.speed_km_h.T)
    mesh = ax.pcolormesh(
        t_edges, x_edges, masked, cmap=cmap, norm=norm, shading="flat", rasterized=True
    )
    ax.set_xlabel("time since the first demand period (min)")
    ax.set_ylabel("position from the entrance (km)")
    ax.set_title(title, fontsize=9)
    return mesh


def spacetime_figure(spacetimes: Mapping[str, SpaceTime]) -> Figure:
    """Space-time speed diagrams side by side on one colour scale (km/h)."""
    count = max(len(spacetimes), 1)
    fig, axes = plt.subplots(1, count, figsize=(5.2 * count + 1.2, 4.6), squeeze=False, sharey=True)
    norm = Normalize(*SPEED_SCALE_KM_H)
    mesh = None
    for ax, (name, spacetime) in zip(axes[0], spacetimes.items(), strict=False):
        mesh = draw_spacetime(ax, spacetime, norm, f"{name}: speed")
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes[0]), fraction=0.03, pad=0.02)
        bar.set_label("speed (km/h); grey = no vehicle")
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Save ``fig`` as a PNG and close it."""
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_run(run_dir: Path, *, detectors: list[str], out_dir: Path | None) -> list[Path]:
    """Write the density and space-time figures of a run directory; returns the PNGs."""
    data = read_run_dir(run_dir)
    known = list(dict.fromkeys(data.table["detector"].astype(str)))
    if tuple(detectors) == PAPER_DETECTORS:
        detectors = paper_detectors(known)
    unknown = [d for d in detectors if d not in known]
    if unknown:
        msg = (
            f"{run_dir / 'detectors.csv'}: no detector {', '.join(unknown)}; "
            f"it has {', '.join(known)}"
        )
        raise OptionError(msg)
    if not detectors:
        msg = "--detectors: name at least one detector, e.g. D1,D10"
        raise OptionError(msg)
    target = out_dir if out_dir is not None else run_dir
    name = str((data.run or {}).get("source", run_dir.name))
    spacetime = data.spacetime or spacetime_from_detectors(data.table)
    with staged_output_dir(target) as staging:
        save_figure(
            density_figure({name: data.table}, detectors, data.topology), staging / DENSITY_FIGURE
        )
        save_figure(spacetime_figure({name: spacetime}), staging / SPACETIME_FIGURE)
    return [target / DENSITY_FIGURE, target / SPACETIME_FIGURE]
