"""The compiled CA kernel (numba): one-lane rules R1-R4, lane changes, boundaries, ramps.

Units inside: cells, steps, cells/step. Vehicles are kept per lane in arrays ordered
downstream first (index 0 = the lane's leader), so every rule is a pass over arrays: no
Python runs per vehicle or per step. All random numbers come from one xoshiro256+ stream
inside the kernel (``rs``, four uint64 words), seeded from the run's numpy ``Generator``
by :func:`seed_stream`: one seed drives a run, and a draw costs about 1.5 ns instead of
the 6 to 17 ns of calling the ``Generator`` from compiled code.

This module does no I/O. Its arrays are built and owned by :mod:`mchca._model`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, uint64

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
PLACED = 16  # put on the road directly by Simulation.place (not by the boundaries)
N_COUNTERS = 17

UPDATE_ORDERED = 0
UPDATE_PARALLEL = 1

RECORDERS = (
    "det_of_cell",  # detector index covering each cell, or -1
    "det_start",  # first cell of each detector, ascending
    "next_det",  # first detector starting beyond x, at index x + det_offset
    "det_occupancy",  # vehicle-steps in each detector's stretch
    "det_speed_sum",  # sum of their speeds, cells/step
    "det_crossings",  # vehicles that crossed each detector's first cell
    "bin_of_cell",  # space-time bin of each cell
    "st_count",  # vehicle-steps per (lane, bin)
    "st_speed_sum",  # their speed sum per (lane, bin)
    "sat_steps",  # per exit lane: steps with a vehicle waiting at the booth
    "sat_exits",  # per exit lane: exits during those steps
    "trip_log",  # (rows, TRIP_FIELDS) entry and exit events (issue 10 prototype)
    "n_trip_log",  # (1,) rows of trip_log in use
)
"""Order of the accumulator arrays passed to :func:`movement` as one tuple."""

TRIP_ENTRY = 0
TRIP_EXIT = 1
TRIP_FIELDS = 5
"""A trip event: (TRIP_ENTRY or TRIP_EXIT, vehicle id, step, point, type); the point is
0 (entrance / end of the road) or 1 + the on- or off-ramp's index; the step is the
``STEPS`` counter when it happened."""

SATURATION_CELLS = 5
"""An exit lane counts as saturated while its leader is within this many cells of the end."""


def seed_stream(rng: np.random.Generator) -> np.ndarray:
    """The kernel's random stream state (4 x uint64, not all zero), drawn from ``rng``."""
    state = rng.integers(1, np.iinfo(np.uint64).max, size=4, dtype=np.uint64, endpoint=True)
    return state.astype(np.uint64)


@njit(cache=True, inline="always")
def _rotl(x: Any, k: Any) -> Any:
    return (x << k) | (x >> (uint64(64) - k))


