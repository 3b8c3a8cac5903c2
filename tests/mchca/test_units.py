import math

from mchca import units


def test_paper_speeds_map_to_whole_cells():
    assert units.km_h_to_cells_per_step(135.0) == 5
    assert units.km_h_to_cells_per_step(81.0) == 3
    assert units.cells_per_step_to_km_h(5) == 135.0


def test_speed_limit_never_rounds_up():
    for km_h in (26.9, 53.9, 60.0, 100.0, 134.9):
        cells = units.km_h_to_cells_per_step(km_h)
        assert units.cells_per_step_to_km_h(cells) <= km_h


def test_positions_and_lengths_in_cells():
    assert units.m_to_cell(0.0) == 0
    assert units.m_to_cell(7.49) == 0
    assert units.m_to_cell(7.5) == 1
    assert units.m_to_cells(75.0) == 10
    assert units.cell_to_m(10) == 75.0


def test_flows_and_densities():
    assert math.isclose(units.veh_h_to_veh_per_step(3600.0), 1.0)
    assert math.isclose(units.veh_per_step_to_veh_h(0.5), 1800.0)
    assert math.isclose(units.veh_per_cell_to_veh_km(1.0), 1000.0 / 7.5)
    assert units.min_to_steps(5) == 300
