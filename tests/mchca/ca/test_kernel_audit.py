"""A step-by-step audit of the open road through the public API: every rule of docs/model.md.

Each step, :meth:`Simulation.vehicles` before and after ``advance(1)`` must be explained by
the rules as the docs state them, recomputed here independently of the kernel:

* lane changes (sub-step 1): each vehicle's new lane is the one the incentive and safety
  rules give on the snapshot (pass left when braked, else return right when both gaps
  give three steps of headway, target cell empty and on an existing lane, follower on the
  target lane not made to brake, conflicts to ``lane_change_conflict``'s side, no return
  right in the plaza);
* speeds and moves (sub-step 2): the new speed is R1-R4's with or without dawdling,
  capped by lane ends and the overtaking ban, and equals the cells moved;
* cells: no two vehicles in one cell, none on a missing lane or lane end, nobody passes
  another in its own lane;
* the overtaking ban: nobody ends a step ahead of a vehicle that was at or ahead of it on
  the lane to its left and moves at ``ban_min_speed`` or more.

Steps in which a ramp acted (it changes the snapshot sub-step 1 sees) are checked for
cells, moves and the ban only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from mchca import ModelParams, RoadLayout, Simulation

FAR = 1 << 40


@dataclass
class Snapshot:
    """The road's vehicles by id (sorted), as :meth:`Simulation.vehicles` gives them."""

    id: np.ndarray
    lane: np.ndarray
    x: np.ndarray
    v: np.ndarray
    type: np.ndarray

    @classmethod
    def of(cls, sim: Simulation) -> Snapshot:
        veh = sim.vehicles()
        order = np.argsort(veh["id"])
        return cls(**{k: veh[k][order] for k in ("id", "lane", "x", "v", "type")})


class _Lanes:
    """A snapshot's vehicles per lane, upstream first, for neighbour look-ups."""

    def __init__(self, s: Snapshot, lanes: int) -> None:
        self.s = s
        self.by_lane = []
        for lane in range(lanes):
            here = np.flatnonzero(s.lane == lane)
            self.by_lane.append(here[np.argsort(s.x[here])])
        self.xs = [s.x[idx] for idx in self.by_lane]

    def ahead(self, lane: int, x: int, *, strict: bool) -> tuple[int, int] | None:
        """(cell, speed) of the nearest vehicle ahead of x (at or ahead unless strict)."""
        k = np.searchsorted(self.xs[lane], x, side="right" if strict else "left")
        if k == self.xs[lane].size:
            return None
        i = self.by_lane[lane][k]
        return int(self.s.x[i]), int(self.s.v[i])

    def behind(self, lane: int, x: int) -> int | None:
        """Snapshot index of the nearest vehicle behind x."""
        k = np.searchsorted(self.xs[lane], x, side="left") - 1
        return None if k < 0 else int(self.by_lane[lane][k])