@njit(cache=True, inline="always")
def uniform(rs: np.ndarray) -> float:
    """Next draw in [0, 1) from the xoshiro256+ stream ``rs`` (advanced in place)."""
    s0 = rs[0]
    s1 = rs[1]
    s2 = rs[2]
    s3 = rs[3]
    result = s0 + s3
    t = s1 << uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, uint64(45))
    rs[0] = s0
    rs[1] = s1
    rs[2] = s2
    rs[3] = s3
    return float(result >> uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _accelerate_randomise(v: int, vmax_local: int, R: float, rs: np.ndarray) -> int:
    """R1 then R2: v -> min(v + 1, vmax_local), then v -> v - 1 with probability R.

    Branch-free (one draw per vehicle, whatever its speed): several times faster compiled.
    """
    u = min(v + 1, vmax_local)
    dawdle = uniform(rs) < R
    return u - int(dawdle and u > 0)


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
    rs: np.ndarray,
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
            cap[i] = _accelerate_randomise(vel[i], vmax[typ[i]], R, rs)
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
# Vehicle state, per lane l, entries 0..n[l]-1 ordered downstream first: the arrays
# pos, vel, typ and vid, each indexed by (lane, entry).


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
def _draw_type(slow_share: float, rs: np.ndarray) -> int:
    """Vehicle type: 1 (slow) with probability ``slow_share``, else 0 (fast)."""
    return 1 if uniform(rs) < slow_share else 0


@njit(cache=True, inline="always")
def _log_trip(
    log: np.ndarray, n_log: np.ndarray, kind: int, ident: int, step: int, point: int, t: int
) -> None:
    """Append one trip event to ``log`` (sized by the caller for every event of a call)."""
    row = n_log[0]
    log[row, 0] = kind
    log[row, 1] = ident
    log[row, 2] = step
    log[row, 3] = point
    log[row, 4] = t
    n_log[0] = row + 1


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
    rs: np.ndarray,
    counters: np.ndarray,
    trip_log: np.ndarray,
    n_trip_log: np.ndarray,
) -> None:
    """Off-ramps remove, then on-ramps insert (MODEL.md, "Ramps")."""
    for r in range(off_ramps.shape[0]):
        if uniform(rs) >= q_off[r]:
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
            _log_trip(
                trip_log, n_trip_log, TRIP_EXIT, vid[lane, found], counters[STEPS], 1 + r,
                typ[lane, found],
            )  # fmt: skip
            _remove_at(pos, vel, typ, vid, n, lane, found)
            counters[EXITED_RAMPS] += 1
    for r in range(on_ramps.shape[0]):
        arrived = uniform(rs) < q_on[r]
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
        t = _draw_type(slow_share, rs)
        d = _gap_ahead(pos, n, lane, cell, obstacle, exit_lane, cells)
        v = min(vmax[t], d)
        _insert_at(pos, vel, typ, vid, n, lane, k_insert, cell, v, t, next_id[0])
        _log_trip(trip_log, n_trip_log, TRIP_ENTRY, next_id[0], counters[STEPS], 1 + r, t)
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
    arrivals: np.ndarray,
    n_arr: np.ndarray,
    lane_ok: np.ndarray,
    obstacle: np.ndarray,
    exit_lane: np.ndarray,
    keep_lane: np.ndarray,
    antic: np.ndarray,
    cells: int,
    overtaker_first: int,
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

    ``arrivals[2 * l + s, :]`` lists, downstream first, the indices (in their own lane) of
    the vehicles moving into lane l from the right (s = 0) and from the left (s = 1).
    """
    lanes = n.shape[0]
    n_arr[:] = 0
    for lane in range(lanes):
        m = n[lane]
        left = lane + 1
        right = lane - 1
        jl = 0  # pointers: entries 0..j-1 of that lane lie at or ahead of x
        jr = 0
        for k in range(m):
            target[lane, k] = lane
            x = pos[lane, k]
            if x < 0:
                continue
            v = vel[lane, k]
            t = typ[lane, k]
            if k > 0:
                ds_own = pos[lane, k - 1] - x - 1 + antic[t, vel[lane, k - 1]]
            else:
                ds_own = FAR if exit_lane[lane] == 1 else cells - x - 1
            ds_own = min(ds_own, obstacle[lane, x + 1] - x - 1)
            # side 0, right to left: pass a vehicle that makes me brake;
            # side 1, left to right: return when both gaps give three seconds (or stopped)
            for side in range(2):
                if side == 0:
                    if v <= ds_own or left >= lanes:
                        continue
                    other = left
                    needed = v
                    j = jl
                else:
                    if right < 0 or keep_lane[x] == 1:
                        break
                    if v > 0 and ds_own < 3 * v and v <= ds_own:
                        break
                    other = right
                    needed = 3 * v
                    j = jr
                if lane_ok[other, x] == 0:
                    continue
                while j < n[other] and pos[other, j] >= x:
                    j += 1
                if side == 0:
                    jl = j
                else:
                    jr = j
                if j > 0 and pos[other, j - 1] == x:
                    continue  # the target cell is taken
                if j > 0:
                    ds_t = pos[other, j - 1] - x - 1 + antic[t, vel[other, j - 1]]
                else:
                    ds_t = FAR if exit_lane[other] == 1 else cells - x - 1
                ds_t = min(ds_t, obstacle[other, x + 1] - x - 1)
                if v > 0 and ds_t < needed:
                    continue
                # the follower on the target lane must not have to brake: d_su^s >= v_su
                if j < n[other] and x - pos[other, j] - 1 + antic[typ[other, j], v] < vel[other, j]:
                    continue
                target[lane, k] = other
                slot = 2 * other + side
                arrivals[slot, n_arr[slot]] = k
                n_arr[slot] += 1
                break
    # Conflicts: the same cell wanted from the right (a left move) and from the left.
    for lane in range(1, lanes - 1):
        a = 2 * lane
        b = 2 * lane + 1
        if n_arr[a] == 0 or n_arr[b] == 0:
            continue
        ia = 0
        for ib in range(n_arr[b]):
            xb = pos[lane + 1, arrivals[b, ib]]
            while ia < n_arr[a] and pos[lane - 1, arrivals[a, ia]] > xb:
                ia += 1
            if ia < n_arr[a] and pos[lane - 1, arrivals[a, ia]] == xb:
                counters[CONFLICTS] += 1
                if overtaker_first == 1:
                    target[lane + 1, arrivals[b, ib]] = lane + 1
                else:
                    target[lane - 1, arrivals[a, ia]] = lane - 1
    # Rebuild the lists that changed: stayers merged with arrivals, downstream first.
    changes_left = 0
    changes_right = 0
    for lane in range(lanes):
        if not _touched(lane, lanes, n_arr):
            continue
        a = 2 * lane
        b = 2 * lane + 1
        ia = _next_arrival(arrivals, n_arr, target, a, 0, lane - 1, lane)
        ib = _next_arrival(arrivals, n_arr, target, b, 0, lane + 1, lane)
        xa = pos[lane - 1, arrivals[a, ia]] if ia < n_arr[a] else -FAR
        xb = pos[lane + 1, arrivals[b, ib]] if ib < n_arr[b] else -FAR
        out = 0
        m = n[lane]
        for k in range(m + 1):
            x = pos[lane, k] if k < m else -FAR + 1
            if k < m and target[lane, k] != lane:
                continue
            while xa > x or xb > x:
                if xa > xb:
                    src, idx = lane - 1, arrivals[a, ia]
                    ia = _next_arrival(arrivals, n_arr, target, a, ia + 1, lane - 1, lane)
                    xa = pos[lane - 1, arrivals[a, ia]] if ia < n_arr[a] else -FAR
                    changes_left += 1
                else:
                    src, idx = lane + 1, arrivals[b, ib]
                    ib = _next_arrival(arrivals, n_arr, target, b, ib + 1, lane + 1, lane)
                    xb = pos[lane + 1, arrivals[b, ib]] if ib < n_arr[b] else -FAR
                    changes_right += 1
                buf_pos[lane, out] = pos[src, idx]
                buf_vel[lane, out] = vel[src, idx]
                buf_typ[lane, out] = typ[src, idx]
                buf_vid[lane, out] = vid[src, idx]
                out += 1
            if k == m:
                break
            buf_pos[lane, out] = x
            buf_vel[lane, out] = vel[lane, k]
            buf_typ[lane, out] = typ[lane, k]
            buf_vid[lane, out] = vid[lane, k]
            out += 1
        target[lane, m] = out  # new count, kept past the lane's entries until all merged
    for lane in range(lanes):
        if not _touched(lane, lanes, n_arr):
            continue
        m = target[lane, n[lane]]
        n[lane] = m
        pos[lane, :m] = buf_pos[lane, :m]
        vel[lane, :m] = buf_vel[lane, :m]
        typ[lane, :m] = buf_typ[lane, :m]
        vid[lane, :m] = buf_vid[lane, :m]
    counters[CHANGES_LEFT] += changes_left
    counters[CHANGES_RIGHT] += changes_right


@njit(cache=True, inline="always")
def _next_arrival(
    arrivals: np.ndarray,
    n_arr: np.ndarray,
    target: np.ndarray,
    slot: int,
    start: int,
    src: int,
    lane: int,
) -> int:
    """Index of the next arrival in ``slot`` from ``start`` that was not cancelled."""
    i = start
    while i < n_arr[slot] and target[src, arrivals[slot, i]] != lane:
        i += 1
    return i


@njit(cache=True, inline="always")
def _touched(lane: int, lanes: int, n_arr: np.ndarray) -> bool:
    """Whether any vehicle was to move into or out of ``lane`` (its list was rebuilt)."""
    if n_arr[2 * lane] > 0 or n_arr[2 * lane + 1] > 0:
        return True
    if lane - 1 >= 0 and n_arr[2 * (lane - 1) + 1] > 0:
        return True
    return lane + 1 < lanes and n_arr[2 * (lane + 1)] > 0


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
    rs: np.ndarray,
    counters: np.ndarray,
) -> None:
    """Left boundary: a mini-system of vmax + 1 cells before cell 0 on each entry lane.

    With probability q_in a vehicle arrives; with ``queue`` it waits in the lane's entry
    queue until there is room. It is placed with v = its vmax, at least vmax empty cells
    behind the lane's last vehicle and as close to the road as that allows.
    """
    for lane in range(entry_lanes):
        arrived = uniform(rs) < q_in
        if arrived:
            counters[ARRIVED_ENTRANCE] += 1
            backlog[lane] += 1
        if backlog[lane] == 0 or (queue == 0 and not arrived):
            continue
        t = _draw_type(slow_share, rs)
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
    lane_scratch: np.ndarray,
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
    det_offset: int,
    record: int,
    recorders: tuple[np.ndarray, ...],
    rs: np.ndarray,
    counters: np.ndarray,
) -> None:
    """Sub-step 2: R1-R4 for every vehicle, downstream first, lanes from the left.

    The right boundary cell of each exit lane is occupied with probability q_out; a
    vehicle that can reach it while it is empty leaves. With the overtaking ban, a vehicle
    may not end the step ahead of the nearest vehicle ahead on the lane to its left while
    that vehicle moves at >= ``ban_min`` (its new position is known: lanes go left first).
    ``recorders`` holds the accumulators (see RECORDERS): detector occupancy, speed sums
    and crossings; the space-time grid (only when ``record``); and, per exit lane, the
    steps with a vehicle waiting within SATURATION_CELLS of the end and the exits in
    those steps (the saturated outflow).
    """
    (
        det_of_cell,
        det_start,
        next_det,
        det_occupancy,
        det_speed_sum,
        det_crossings,
        bin_of_cell,
        st_count,
        st_speed_sum,
        sat_steps,
        sat_exits,
        trip_log,
        n_trip_log,
    ) = recorders
    lanes = n.shape[0]
    n_det = det_start.shape[0]
    # Right boundary first (before the vehicle update).
    blocked = lane_scratch[0]
    saturated = lane_scratch[1]
    new_n = lane_scratch[2]
    blocked[:] = 0
    saturated[:] = 0
    for lane in range(lanes):
        if exit_lane[lane] == 1:
            if q_out[lane] > 0.0 and uniform(rs) < q_out[lane]:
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
            u = _accelerate_randomise(v_old, min(vmax[t], limit), R, rs)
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
                d = FAR if exit_lane[lane] == 1 and blocked[lane] == 0 else cells - x - 1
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
                _log_trip(trip_log, n_trip_log, TRIP_EXIT, vid[lane, k], counters[STEPS], 0, t)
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
                _log_trip(trip_log, n_trip_log, TRIP_ENTRY, vid[lane, k], counters[STEPS], 0, t)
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
    arrivals: np.ndarray,
    n_arr: np.ndarray,
    lane_scratch: np.ndarray,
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
    det_offset: int,
    record: int,
    recorders: tuple[np.ndarray, ...],
    next_id: np.ndarray,
    rs: np.ndarray,
    counters: np.ndarray,
) -> None:
    """Advance the open road ``steps`` whole steps (boundaries, ramps, two sub-steps)."""
    cells = vlimit.shape[0]
    for _ in range(steps):
        ramps(
            pos, vel, typ, vid, n, on_ramps, q_on, on_backlog, off_ramps, q_off,
            lane_ok, obstacle, exit_lane, vmax, slow_share, queue, cells, next_id, rs,
            counters, recorders[-2], recorders[-1],
        )  # fmt: skip
        if multilane == 1:
            lane_changes(
                pos, vel, typ, vid, n, buf_pos, buf_vel, buf_typ, buf_vid, scratch, arrivals,
                n_arr, lane_ok, obstacle, exit_lane, keep_lane, antic, cells, overtaker_first,
                counters,
            )  # fmt: skip
        place_entries(
            pos, vel, typ, vid, n, entry_lanes, q_in, entry_backlog, vmax, vmax_all,
            slow_share, queue, next_id, rs, counters,
        )  # fmt: skip
        movement(
            pos, vel, typ, vid, n, buf_pos, buf_vel, buf_typ, buf_vid, scratch, lane_scratch,
            obstacle, vlimit, exit_lane, q_out, vmax, antic, R, update, ban, ban_min, queue,
            entry_backlog, cells, det_offset, record, recorders, rs, counters,
        )  # fmt: skip
