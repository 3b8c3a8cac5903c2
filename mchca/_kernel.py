"""The compiled CA kernel (numba): one-lane rules R1-R4, lane changes, boundaries, ramps.

Units inside: cells, steps, cells/step. Vehicles are kept per lane in arrays ordered
downstream first (index 0 = the lane's leader), so every rule is a pass over arrays: no
Python runs per vehicle or per step. All random numbers come from one numpy ``Generator``
passed in by the caller.

This module does no I/O. Its arrays are built and owned by :mod:`mchca._model`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

FAR = 1 << 40
"""A gap that never binds (cells)."""

# -- counter slots (int64 array ``counters``) -----------------------------------------------
ARRIVED_ENTRANCE = 0  # demand trials that produced a vehicle at the entrance
INSERTED_ENTRANCE = 1  # vehicles that entered the road from the left boundary
DROPPED_ENTRANCE = 2  # entrance demand lost (blocked_inflow = drop)
ARRIVED_RAMPS = 3
INSERTED_RAMPS = 4
DROPPED_RAMPS = 5
EXITED_END = 6  # left through the right boundary (the toll)
EXITED_RAMPS = 7  # left through off-ramps
OFFRAMP_MISSED = 8  # off-ramp trials that found no vehicle on the ramp's cells
CLAMPS = 9  # parallel update: safety-clamp interventions
VEHICLE_UPDATES = 10  # vehicles moved (one per vehicle per step)
CHANGES_LEFT = 11
CHANGES_RIGHT = 12
CONFLICTS = 13  # two vehicles wanting one cell: one of them stayed
BAN_INTERVENTIONS = 14  # overtaking ban slowed a vehicle
STEPS = 15
N_COUNTERS = 16

UPDATE_ORDERED = 0
UPDATE_PARALLEL = 1

SATURATION_CELLS = 5
"""An exit lane counts as saturated while its leader is within this many cells of the end."""


@njit(cache=True, inline="always")
def _accelerate_randomise(v: int, vmax_local: int, R: float, rng: Any) -> int:
    """R1 then R2: v -> min(v + 1, vmax_local), then v -> v - 1 with probability R."""
    u = v + 1
    u = min(u, vmax_local)
    if u > 0 and rng.random() < R:
        u -= 1
    return u


# ==========================================================================================
# Periodic one-lane ring (fundamental diagrams)
# ==========================================================================================


@njit(cache=True)
def ring_advance(
    pos: np.ndarray,
    vel: np.ndarray,
    vmax: np.ndarray,
    antic: np.ndarray,
    typ: np.ndarray,
    length: int,
    R: float,
    update: int,
    steps: int,
    rng: Any,
    counters: np.ndarray,
) -> tuple[int, int]:
    """Advance a one-lane ring ``steps`` steps in place; return (moved cells, vehicle-steps).

    ``pos`` is in cyclic order: pos[i + 1] (pos[0] for the last) is vehicle i's predecessor.
    ``ordered`` takes the largest velocities consistent with the anticipation rule, found by
    a sweep upstream from the vehicle behind the largest gap, repeated until the start
    vehicle's assumed predecessor speed is confirmed (MODEL.md, "On a ring").
    """
    n = pos.shape[0]
    if n == 0:
        return 0, 0
    gap = np.empty(n, np.int64)
    cap = np.empty(n, np.int64)  # R1-R2 speed, before braking
    new = np.empty(n, np.int64)
    moved = 0
    for _ in range(steps):
        start = 0
        widest = -1
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            d = pos[j] - pos[i] - 1
            if d < 0:
                d += length
            if n == 1:
                d = length - 1
            gap[i] = d
            if d > widest:
                widest = d
                start = i
            cap[i] = _accelerate_randomise(vel[i], vmax[typ[i]], R, rng)
            if update == UPDATE_PARALLEL:
                cap[i] = min(cap[i], d + antic[typ[i], vel[j]])
        # Sweep upstream from `start`; its predecessor's new speed is first assumed maximal.
        first_pred = start + 1 if start + 1 < n else 0
        assumed = cap[first_pred]
        for _sweep in range(n + 2):
            vp = assumed
            i = start
            for _k in range(n):
                if update == UPDATE_ORDERED:
                    v = min(cap[i], gap[i] + antic[typ[i], vp])
                else:
                    v = min(cap[i], gap[i] + vp)
                new[i] = v
                vp = v
                i = i - 1 if i > 0 else n - 1
            if new[first_pred] == assumed:
                break
            assumed = new[first_pred]
        for i in range(n):
            if update == UPDATE_PARALLEL and new[i] < cap[i]:
                counters[CLAMPS] += 1
            vel[i] = new[i]
            moved += new[i]
            p = pos[i] + new[i]
            pos[i] = p - length if p >= length else p
        # The cyclic order is kept (nobody overtakes); wrap-around needs no re-sorting.
    counters[VEHICLE_UPDATES] += n * steps
    counters[STEPS] += steps
    return moved, n * steps


# ==========================================================================================
# Open multi-lane road
# ==========================================================================================
#
# Static road arrays (built by mchca._model from the topology):
#   lane_ok[l, x]      1 where lane l exists at cell x (and x is not its end obstacle)
#   obstacle[l, x]     the first obstacle cell >= x on lane l (FAR if none): the last
#                      cell of an ending lane, which vehicles see as a standing vehicle
#   vlimit[x]          section speed limit at x (cells/step)
#   exit_lane[l]       1 if lane l reaches the road end (leaves through the right boundary)
#   det_of_cell[x]     detector index covering x, or -1; det_start[d] its first cell
#                      (ascending); next_det[x + det_offset] the first d with
#                      det_start[d] > x (x from -det_offset: the mini-system too)
#   bin_of_cell[x]     space-time bin of x
#   on_ramps[r]        (lane, first cell, end cell); likewise off_ramps
#
# Vehicle state, per lane l, entries 0..n[l]-1 ordered downstream first:
#   pos[l, k], vel[l, k], typ[l, k], vid[l, k]


@njit(cache=True)
def _insert_at(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    lane: int,
    k: int,
    x: int,
    v: int,
    t: int,
    ident: int,
) -> None:
    """Insert a vehicle in lane ``lane`` at list index ``k`` (shifting the ones behind)."""
    m = n[lane]
    for j in range(m, k, -1):
        pos[lane, j] = pos[lane, j - 1]
        vel[lane, j] = vel[lane, j - 1]
        typ[lane, j] = typ[lane, j - 1]
        vid[lane, j] = vid[lane, j - 1]
    pos[lane, k] = x
    vel[lane, k] = v
    typ[lane, k] = t
    vid[lane, k] = ident
    n[lane] = m + 1


@njit(cache=True)
def _remove_at(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    lane: int,
    k: int,
) -> None:
    """Remove the vehicle at list index ``k`` of lane ``lane``."""
    m = n[lane]
    for j in range(k, m - 1):
        pos[lane, j] = pos[lane, j + 1]
        vel[lane, j] = vel[lane, j + 1]
        typ[lane, j] = typ[lane, j + 1]
        vid[lane, j] = vid[lane, j + 1]
    n[lane] = m - 1


@njit(cache=True, inline="always")
def _draw_type(slow_share: float, rng: Any) -> int:
    """Vehicle type: 1 (slow) with probability ``slow_share``, else 0 (fast)."""
    return 1 if rng.random() < slow_share else 0


@njit(cache=True)
def _gap_ahead(
    pos: np.ndarray,
    n: np.ndarray,
    lane: int,
    x: int,
    obstacle: np.ndarray,
    exit_lane: np.ndarray,
    cells: int,
) -> int:
    """Empty cells ahead of cell ``x`` on ``lane`` (vehicles and lane-end obstacles)."""
    d = FAR
    for k in range(n[lane] - 1, -1, -1):
        if pos[lane, k] > x:
            d = pos[lane, k] - x - 1
            break
    if x >= 0:
        d = min(d, obstacle[lane, x + 1] - x - 1) if x + 1 <= cells else d
    if exit_lane[lane] == 0:
        d = min(d, cells - x - 1)
    return d


@njit(cache=True)
def ramps(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    on_ramps: np.ndarray,
    q_on: np.ndarray,
    on_backlog: np.ndarray,
    off_ramps: np.ndarray,
    q_off: np.ndarray,
    lane_ok: np.ndarray,
    obstacle: np.ndarray,
    exit_lane: np.ndarray,
    vmax: np.ndarray,
    slow_share: float,
    queue: int,
    cells: int,
    next_id: np.ndarray,
    rng: Any,
    counters: np.ndarray,
) -> None:
    """Off-ramps remove, then on-ramps insert (MODEL.md, "Ramps")."""
    for r in range(off_ramps.shape[0]):
        if rng.random() >= q_off[r]:
            continue
        lane, first, end = off_ramps[r, 0], off_ramps[r, 1], off_ramps[r, 2]
        # The first vehicle from the ramp's first cell downstream leaves.
        found = -1
        for k in range(n[lane] - 1, -1, -1):
            x = pos[lane, k]
            if x >= end:
                break
            if x >= first:
                found = k
                break
        if found < 0:
            counters[OFFRAMP_MISSED] += 1
        else:
            _remove_at(pos, vel, typ, vid, n, lane, found)
            counters[EXITED_RAMPS] += 1
    for r in range(on_ramps.shape[0]):
        arrived = rng.random() < q_on[r]
        if arrived:
            counters[ARRIVED_RAMPS] += 1
            on_backlog[r] += 1
        if on_backlog[r] == 0 or (queue == 0 and not arrived):
            continue
        lane, first, end = on_ramps[r, 0], on_ramps[r, 1], on_ramps[r, 2]
        # First empty cell from `first` downstream (vehicles upstream first: ascending x).
        cell = first
        for k in range(n[lane] - 1, -1, -1):
            x = pos[lane, k]
            if x == cell:
                cell += 1
            elif x > cell:
                break
        if cell >= end or lane_ok[lane, cell] == 0:
            if queue == 0:
                on_backlog[r] -= 1
                counters[DROPPED_RAMPS] += 1
            continue
        k_insert = 0  # entries before it lie downstream of `cell`
        while k_insert < n[lane] and pos[lane, k_insert] > cell:
            k_insert += 1
        t = _draw_type(slow_share, rng)
        d = _gap_ahead(pos, n, lane, cell, obstacle, exit_lane, cells)
        v = min(vmax[t], d)
        _insert_at(pos, vel, typ, vid, n, lane, k_insert, cell, v, t, next_id[0])
        next_id[0] += 1
        on_backlog[r] -= 1
        counters[INSERTED_RAMPS] += 1


@njit(cache=True)
def lane_changes(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    buf_pos: np.ndarray,
    buf_vel: np.ndarray,
    buf_typ: np.ndarray,
    buf_vid: np.ndarray,
    target: np.ndarray,
    claim: np.ndarray,
    lane_ok: np.ndarray,
    obstacle: np.ndarray,
    exit_lane: np.ndarray,
    keep_lane: np.ndarray,
    antic: np.ndarray,
    cells: int,
    overtaker_first: int,
    stamp: int,
    counters: np.ndarray,
) -> None:
    """Sub-step 1: every vehicle decides on the same snapshot; nobody moves.

    Right to left: v > ds(own), ds(target) >= v and d_su^s >= v_su.
    Left to right: ds(target)/v >= 3 and (ds(own)/v >= 3 or v > ds(own)), d_su^s >= v_su;
    for v = 0 the ratios count as satisfied. A blocked vehicle first tries to pass on the
    left; otherwise it returns right when it may. The target cell must be empty and on an
    existing lane; a cell wanted from both sides goes to one vehicle (``overtaker_first``:
    the one moving left), the other stays. Where ``keep_lane[x]`` is 1 (the toll plaza,
    unless ``plaza_keep_right``), vehicles do not return right: queues spread over the booths.
    """
    lanes = n.shape[0]
    for lane in range(lanes):
        m = n[lane]
        for k in range(m):
            target[lane, k] = lane
        if m == 0:
            continue
        for side in (1, -1):
            other = lane + side
            if other < 0 or other >= lanes:
                continue
            j = 0  # pointer into `other`: entries 0..j-1 lie at or ahead of x
            for k in range(m):
                x = pos[lane, k]
                if x < 0 or target[lane, k] != lane:
                    continue
                if lane_ok[other, x] == 0:
                    continue
                while j < n[other] and pos[other, j] >= x:
                    j += 1
                if j > 0 and pos[other, j - 1] == x:
                    continue  # target cell occupied
                v = vel[lane, k]
                t = typ[lane, k]
                # own lane: predecessor or obstacle
                if k > 0:
                    d_own = pos[lane, k - 1] - x - 1
                    vp_own = vel[lane, k - 1]
                else:
                    d_own = FAR if exit_lane[lane] == 1 else cells - x - 1
                    vp_own = 0
                ds_own = d_own + antic[t, vp_own]
                obs = obstacle[lane, x + 1] - x - 1
                ds_own = min(ds_own, obs)
                # target lane: predecessor (j - 1) or obstacle
                if j > 0:
                    d_t = pos[other, j - 1] - x - 1
                    ds_t = d_t + antic[t, vel[other, j - 1]]
                else:
                    ds_t = FAR if exit_lane[other] == 1 else cells - x - 1
                ds_t = min(ds_t, obstacle[other, x + 1] - x - 1)
                # follower on the target lane
                safe_behind = True
                if j < n[other]:
                    xs = pos[other, j]
                    d_su = x - xs - 1
                    d_su_s = d_su + antic[typ[other, j], v]
                    safe_behind = d_su_s >= vel[other, j]
                if not safe_behind:
                    continue
                if side == 1:
                    if v > ds_own and ds_t >= v:
                        target[lane, k] = other
                elif keep_lane[x] == 0 and (
                    v == 0 or (ds_t >= 3 * v and (ds_own >= 3 * v or v > ds_own))
                ):
                    target[lane, k] = other
    # Resolve conflicts: a cell wanted from the right (a left move) and from the left.
    for lane in range(lanes):
        for k in range(n[lane]):
            if target[lane, k] == lane + 1:
                claim[lane + 1, pos[lane, k]] = stamp
    for lane in range(lanes):
        for k in range(n[lane]):
            tl = target[lane, k]
            if tl != lane - 1 or claim[tl, pos[lane, k]] != stamp:
                continue
            counters[CONFLICTS] += 1
            if overtaker_first == 1:
                target[lane, k] = lane
            else:
                # the left mover from lane tl - 1 at this cell stays
                src = tl - 1
                x = pos[lane, k]
                for q in range(n[src]):
                    if pos[src, q] == x and target[src, q] == tl:
                        target[src, q] = src
                        break
    # Rebuild each lane's list: stayers merged with arrivals from both sides, downstream
    # first (each source list is already ordered, so a three-way merge keeps the order).
    new_n = np.empty(lanes, np.int64)
    for lane in range(lanes):
        out = 0
        ia = 0
        ib = 0
        ic = 0
        below = lane - 1
        above = lane + 1
        while True:
            best = -FAR
            src = -1
            bk = -1
            while ia < n[lane] and target[lane, ia] != lane:
                ia += 1
            if ia < n[lane] and pos[lane, ia] > best:
                best = pos[lane, ia]
                src = lane
                bk = ia
            if below >= 0:
                while ib < n[below] and target[below, ib] != lane:
                    ib += 1
                if ib < n[below] and pos[below, ib] > best:
                    best = pos[below, ib]
                    src = below
                    bk = ib
            if above < lanes:
                while ic < n[above] and target[above, ic] != lane:
                    ic += 1
                if ic < n[above] and pos[above, ic] > best:
                    best = pos[above, ic]
                    src = above
                    bk = ic
            if src < 0:
                break
            buf_pos[lane, out] = pos[src, bk]
            buf_vel[lane, out] = vel[src, bk]
            buf_typ[lane, out] = typ[src, bk]
            buf_vid[lane, out] = vid[src, bk]
            out += 1
            if src == lane:
                ia += 1
            elif src == below:
                ib += 1
                counters[CHANGES_LEFT] += 1
            else:
                ic += 1
                counters[CHANGES_RIGHT] += 1
        new_n[lane] = out
    for lane in range(lanes):
        m = new_n[lane]
        n[lane] = m
        pos[lane, :m] = buf_pos[lane, :m]
        vel[lane, :m] = buf_vel[lane, :m]
        typ[lane, :m] = buf_typ[lane, :m]
        vid[lane, :m] = buf_vid[lane, :m]


@njit(cache=True)
def place_entries(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    entry_lanes: int,
    q_in: float,
    backlog: np.ndarray,
    vmax: np.ndarray,
    vmax_all: int,
    slow_share: float,
    queue: int,
    next_id: np.ndarray,
    rng: Any,
    counters: np.ndarray,
) -> None:
    """Left boundary: a mini-system of vmax + 1 cells before cell 0 on each entry lane.

    With probability q_in a vehicle arrives; with ``queue`` it waits in the lane's entry
    queue until there is room. It is placed with v = its vmax, at least vmax empty cells
    behind the lane's last vehicle and as close to the road as that allows.
    """
    for lane in range(entry_lanes):
        arrived = rng.random() < q_in
        if arrived:
            counters[ARRIVED_ENTRANCE] += 1
            backlog[lane] += 1
        if backlog[lane] == 0 or (queue == 0 and not arrived):
            continue
        t = _draw_type(slow_share, rng)
        last = pos[lane, n[lane] - 1] if n[lane] > 0 else FAR
        x0 = min(-1, last - vmax[t] - 1)
        if x0 < -(vmax_all + 1):
            if queue == 0:
                backlog[lane] -= 1
                counters[DROPPED_ENTRANCE] += 1
            continue
        _insert_at(pos, vel, typ, vid, n, lane, n[lane], x0, vmax[t], t, next_id[0])
        next_id[0] += 1


@njit(cache=True)
def movement(
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    buf_pos: np.ndarray,
    buf_vel: np.ndarray,
    buf_typ: np.ndarray,
    buf_vid: np.ndarray,
    newv: np.ndarray,
    obstacle: np.ndarray,
    vlimit: np.ndarray,
    exit_lane: np.ndarray,
    q_out: np.ndarray,
    vmax: np.ndarray,
    antic: np.ndarray,
    R: float,
    update: int,
    ban: int,
    ban_min: int,
    queue: int,
    backlog: np.ndarray,
    cells: int,
    det_of_cell: np.ndarray,
    det_start: np.ndarray,
    next_det: np.ndarray,
    det_offset: int,
    det_occupancy: np.ndarray,
    det_speed_sum: np.ndarray,
    det_crossings: np.ndarray,
    record: int,
    bin_of_cell: np.ndarray,
    st_count: np.ndarray,
    st_speed_sum: np.ndarray,
    sat_steps: np.ndarray,
    sat_exits: np.ndarray,
    rng: Any,
    counters: np.ndarray,
) -> None:
    """Sub-step 2: R1-R4 for every vehicle, downstream first, lanes from the left.

    The right boundary cell of each exit lane is occupied with probability q_out; a
    vehicle that can reach it while it is empty leaves. With the overtaking ban, a vehicle
    may not end the step ahead of the nearest vehicle ahead on the lane to its left while
    that vehicle moves at >= ``ban_min`` (its new position is known: lanes go left first).
    ``sat_steps``/``sat_exits`` count, per exit lane, the steps with a vehicle waiting
    within SATURATION_CELLS of the end and the exits in those steps (saturated outflow).
    """
    lanes = n.shape[0]
    n_det = det_start.shape[0]
    # Right boundary first (before the vehicle update).
    blocked = np.zeros(lanes, np.int64)
    saturated = np.zeros(lanes, np.int64)
    for lane in range(lanes):
        if exit_lane[lane] == 1:
            if q_out[lane] > 0.0 and rng.random() < q_out[lane]:
                blocked[lane] = 1
            if n[lane] > 0 and pos[lane, 0] >= cells - SATURATION_CELLS:
                saturated[lane] = 1
                sat_steps[lane] += 1
    new_n = np.empty(lanes, np.int64)
    for lane in range(lanes - 1, -1, -1):
        m = n[lane]
        left = lane + 1
        j = 0  # pointer into the left lane (entries 0..j-1 at or ahead of x)
        out = 0
        for k in range(m):
            x = pos[lane, k]
            v_old = vel[lane, k]
            t = typ[lane, k]
            limit = vlimit[x] if x >= 0 else vlimit[0]
            u = _accelerate_randomise(v_old, min(vmax[t], limit), R, rng)
            # predecessor
            if k > 0:
                d = pos[lane, k - 1] - x - 1
                vp_new = newv[lane, k - 1]
                vp_old = vel[lane, k - 1]
                has_pred = True
            else:
                has_pred = False
                vp_new = 0
                vp_old = 0
                if exit_lane[lane] == 1 and blocked[lane] == 0:
                    d = FAR
                else:
                    d = cells - x - 1
            if update == UPDATE_ORDERED:
                v = min(u, d + antic[t, vp_new])
            else:
                v = min(u, d + antic[t, vp_old])
                if has_pred and v > d + vp_new:
                    v = d + vp_new
                    counters[CLAMPS] += 1
            if x >= 0:
                v = min(v, obstacle[lane, x + 1] - x - 1)
            else:
                v = min(v, obstacle[lane, 0] - x - 1)
            if ban == 1 and left < lanes:
                while j < n[left] and pos[left, j] >= x:
                    j += 1
                if j > 0:
                    vl = newv[left, j - 1]
                    if vl >= ban_min:
                        allowed = pos[left, j - 1] + vl - x
                        if v > allowed:
                            v = allowed
                            counters[BAN_INTERVENTIONS] += 1
            newv[lane, k] = v
            x_new = x + v
            counters[VEHICLE_UPDATES] += 1
            if x_new >= cells:
                # reached the (empty) boundary cell: leaves the road
                counters[EXITED_END] += 1
                sat_exits[lane] += saturated[lane]
                continue
            if x_new < 0:
                # still in the mini-system: cleared (queued demand waits; else lost)
                if queue == 0:
                    backlog[lane] -= 1
                    counters[DROPPED_ENTRANCE] += 1
                continue
            if x < 0:
                backlog[lane] -= 1
                counters[INSERTED_ENTRANCE] += 1
            # detectors: crossings of a detector's first cell, and presence in its stretch
            if n_det > 0 and v > 0:
                dd = next_det[x + det_offset]
                while dd < n_det and det_start[dd] <= x_new:
                    det_crossings[dd] += 1
                    dd += 1
            dd = det_of_cell[x_new]
            if dd >= 0:
                det_occupancy[dd] += 1
                det_speed_sum[dd] += v
            if record == 1:
                b = bin_of_cell[x_new]
                st_count[lane, b] += 1
                st_speed_sum[lane, b] += v
            buf_pos[lane, out] = x_new
            buf_vel[lane, out] = v
            buf_typ[lane, out] = t
            buf_vid[lane, out] = vid[lane, k]
            out += 1
        # lane done; its new list replaces the old one after all lanes (the lane to the
        # right reads this lane's old positions and new speeds)
        new_n[lane] = out
    for lane in range(lanes):
        m_new = new_n[lane]
        n[lane] = m_new
        pos[lane, :m_new] = buf_pos[lane, :m_new]
        vel[lane, :m_new] = buf_vel[lane, :m_new]
        typ[lane, :m_new] = buf_typ[lane, :m_new]
        vid[lane, :m_new] = buf_vid[lane, :m_new]
    counters[STEPS] += 1


@njit(cache=True)
def advance_road(
    steps: int,
    pos: np.ndarray,
    vel: np.ndarray,
    typ: np.ndarray,
    vid: np.ndarray,
    n: np.ndarray,
    buf_pos: np.ndarray,
    buf_vel: np.ndarray,
    buf_typ: np.ndarray,
    buf_vid: np.ndarray,
    scratch: np.ndarray,
    claim: np.ndarray,
    stamp: np.ndarray,
    lane_ok: np.ndarray,
    obstacle: np.ndarray,
    vlimit: np.ndarray,
    exit_lane: np.ndarray,
    keep_lane: np.ndarray,
    entry_lanes: int,
    on_ramps: np.ndarray,
    off_ramps: np.ndarray,
    q_in: float,
    q_on: np.ndarray,
    q_off: np.ndarray,
    q_out: np.ndarray,
    entry_backlog: np.ndarray,
    on_backlog: np.ndarray,
    vmax: np.ndarray,
    vmax_all: int,
    antic: np.ndarray,
    R: float,
    slow_share: float,
    update: int,
    queue: int,
    ban: int,
    ban_min: int,
    overtaker_first: int,
    multilane: int,
    det_of_cell: np.ndarray,
    det_start: np.ndarray,
    next_det: np.ndarray,
    det_offset: int,
    det_occupancy: np.ndarray,
    det_speed_sum: np.ndarray,
    det_crossings: np.ndarray,
    record: int,
    bin_of_cell: np.ndarray,
    st_count: np.ndarray,
    st_speed_sum: np.ndarray,
    sat_steps: np.ndarray,
    sat_exits: np.ndarray,
    next_id: np.ndarray,
    rng: Any,
    counters: np.ndarray,
) -> None:
    """Advance the open road ``steps`` whole steps (boundaries, ramps, two sub-steps)."""
    cells = vlimit.shape[0]
    for _ in range(steps):
        ramps(
            pos, vel, typ, vid, n, on_ramps, q_on, on_backlog, off_ramps, q_off,
            lane_ok, obstacle, exit_lane, vmax, slow_share, queue, cells, next_id, rng,
            counters,
        )  # fmt: skip
        if multilane == 1:
            stamp[0] += 1
            lane_changes(
                pos, vel, typ, vid, n, buf_pos, buf_vel, buf_typ, buf_vid, scratch, claim,
                lane_ok, obstacle, exit_lane, keep_lane, antic, cells, overtaker_first, stamp[0],
                counters,
            )  # fmt: skip
        place_entries(
            pos, vel, typ, vid, n, entry_lanes, q_in, entry_backlog, vmax, vmax_all,
            slow_share, queue, next_id, rng, counters,
        )  # fmt: skip
        movement(
            pos, vel, typ, vid, n, buf_pos, buf_vel, buf_typ, buf_vid, scratch, obstacle,
            vlimit, exit_lane, q_out, vmax, antic, R, update, ban, ban_min, queue,
            entry_backlog, cells, det_of_cell, det_start, next_det, det_offset,
            det_occupancy, det_speed_sum, det_crossings, record, bin_of_cell, st_count,
            st_speed_sum, sat_steps, sat_exits, rng, counters,
        )  # fmt: skip
