"""The highway schematic is drawn from the topology file."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pytest

from mchca import load_topology
from mchca.figures.schematic import draw_schematic, main, schematic_figure, write_layout_png
from mchca.topology.load import packaged_topology_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


@pytest.mark.slow
def test_default_schematic_shows_every_detector_ramp_and_the_toll():
    topology = load_topology()
    fig = schematic_figure(topology)
    texts = " ".join(_texts(fig))
    for detector in topology.detectors:
        assert detector.id in _texts(fig)
    for ramp in (*topology.on_ramps, *topology.off_ramps):
        assert ramp.id in texts
    assert "14 booths" in texts
    assert len(fig.axes) == 2  # the whole road and a zoom on the short toll plaza
    for ax in fig.axes:
        assert ax.get_xlabel().startswith("position from the entrance (km)")


def test_lanes_are_drawn_per_section():
    topology = load_topology(packaged_topology_path("example_toll.toml"))
    fig, ax = plt.subplots()
    draw_schematic(topology, ax)
    lanes = sum(s.lanes for s in topology.sections)
    toll_bar = 1
    assert len(ax.patches) == lanes + toll_bar
    plt.close(fig)


@pytest.mark.slow
def test_layout_png_is_written(tmp_path):
    path = write_layout_png(load_topology(), tmp_path / "layout.png")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert main([str(packaged_topology_path("example_toll.toml")), str(tmp_path / "e.png")]) == 0
    assert (tmp_path / "e.png").exists()
