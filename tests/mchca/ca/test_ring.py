"""Ring (periodic one-lane) dynamics against exact results and a reference update."""

import numpy as np
import pytest

from mchca import fundamental_diagram
from mchca.ca import kernel as _kernel
from mchca.ca.model import ModelParams
from mchca.ca.ring import ring_state


def nasch_vmax1_exact(rho: np.ndarray, R: float) -> np.ndarray:
    """Exact NaSch flow for vmax = 1 (parallel update): (1 - sqrt(1 - 4 p rho (1 - rho))) / 2."""
    return (1.0 - np.sqrt(1.0 - 4.0 * (1.0 - R) * rho * (1.0 - rho))) / 2.0


@pytest.mark.slow
@pytest.mark.parametrize("R", [0.2, 0.5])
def test_vmax1_flow_matches_the_exact_result(R):
    length = 2000
    table = fundamental_diagram(
        length=length,
        vmax=1,
        R=R,
        alpha=1.0,
        densities=[0.1, 0.3, 0.5, 0.7, 0.9],
        steps=4000,
        warmup=1000,
        seed=3,
    )
    exact = nasch_vmax1_exact(table["density"].to_numpy(), R)
    # statistical tolerance: 4 batch-means standard errors, plus the O(1/L) finite-ring bias
    tolerance = 4.0 * table["flow_stderr"].to_numpy() + 2.0 / length
    assert np.all(np.abs(table["flow"].to_numpy() - exact) < tolerance), (table, exact)


def test_deterministic_nasch_reaches_min_of_free_and_jammed_branch():
    densities = [0.04, 0.1, 0.25, 0.5, 0.8]
    table = fundamental_diagram(
        length=1000,
        vmax=5,
        R=0.0,
        alpha=1.0,
        densities=densities,
        steps=500,
        warmup=3000,
        seed=11,
    )
    rho = table["density"].to_numpy()
    np.testing.assert_allclose(table["flow"], np.minimum(5 * rho, 1 - rho), atol=1e-12)


def _reference_step(pos, vel, length, vmax, antic_row, parallel):
    """Pure-Python R = 0 step: downstream-first largest fixed point (ordered) or the
    parallel reading with its safety clamp; returns new pos, vel and the clamp count."""
    n = len(pos)
    gap = [(pos[(i + 1) % n] - pos[i] - 1) % length for i in range(n)]
    cap = [min(vel[i] + 1, vmax) for i in range(n)]
    if parallel:
        cap = [min(cap[i], gap[i] + antic_row[vel[(i + 1) % n]]) for i in range(n)]
    new = list(cap)
    changed = True
    while changed:  # iterate to the largest fixed point from the upper bound
        changed = False
        for i in range(n):
            vp = new[(i + 1) % n]
            bound = gap[i] + (vp if parallel else antic_row[vp])
            v = min(cap[i], bound)
            if v != new[i]:
                new[i] = v
                changed = True
    clamps = sum(1 for i in range(n) if parallel and new[i] < cap[i])
    return [(pos[i] + new[i]) % length for i in range(n)], new, clamps


@pytest.mark.parametrize("update", ["ordered", "parallel"])
@pytest.mark.parametrize("alpha", [0.0, 0.5, 0.75])
def test_kernel_matches_reference_update(update, alpha):
    length, vmax = 60, 5
    params = ModelParams(vmax=(vmax, vmax), alpha=(alpha, alpha), R=0.0, slow_share=0.0)
    antic = params.anticipation_table()
    rng = np.random.default_rng(5)
    pos, vel, typ = ring_state(length, 25, rng)
    vel[:] = rng.integers(0, vmax + 1, size=vel.size)
    ref_pos, ref_vel = list(pos), list(vel)
    counters = np.zeros(_kernel.N_COUNTERS, np.int64)
    mode = _kernel.UPDATE_ORDERED if update == "ordered" else _kernel.UPDATE_PARALLEL
    ref_clamps = 0
    stream = _kernel.seed_stream(rng)
    for _ in range(200):
        _kernel.ring_advance(
            pos, vel, np.array(params.vmax), antic, typ, length, 0.0, mode, 1, stream, counters
        )
        ref_pos, ref_vel, clamps = _reference_step(
            ref_pos, ref_vel, length, vmax, antic[0], update == "parallel"
        )
        ref_clamps += clamps
        assert list(pos) == ref_pos
        assert list(vel) == ref_vel
    assert counters[_kernel.CLAMPS] == ref_clamps


@pytest.mark.parametrize("alpha", [0.0, 0.25, 0.5, 0.75, 1.0])
@pytest.mark.parametrize("update", ["ordered", "parallel"])
def test_no_two_vehicles_in_one_cell_on_the_ring(alpha, update):
    length = 400
    params = ModelParams(vmax=(5, 3), alpha=(alpha, alpha), R=0.2, slow_share=0.0)
    antic = params.anticipation_table()
    rng = np.random.default_rng(int(alpha * 100) + 7)
    mode = _kernel.UPDATE_ORDERED if update == "ordered" else _kernel.UPDATE_PARALLEL
    for rho in (0.05, 0.2, 0.5, 0.9):
        pos, vel, typ = ring_state(length, int(rho * length), rng)
        typ[::5] = 1  # some slow vehicles
        counters = np.zeros(_kernel.N_COUNTERS, np.int64)
        stream = _kernel.seed_stream(rng)
        for _ in range(300):
            _kernel.ring_advance(
                pos, vel, np.array(params.vmax), antic, typ, length, 0.2, mode, 1, stream, counters
            )
            assert np.unique(pos).size == pos.size
            gaps = (np.roll(pos, -1) - pos - 1) % length
            assert gaps.sum() == length - pos.size  # cyclic order kept: nobody overtook


def test_parallel_clamp_bites_only_with_anticipation():
    kwargs = dict(
        length=500,
        vmax=5,
        R=0.2,
        densities=[0.3, 0.6],
        steps=1000,
        warmup=200,
        seed=2,
        update="parallel",
    )
    anticipating = fundamental_diagram(alpha=0.0, **kwargs)
    plain = fundamental_diagram(alpha=1.0, **kwargs)
    assert (anticipating["clamps"] > 0).all()
    assert (plain["clamps"] == 0).all()


def test_same_seed_same_diagram_other_seed_differs():
    kwargs = dict(
        length=300, vmax=5, R=0.2, alpha=0.75, densities=[0.2, 0.4], steps=400, warmup=100
    )
    a = fundamental_diagram(seed=9, **kwargs)
    b = fundamental_diagram(seed=9, **kwargs)
    c = fundamental_diagram(seed=10, **kwargs)
    assert a.equals(b)
    assert not a["flow"].equals(c["flow"])