class Auditor:
    """The documented rules, applied to one step's before/after snapshots."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        layout = sim.layout
        self.cells = layout.cells
        self.lanes = layout.lanes
        self.lane_ok = layout.lane_ok()
        self.obstacle = layout.obstacle_next()
        self.exit_lane = layout.exit_lanes()
        self.keep = np.zeros(self.cells, np.int64) if layout.keep_lane is None else layout.keep_lane
        self.vlimit = layout.vlimit
        p = sim.params
        self.antic = p.anticipation_table()
        self.vmax = np.array(p.vmax)
        self.R = p.R
        self.parallel = p.update == "parallel"
        self.ban = p.overtaking_ban
        self.ban_min = p.ban_min_speed
        self.overtaker_first = p.lane_change_conflict == "overtaker_first"
        self.checked = {"lane decisions": 0, "speeds": 0, "ban candidates": 0}

    # -- sub-step 1 ----------------------------------------------------------------------
    def _ds(self, lane: int, x: int, t: int, ahead: tuple[int, int] | None) -> int:
        """Safe distance ahead of cell x on lane: gap plus the leader's anticipated move."""
        if ahead is None:
            d = FAR if self.exit_lane[lane] == 1 else self.cells - x - 1
        else:
            d = ahead[0] - x - 1 + int(self.antic[t, ahead[1]])
        return int(min(d, self.obstacle[lane, x + 1] - x - 1))

    def expected_lanes(self, s: Snapshot) -> np.ndarray:
        """Every vehicle's lane after sub-step 1 on snapshot ``s`` (docs/model.md)."""
        road = _Lanes(s, self.lanes)
        target = s.lane.copy()
        for i in range(s.id.size):
            lane, x, v, t = int(s.lane[i]), int(s.x[i]), int(s.v[i]), int(s.type[i])
            ds_own = self._ds(lane, x, t, road.ahead(lane, x, strict=True))
            if v > ds_own and self._may_enter(road, i, lane + 1, v):
                target[i] = lane + 1
            elif (
                self.keep[x] == 0
                and (v == 0 or ds_own >= 3 * v or v > ds_own)
                and self._may_enter(road, i, lane - 1, 3 * v)
            ):
                target[i] = lane - 1
        self._resolve_conflicts(s, target)
        self.checked["lane decisions"] += s.id.size
        return target

    def _may_enter(self, road: _Lanes, i: int, other: int, needed: int) -> bool:
        """Target cell empty on an existing lane, gap ahead >= needed, follower unbraked."""
        s = road.s
        x, v, t = int(s.x[i]), int(s.v[i]), int(s.type[i])
        if other < 0 or other >= self.lanes or self.lane_ok[other, x] == 0:
            return False
        occupant = road.ahead(other, x, strict=False)
        if occupant is not None and occupant[0] == x:
            return False
        if v > 0 and self._ds(other, x, t, road.ahead(other, x, strict=True)) < needed:
            return False
        f = road.behind(other, x)
        return f is None or (x - int(s.x[f]) - 1 + int(self.antic[s.type[f], v]) >= int(s.v[f]))

    def _resolve_conflicts(self, s: Snapshot, target: np.ndarray) -> None:
        """One cell wanted from both sides: one of the two stays (lane_change_conflict)."""
        wanted: dict[tuple[int, int], int] = {}
        for i in np.flatnonzero(target != s.lane):
            key = (int(target[i]), int(s.x[i]))
            if key in wanted:
                j = wanted[key]
                mover_left = i if target[i] > s.lane[i] else j
                mover_right = j if mover_left == i else i
                stays = mover_right if self.overtaker_first else mover_left
                target[stays] = s.lane[stays]
            wanted[key] = int(i)

    # -- the whole step ------------------------------------------------------------------
    def step(self, q_in: float, q_on: np.ndarray | None, q_off: np.ndarray | None) -> None:
        sim = self.sim
        before = Snapshot.of(sim)
        exited0 = sim.counter("EXITED_END")
        ramps0 = sim.counter("EXITED_RAMPS") + sim.counter("INSERTED_RAMPS")
        sim.advance(1, q_in=q_in, q_on=q_on, q_off=q_off)
        after = Snapshot.of(sim)
        ramp_acted = sim.counter("EXITED_RAMPS") + sim.counter("INSERTED_RAMPS") > ramps0
        self.check_cells(after)
        _, ib, ia = np.intersect1d(before.id, after.id, return_indices=True)
        x0, v_new = before.x[ib], after.v[ia]
        lane = after.lane[ia]
        assert np.array_equal(after.x[ia] - x0, v_new), "a speed is not the cells moved"
        assert np.all(np.abs(lane - before.lane[ib]) <= 1), "changed more than one lane"
        assert np.all((v_new >= 0) & (v_new <= self.vmax[after.type[ia]]))
        self.check_ban(x0, after.x[ia], v_new, lane)
        if ramp_acted:
            return
        gone = np.setdiff1d(np.arange(before.id.size), ib)
        assert gone.size == sim.counter("EXITED_END") - exited0, "a vehicle vanished"
        moving_lane = self.expected_lanes(before)
        assert np.array_equal(moving_lane[ib], lane), "a lane change broke the rules"
        self.check_speeds(before, after, ib, ia, moving_lane)

    def check_cells(self, s: Snapshot) -> None:
        assert np.all((s.x >= 0) & (s.x < self.cells))
        key = s.lane * self.cells + s.x
        assert np.unique(key).size == key.size, "two vehicles share a cell"
        assert np.all(self.lane_ok[s.lane, s.x] == 1), "a vehicle on a missing lane or lane end"

    def check_ban(self, x0: np.ndarray, x1: np.ndarray, v1: np.ndarray, lane: np.ndarray) -> None:
        """Nobody passes on the right a vehicle at or ahead on the left moving >= ban_min."""
        for low in range(self.lanes - 1):
            mine = np.flatnonzero(lane == low)
            fast_left = np.flatnonzero((lane == low + 1) & (v1 >= self.ban_min))
            if mine.size == 0 or fast_left.size == 0:
                continue
            was_ahead = x0[fast_left][None, :] >= x0[mine][:, None]
            passed = x1[mine][:, None] > x1[fast_left][None, :]
            self.checked["ban candidates"] += int(was_ahead.sum())
            if self.ban:
                assert not np.any(was_ahead & passed), "passed on the right despite the ban"

    def check_speeds(
        self,
        before: Snapshot,
        after: Snapshot,
        ib: np.ndarray,
        ia: np.ndarray,
        moving_lane: np.ndarray,
    ) -> None:
        """R1-R4 (and the ban) for every vehicle that stayed on the road."""
        # the movement sub-step's vehicles: the snapshot's (in their new lanes), plus
        # those that entered from the mini-system (start = end minus the cells moved)
        new_v = np.full(before.id.size, -1, np.int64)  # -1: left the road this step
        new_v[ib] = after.v[ia]
        entered = np.setdiff1d(np.arange(after.id.size), ia)
        m_lane = np.concatenate([moving_lane, after.lane[entered]])
        m_x = np.concatenate([before.x, after.x[entered] - after.v[entered]])
        m_v_old = np.concatenate([before.v, np.full(entered.size, -1, np.int64)])
        m_v_new = np.concatenate([new_v, after.v[entered]])
        for i in range(before.id.size):
            if new_v[i] < 0:
                continue
            lane, x, v, t = (
                int(moving_lane[i]),
                int(before.x[i]),
                int(before.v[i]),
                int(before.type[i]),
            )
            u = min(v + 1, int(self.vmax[t]), int(self.vlimit[x]))
            options = {u, max(u - 1, 0)}
            cap, exact = self._speed_cap(lane, x, t, m_lane, m_x, m_v_old, m_v_new)
            allowed = sorted({min(o, cap) for o in options})
            if exact:
                assert int(new_v[i]) in allowed, (
                    f"vehicle {before.id[i]} lane {lane} cell {x}: speed {new_v[i]}, "
                    f"rules allow {allowed}"
                )
            else:
                assert int(new_v[i]) <= max(allowed), f"vehicle {before.id[i]} too fast"
            self.checked["speeds"] += 1

    def _speed_cap(
        self,
        lane: int,
        x: int,
        t: int,
        m_lane: np.ndarray,
        m_x: np.ndarray,
        m_v_old: np.ndarray,
        m_v_new: np.ndarray,
    ) -> tuple[int, bool]:
        """R3's cap with lane ends and the ban; False where the step left it unknown."""
        same = np.flatnonzero((m_lane == lane) & (m_x > x))
        cap = int(self.obstacle[lane, x + 1] - x - 1)
        exact = True  # False where the step left a bound unknown: then only v <= cap
        if same.size:
            p = same[np.argmin(m_x[same])]
            d = int(m_x[p]) - x - 1
            if self.parallel:
                cap = min(cap, d + int(self.antic[t, m_v_old[p]]))
            if m_v_new[p] < 0:  # the predecessor left through the end
                exact = False
            elif self.parallel:
                cap = min(cap, d + int(m_v_new[p]))
            else:
                cap = min(cap, d + int(self.antic[t, m_v_new[p]]))
        elif self.exit_lane[lane] == 0:
            cap = min(cap, self.cells - x - 1)
        else:
            exact = False  # a free or a blocked boundary cell: either is possible
            cap = min(cap, self.cells - x - 1 + int(self.sim.q_out[lane] == 0.0) * FAR)
        if self.ban and lane + 1 < self.lanes:
            left = np.flatnonzero((m_lane == lane + 1) & (m_x >= x) & (m_v_new >= self.ban_min))
            if left.size:
                cap = min(cap, int((m_x[left] + m_v_new[left]).min()) - x)
        return cap, exact


