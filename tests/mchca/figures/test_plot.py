"""``mchca plot DIR``: the paper-style density figure and the space-time speed diagram."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from synthetic import queue_table, write_run_dir

from mchca import OptionError, load_topology
from mchca.cli.main import main
from mchca.figures.plots import (
    DENSITY_FIGURE,
    SPACETIME_FIGURE,
    density_figure,
    paper_detectors,
    plot_run,
    spacetime_figure,
)
from mchca.record.run import read_run

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    topology = load_topology()
    table = queue_table(
        {d.id: d.position_m for d in topology.detectors},
        bottleneck_m=63_400.0,
        onset_min=135.0,
        front_speed_km_h=12.0,
    )
    return write_run_dir(
        tmp_path_factory.mktemp("run") / "ca",
        table,
        source="ca",
        topology=topology.model_dump(mode="json"),
    )


def _labelled(fig: Figure) -> None:
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            assert ax.get_ylabel(), "colour bar without a label"
            continue
        assert "(" in ax.get_ylabel(), f"y axis without units: {ax.get_ylabel()!r}"
        if ax.get_xlabel():
            assert "(" in ax.get_xlabel()


@pytest.mark.slow
def test_plot_run_writes_both_figures(run_dir, tmp_path):
    written = plot_run(run_dir, detectors=["D1", "D10", "D15", "D17"], out_dir=tmp_path)
    assert [p.name for p in written] == [DENSITY_FIGURE, SPACETIME_FIGURE]
    for path in written:
        assert path.read_bytes()[:8] == PNG_SIGNATURE


def test_density_figure_has_one_panel_per_detector_and_the_inflow_axis(run_dir):
    record = read_run(run_dir)
    fig = density_figure({"ca": record.detectors}, ["D1", "D17"], record.topology())
    main_axes = [ax for ax in fig.axes if ax.get_ylabel() == "density (veh/km/lane)"]
    inflow_axes = [ax for ax in fig.axes if ax.get_ylabel() == "inflow (veh/h)"]
    assert len(main_axes) == len(inflow_axes) == 2
    assert main_axes[-1].get_xlabel() == "time since the first demand period (min)"
    _labelled(fig)


def test_spacetime_figures_share_one_colour_scale(run_dir):
    grid = read_run(run_dir).spacetime
    assert grid is not None
    fig = spacetime_figure({"ca": grid, "again": grid})
    meshes = [ax.collections[0] for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(meshes) == 2
    assert len({(m.norm.vmin, m.norm.vmax) for m in meshes}) == 1
    _labelled(fig)


def test_inflow_schedule_is_table_1():
    times, flows = load_topology().demand.schedule()
    assert list(times) == [0, 60, 75, 90, 150, 210, 240, 350]
    assert list(flows) == [2000, 2500, 3000, 3500, 3000, 2500, 2000]


def test_paper_detectors_fall_back_to_the_first_four():
    assert paper_detectors([f"D{i}" for i in range(1, 19)]) == ["D1", "D10", "D15", "D17"]
    assert paper_detectors(["D1", "D2", "D3", "D4", "D5"]) == ["D1", "D2", "D3", "D4"]


def test_unknown_detector_is_a_one_line_error(run_dir, tmp_path, capsys):
    with pytest.raises(OptionError, match="no detector D99"):
        plot_run(run_dir, detectors=["D99"], out_dir=tmp_path)
    assert main(["plot", str(tmp_path / "missing")]) == 2
    assert "not a run directory" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_plot_writes_into_the_run_directory(run_dir, capsys):
    assert main(["plot", str(run_dir), "--detectors", "D15,D17"]) == 0
    assert (run_dir / DENSITY_FIGURE).exists()
    assert "wrote" in capsys.readouterr().out
    assert np.isfinite(read_run(run_dir).detectors["density_veh_km_lane"]).all()
