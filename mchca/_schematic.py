"""A schematic of the highway drawn from the topology file (the paper's lost Figure 1).

Traffic runs left to right; lanes are stacked with lane 0 (the rightmost) at the bottom,
so on-ramps join from below and off-ramps leave downwards. Each section is a block as tall
as its lanes, detectors are ticks above the road, the toll booth a bar at the end.

``python -m mchca._schematic [TOPOLOGY] [OUT.png]`` writes the layout figure
(default: the packaged topology to ``docs/mch_layout.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib as mpl

mpl.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, Rectangle

from mchca._topology import Topology, load_topology

LANE_HEIGHT = 1.0
"""Height of one lane in the drawing (axis units)."""

_ROAD_COLOUR = "#9aa0a6"
_LIMIT_COLOUR = "#f2c14e"
_ON_COLOUR = "#2a9d8f"
_OFF_COLOUR = "#e76f51"
_DETECTOR_COLOUR = "#264653"
_TOLL_COLOUR = "#b5179e"
_ZOOM_SHARE = 0.05
"""A final section shorter than this share of the road gets a zoomed panel."""


def draw_schematic(
    topology: Topology, ax: Axes, *, x_range_km: tuple[float, float] | None = None
) -> None:
    """Draw the road of ``topology`` on ``ax`` (x in km from the entrance).

    ``x_range_km`` restricts the view (labels are drawn only for what is inside it).
    """
    lo_km, hi_km = x_range_km if x_range_km is not None else (0.0, topology.road.length_m / 1e3)
    span_km = hi_km - lo_km
    visible = [
        s
        for s in topology.sections
        if min(s.end_m / 1e3, hi_km) - max(s.start_m / 1e3, lo_km) > 0.02 * span_km
    ]
    shown_lanes = max(s.lanes for s in visible) if visible else topology.max_lanes
    top = shown_lanes * LANE_HEIGHT

    def inside(position_m: float) -> bool:
        return lo_km <= position_m / 1e3 <= hi_km

    for section in topology.sections:
        start_km, end_km = section.start_m / 1e3, section.end_m / 1e3
        colour = _LIMIT_COLOUR if section.speed_limit_km_h is not None else _ROAD_COLOUR
        for lane in range(min(section.lanes, shown_lanes)):
            ax.add_patch(
                Rectangle(
                    (start_km, lane * LANE_HEIGHT),
                    end_km - start_km,
                    LANE_HEIGHT * 0.92,
                    facecolor=colour,
                    edgecolor="white",
                    linewidth=0.3,
                )
            )
        mid_km = (max(start_km, lo_km) + min(end_km, hi_km)) / 2
        if end_km > lo_km and start_km < hi_km and (end_km - start_km) > 0.06 * span_km:
            label = f"{section.name}\n{section.lanes} lanes"
            if section.speed_limit_km_h is not None:
                label += f", {section.speed_limit_km_h:g} km/h"
            ax.text(mid_km, -2.9, label, ha="center", va="top", fontsize=7)

    for ramp in topology.on_ramps:
        if inside(ramp.position_m):
            x = ramp.position_m / 1e3
            ax.add_patch(
                FancyArrowPatch(
                    (x - 0.012 * span_km, -1.3),
                    (x + ramp.length_m / 1e3, ramp.lane * LANE_HEIGHT + 0.1),
                    arrowstyle="-|>",
                    mutation_scale=9,
                    color=_ON_COLOUR,
                    linewidth=1.4,
                )
            )
            ax.text(
                x,
                -1.45,
                f"in: {ramp.id}\n{ramp.share:.0%}",
                color=_ON_COLOUR,
                ha="left",
                va="top",
                fontsize=6,
            )
    for ramp in topology.off_ramps:
        if inside(ramp.position_m):
            x = ramp.position_m / 1e3
            ax.add_patch(
                FancyArrowPatch(
                    (x, ramp.lane * LANE_HEIGHT + 0.1),
                    (x + ramp.length_m / 1e3 + 0.012 * span_km, -1.3),
                    arrowstyle="-|>",
                    mutation_scale=9,
                    color=_OFF_COLOUR,
                    linewidth=1.4,
                )
            )
            ax.text(
                x,
                -1.45,
                f"out: {ramp.id}\n{ramp.share:.1%}",
                color=_OFF_COLOUR,
                ha="right",
                va="top",
                fontsize=6,
            )

    for index, detector in enumerate(topology.detectors):
        if not inside(detector.position_m):
            continue
        x = detector.position_m / 1e3
        ax.plot([x, x], [0, top + 0.6], color=_DETECTOR_COLOUR, linewidth=0.8)
        lift = 0.8 + 0.75 * (index % 3)
        ax.text(
            x, top + lift, detector.id, ha="center", va="bottom", fontsize=7, color=_DETECTOR_COLOUR
        )

    if topology.toll is not None and inside(topology.road.length_m):
        end_km = topology.road.length_m / 1e3
        last_lanes = min(topology.sections[-1].lanes, shown_lanes)
        ax.add_patch(
            Rectangle(
                (end_km, 0), 0.006 * span_km, last_lanes * LANE_HEIGHT, facecolor=_TOLL_COLOUR
            )
        )
        ax.text(
            end_km + 0.008 * span_km,
            last_lanes * LANE_HEIGHT * 0.5,
            f"toll\n{topology.toll.booths} booths\n{topology.toll.capacity_veh_h:g} veh/h",
            ha="left",
            va="center",
            fontsize=7,
            color="white",
            fontweight="bold",
            bbox={"facecolor": _TOLL_COLOUR, "edgecolor": "none", "alpha": 0.85},
        )

    ax.set_xlim(lo_km, hi_km + 0.1 * span_km)
    ax.set_ylim(-4.4, top + 3.2)
    ax.set_yticks([(lane + 0.46) * LANE_HEIGHT for lane in range(shown_lanes)])
    ax.set_yticklabels([str(lane) for lane in range(shown_lanes)], fontsize=6)
    ax.set_ylabel("lane (0 = rightmost)")
    ax.set_xlabel("position from the entrance (km); traffic runs left to right")
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)


def schematic_figure(topology: Topology) -> Figure:
    """A figure of the whole road, plus a zoom on the last section when it is short."""
    length_km = topology.road.length_m / 1e3
    last = topology.sections[-1]
    zoom = len(topology.sections) > 1 and (last.end_m - last.start_m) < (
        _ZOOM_SHARE * topology.road.length_m
    )
    rows = 2 if zoom else 1
    height = 2.4 + 0.22 * topology.max_lanes
    fig, axes = plt.subplots(
        rows,
        1,
        figsize=(11, height * rows),
        squeeze=False,
        height_ratios=[1.0, 1.3][:rows] if zoom else None,
    )
    draw_schematic(topology, axes[0][0])
    axes[0][0].set_title(topology.road.name, fontsize=10)
    if zoom:
        window_km = max(3 * (last.end_m - last.start_m) / 1e3, 0.02 * length_km)
        lo_km = max(0.0, length_km - window_km)
        draw_schematic(topology, axes[1][0], x_range_km=(lo_km, length_km))
        axes[1][0].set_title(f"zoom: the last {window_km:g} km", fontsize=9)
    legend = [
        Rectangle((0, 0), 1, 1, facecolor=_ROAD_COLOUR, label="lane, no speed limit"),
        Rectangle((0, 0), 1, 1, facecolor=_LIMIT_COLOUR, label="lane with a speed limit"),
        Rectangle((0, 0), 1, 1, facecolor=_ON_COLOUR, label="on-ramp (share of inflow)"),
        Rectangle((0, 0), 1, 1, facecolor=_OFF_COLOUR, label="off-ramp (share of inflow)"),
        Rectangle((0, 0), 1, 1, facecolor=_DETECTOR_COLOUR, label="detector"),
    ]
    fig.legend(handles=legend, loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def write_layout_png(topology: Topology, path: Path) -> Path:
    """Write the schematic of ``topology`` as a PNG at ``path``."""
    fig = schematic_figure(topology)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m mchca._schematic [TOPOLOGY] [OUT.png]``."""
    args = sys.argv[1:] if argv is None else argv
    topology = load_topology(args[0] if args else None)
    out = Path(args[1]) if len(args) > 1 else Path("docs/mch_layout.png")
    sys.stdout.write(f"wrote {write_layout_png(topology, out)}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