@st.composite
def roads(draw: st.DrawFn) -> tuple[RoadLayout, ModelParams, float, float, bool]:
    """A short road: sections of 1-3 lanes (drops and widenings), limits, ramps, a toll."""
    sections = draw(
        st.lists(
            st.tuples(st.integers(1, 3), st.integers(20, 70), st.sampled_from([99, 99, 2, 3])),
            min_size=1,
            max_size=4,
        )
    )
    lane_count = np.concatenate([np.full(c, n, np.int64) for n, c, _ in sections])
    vlimit = np.concatenate([np.full(c, lim, np.int64) for _, c, lim in sections])
    cells = lane_count.size
    ramps = draw(st.booleans())
    on_ramps = np.array([[0, cells // 3, cells // 3 + 10]]) if ramps else np.zeros((0, 3), int)
    off_ramps = np.array([[0, cells // 2, cells // 2 + 10]]) if ramps else np.zeros((0, 3), int)
    keep = np.zeros(cells, np.int64)
    keep[cells - draw(st.integers(0, 30)) :] = 1
    layout = RoadLayout(
        cells=cells,
        lane_count=lane_count,
        vlimit=vlimit,
        on_ramps=on_ramps,
        off_ramps=off_ramps,
        keep_lane=keep,
    )
    params = ModelParams(
        vmax=(5, 3),
        alpha=(draw(st.sampled_from([0.75, 0.5, 0.9])), 0.75),
        R=draw(st.sampled_from([0.2, 0.5])),
        slow_share=draw(st.sampled_from([0.2, 0.6])),
        update=draw(st.sampled_from(["ordered", "ordered", "parallel"])),
        blocked_inflow=draw(st.sampled_from(["queue", "drop"])),
        overtaking_ban=draw(st.sampled_from([True, True, False])),
        lane_change_conflict=draw(st.sampled_from(["overtaker_first", "returner_first"])),
    )
    return layout, params, draw(st.floats(0.1, 0.9)), draw(st.floats(0.0, 0.7)), ramps


@pytest.mark.slow
@settings(
    max_examples=20,
    deadline=None,
    derandomize=True,
    database=None,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a failure reports as found
    suppress_health_check=[HealthCheck.too_slow],
)
@given(road=roads(), seed=st.integers(0, 2**31))
def test_every_step_follows_the_documented_rules(road, seed):
    layout, params, q_in, q_out, ramps = road
    sim = Simulation(layout, params, seed, q_out=q_out)
    audit = Auditor(sim)
    q_on = np.array([0.1]) if ramps else None
    q_off = np.array([0.05]) if ramps else None
    for _ in range(150):
        audit.step(q_in, q_on, q_off)
    assert audit.checked["lane decisions"] > 0
    assert audit.checked["speeds"] > 0


def test_the_ban_holds_behind_a_slow_left_neighbour():
    """A slow vehicle beside me on the left must not hide a banned one just ahead of it.

    The case the issue's audit found: left lane, one vehicle level with me moving 1 cell and
    one 2 cells ahead moving 2; I could move 5. Without the ban I pass the second one on
    the right; with it I stop level with it (R = 0: every speed is determined).
    """
    params = ModelParams(vmax=(5, 5), alpha=(0.75, 0.75), R=0.0, slow_share=0.0)
    for ban, expected in ((True, 104), (False, 105)):
        sim = Simulation(RoadLayout.uniform(300, 2), replace(params, overtaking_ban=ban), 1)
        sim.place(0, np.array([100]), np.array([4]), np.array([0]))
        sim.place(1, np.array([100, 102]), np.array([0, 1]), np.array([0, 0]))
        sim.advance(1, q_in=0.0)
        after = Snapshot.of(sim)
        assert after.x.tolist() == [expected, 104, 101]  # ids: me, ahead, level
