"""Shock-wave check of every queue: is each measured front as fast as its own flows say.

A front between an upstream state (q1, k1) and a downstream state (q2, k2) moves at
w = (q2 - q1) / (k2 - k1) (Lighthill-Whitham-Richards; flow per lane in veh/h, density in
veh/km/lane, so w in km/h). Here speeds are positive *upstream*, as the jam fits report
them, so the prediction is -w.

For a queue's tail the upstream state is the traffic arriving at each jammed detector
before its onset, the downstream state the queue itself after it; for the recovery wave
after the bottleneck goes (an event ends, the demand falls) the states are the queue and
the discharge after each detector's dissolution. Each state is the mean of the detector
intervals around the front (``samples`` intervals on each side, skipping the interval
next to the front, which mixes both states), over every detector of the chain; its
uncertainty the standard error of that mean. The measured speed is the straight-line fit
of the crossing times against position (the jam finder's front fit for the tail).

The module depends on the jam finder only through :class:`MeasuredFront`: detector
positions, crossing times, the fitted speed and its standard error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from mchca import km_h_to_m_s

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    import pandas as pd

    from comparison.analysis.align import Aligned
    from mchca import Topology

FloatArray = npt.NDArray[np.float64]

STATE_SAMPLES = 3
"""Detector intervals averaged on each side of the front, per detector."""

AGREE_RELATIVE = 0.2
"""Prediction and measurement agree when they differ by at most this share of the
measurement, or by at most :data:`AGREE_SIGMAS` combined standard errors."""

AGREE_SIGMAS = 2.0
TAIL = "queue tail"
TAIL_SETTLED = "queue tail, settled queue"
RECOVERY = "recovery"
"""The waves checked: a tail against the state just behind it and against the settled
queue, and the recovery."""
"""Combined standard errors allowed between prediction and measurement."""


@dataclass(frozen=True)
class MeasuredFront:
    """A front as measured: where and when it crossed each detector, and its fitted speed.

    ``speed_km_h`` is positive for a front moving upstream.
    """

    detectors: tuple[str, ...]
    positions_m: FloatArray
    times_min: FloatArray
    speed_km_h: float
    speed_se_km_h: float

    @classmethod
    def of_chain(
        cls,
        jams: pd.DataFrame,
        detectors: Sequence[str],
        speed_km_h: float,
        speed_se_km_h: float,
    ) -> MeasuredFront:
        """A queue tail: its chain's detectors, their onsets in ``jams``, its fitted speed."""
        rows = jams.set_index("detector").loc[list(detectors)]
        return cls(
            tuple(str(d) for d in detectors),
            rows["position_m"].to_numpy(dtype=float),
            rows["onset_min"].to_numpy(dtype=float),
            speed_km_h,
            speed_se_km_h,
        )

    @classmethod
    def of_queue(cls, queue: QueueLike) -> MeasuredFront:
        """A queue tail from a queue of the jam finder (chain, onsets and fitted front)."""
        front = queue.front
        return cls(
            tuple(queue.detectors),
            np.asarray(queue.positions_m, dtype=float),
            np.asarray(queue.onsets_min, dtype=float),
            front.speed_km_h if front is not None else math.nan,
            front.speed_se_km_h if front is not None else math.nan,
        )

    def recovery(self, jams: pd.DataFrame, interval_min: float) -> MeasuredFront | None:
        """The wave that clears this queue: its detectors' dissolutions, fitted by a line.

        None when fewer than two of them dissolve.
        """
        rows = jams.set_index("detector").loc[list(self.detectors)]
        rows = rows[np.isfinite(rows["dissolution_min"].to_numpy(dtype=float))]
        if len(rows) < 2:  # noqa: PLR2004 - a line needs two points
            return None
        x = rows["position_m"].to_numpy(dtype=float)
        t = rows["dissolution_min"].to_numpy(dtype=float)
        speed, speed_se = line_speed(x, t, interval_min)
        return MeasuredFront(tuple(str(d) for d in rows.index), x, t, speed, speed_se)


class _FrontLike(Protocol):
    @property
    def speed_km_h(self) -> float: ...
    @property
    def speed_se_km_h(self) -> float: ...


class QueueLike(Protocol):
    """What :meth:`MeasuredFront.of_queue` reads of a queue (``comparison.analysis.jams.Queue``)."""

    @property
    def detectors(self) -> Sequence[str]:
        """The queue's detectors, downstream first."""

    @property
    def positions_m(self) -> Sequence[float]:
        """Their positions (m)."""

    @property
    def onsets_min(self) -> Sequence[float]:
        """Their onsets (min)."""

    @property
    def front(self) -> _FrontLike | None:
        """The fitted front, if any."""


def line_speed(x_m: FloatArray, t_min: FloatArray, interval_min: float) -> tuple[float, float]:
    """Speed (km/h, positive upstream) and standard error of a front crossing x at t(x).

    Least squares t = a + b x, speed = -1/b; each time's error is the residual scatter but
    never less than reading it off intervals of ``interval_min`` (interval / sqrt(12)), the
    jam-front fit's error model. Kept here so that dissolutions (which the jam finder's
    chain rules are not written for) are fitted the same way. A slope within one standard
    error of zero has no speed: (inf, inf), which the verdict calls not enough data.
    """
    slope, intercept = np.polyfit(x_m, t_min, 1)
    residual = t_min - (intercept + slope * x_m)
    dof = x_m.size - 2
    scatter = float(residual @ residual) / dof if dof > 0 else 0.0
    timing_var = max(scatter, interval_min**2 / 12.0)
    slope_se = math.sqrt(timing_var / float(((x_m - x_m.mean()) ** 2).sum()))
    if abs(slope) <= slope_se:
        # Onsets no later upstream than their own error: the front crosses the detectors all
        # at once (a queue that clears whole), and its speed is no measurement.
        return math.inf, math.inf
    per_min = 1.0 / (60.0 * km_h_to_m_s(1.0))  # 1 m/min in km/h
    return -per_min / float(slope), per_min * slope_se / float(slope) ** 2


@dataclass(frozen=True)
class TrafficState:
    """A traffic state: flow (veh/h/lane) and density (veh/km/lane), means with their SEs."""

    flow_veh_h_lane: float
    flow_se: float
    density_veh_km_lane: float
    density_se: float
    samples: int

    @classmethod
    def of(cls, flow: FloatArray, density: FloatArray) -> TrafficState:
        """The mean state of paired samples (NaN where there are none)."""
        ok = np.isfinite(flow) & np.isfinite(density)
        q, k = flow[ok], density[ok]
        n = int(q.size)
        if n == 0:
            return cls(math.nan, math.nan, math.nan, math.nan, 0)
        q_se = float(q.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
        k_se = float(k.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
        return cls(float(q.mean()), q_se, float(k.mean()), k_se, n)


@dataclass(frozen=True)
class ShockwaveCheck:
    """One front: the two states, the predicted and the measured speed (km/h, + upstream)."""

    wave: str
    """TAIL, TAIL_SETTLED or RECOVERY."""
    detectors: tuple[str, ...]
    before: TrafficState
    """The state each detector saw before the front passed it (upstream of a tail)."""
    after: TrafficState
    """The state after the front passed (the queue, behind a tail)."""
    predicted_km_h: float
    predicted_se_km_h: float
    measured_km_h: float
    measured_se_km_h: float

    @property
    def difference_km_h(self) -> float:
        """Predicted minus measured speed (km/h)."""
        return self.predicted_km_h - self.measured_km_h

    @property
    def combined_se_km_h(self) -> float:
        """Standard error of the difference (the two errors in quadrature; NaN if unknown)."""
        return math.hypot(self.predicted_se_km_h, self.measured_se_km_h)

    @property
    def within_errors(self) -> bool:
        """Whether the difference is at most AGREE_SIGMAS combined standard errors."""
        return abs(self.difference_km_h) <= AGREE_SIGMAS * self.combined_se_km_h

    @property
    def agrees(self) -> bool:
        """Within AGREE_RELATIVE of the measurement, or within the combined errors."""
        if not (math.isfinite(self.predicted_km_h) and math.isfinite(self.measured_km_h)):
            return False
        close = abs(self.difference_km_h) <= AGREE_RELATIVE * abs(self.measured_km_h)
        return close or self.within_errors


def predicted_speed(up: TrafficState, down: TrafficState) -> tuple[float, float]:
    """-(q2 - q1) / (k2 - k1) (km/h, positive upstream) and its standard error.

    The error carries the four means' errors, taken as independent, to first order.
    """
    dq = down.flow_veh_h_lane - up.flow_veh_h_lane
    dk = down.density_veh_km_lane - up.density_veh_km_lane
    if not math.isfinite(dq) or not math.isfinite(dk) or dk == 0:
        return math.nan, math.nan
    w = dq / dk
    var_q = up.flow_se**2 + down.flow_se**2
    var_k = up.density_se**2 + down.density_se**2
    se = math.sqrt(var_q / dk**2 + var_k * dq**2 / dk**4)
    return -w, se


def front_states(
    table: pd.DataFrame,
    front: MeasuredFront,
    lanes_at: Callable[[float], float],
    *,
    interval_min: float,
    samples: int = STATE_SAMPLES,
    until_min: Mapping[str, float] | None = None,
    settled: bool = False,
) -> tuple[TrafficState, TrafficState]:
    """(before, after) states at the front's detectors: flow per lane and density.

    Before: the ``samples`` intervals ending one interval before each crossing; after:
    the ``samples`` intervals from one interval after it, cut at ``until_min[detector]``
    (the queue's dissolution, for the state inside it). With ``settled``, after is every
    interval from ``samples + 1`` intervals after the crossing to that cut (or the end of
    the data): the queue once it has settled, not the state just behind the front.
    ``lanes_at(x)`` gives the lanes at a detector, to turn its flow (all lanes) into flow
    per lane.
    """
    before_q: list[float] = []
    before_k: list[float] = []
    after_q: list[float] = []
    after_k: list[float] = []
    by_detector = dict(tuple(table.groupby("detector", sort=False)))
    for detector, x, t_cross in zip(
        front.detectors, front.positions_m, front.times_min, strict=True
    ):
        rows = by_detector[detector]
        t0 = rows["t_start_min"].to_numpy(dtype=float)
        q = rows["flow_veh_h"].to_numpy(dtype=float) / lanes_at(float(x))
        k = rows["density_veh_km_lane"].to_numpy(dtype=float)
        lo, hi = t_cross - (samples + 1) * interval_min, t_cross - interval_min
        before = (t0 >= lo - 1e-9) & (t0 < hi - 1e-9)
        start = t_cross + ((samples + 1) if settled else 1) * interval_min
        end = math.inf if settled else t_cross + (samples + 1) * interval_min
        if until_min is not None and math.isfinite(until_min.get(detector, math.nan)):
            end = min(end, until_min[detector] - interval_min)
        after = (t0 >= start - 1e-9) & (t0 < end - 1e-9)
        before_q.extend(q[before])
        before_k.extend(k[before])
        after_q.extend(q[after])
        after_k.extend(k[after])
    return (
        TrafficState.of(np.array(before_q), np.array(before_k)),
        TrafficState.of(np.array(after_q), np.array(after_k)),
    )


def check_front(
    table: pd.DataFrame,
    front: MeasuredFront,
    lanes_at: Callable[[float], float],
    *,
    wave: str,
    interval_min: float,
    samples: int = STATE_SAMPLES,
    until_min: Mapping[str, float] | None = None,
    settled: bool = False,
) -> ShockwaveCheck:
    """Predict a front's speed from the states on its two sides; set it beside the fit.

    Every detector sees the state on one side of the front, then the other. The jump
    condition (q_D - q_U) / (k_D - k_U) is symmetric in the two sides, so it is the same
    whether the front passes upstream (a queue's tail: "before" is the arriving traffic)
    or downstream (a queue shrinking from its tail: "before" is the queue).
    """
    before, after = front_states(
        table,
        front,
        lanes_at,
        interval_min=interval_min,
        samples=samples,
        until_min=until_min,
        settled=settled,
    )
    speed, speed_se = predicted_speed(before, after)
    return ShockwaveCheck(
        wave, front.detectors, before, after, speed, speed_se, front.speed_km_h, front.speed_se_km_h
    )


def queue_checks(
    table: pd.DataFrame,
    jams: pd.DataFrame,
    tail: MeasuredFront,
    lanes_at: Callable[[float], float],
    *,
    interval_min: float,
    samples: int = STATE_SAMPLES,
) -> list[ShockwaveCheck]:
    """The tail checks of a queue and, where it dissolves, its recovery check.

    Two tail checks: with the queue's state just behind the front (the jump condition
    proper) and with the settled queue (:func:`front_states`, ``settled``). They differ
    where a queue keeps compressing after its tail has passed: a model whose jam relaxes
    slowly to its discharge state. ``jams`` is the source's per-detector jam table
    (onsets and dissolutions).
    """
    if len(tail.detectors) < 2:  # noqa: PLR2004 - a front needs two detectors
        return []
    dissolution = dict(
        zip(jams["detector"].astype(str), jams["dissolution_min"].astype(float), strict=True)
    )
    checks = [
        check_front(
            table,
            tail,
            lanes_at,
            wave=wave,
            interval_min=interval_min,
            samples=samples,
            until_min=dissolution,
            settled=settled,
        )
        for wave, settled in ((TAIL, False), (TAIL_SETTLED, True))
    ]
    recovery = tail.recovery(jams, interval_min)
    if recovery is not None:
        checks.append(
            check_front(
                table,
                recovery,
                lanes_at,
                wave=RECOVERY,
                interval_min=interval_min,
                samples=samples,
            )
        )
    return checks


def lanes_from_table(table: pd.DataFrame) -> Callable[[float], float]:
    """Lanes at each detector estimated from its own figures: median of q / (k v).

    For a table without a topology (synthetic or observed data).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = table["flow_veh_h"] / (table["density_veh_km_lane"] * table["speed_km_h"])
    lanes = ratio.groupby(table["position_m"]).median().round().clip(lower=1)
    known = {float(x): float(n) for x, n in lanes.items() if math.isfinite(n)}
    return lambda x: known.get(float(x), 1.0)


# -- report rows ---------------------------------------------------------------------------

ROW_COLUMNS = (
    "source",
    "queue",
    "wave",
    "detectors",
    "before the front (q veh/h/lane, k veh/km/lane)",
    "after the front (q, k)",
    "predicted (km/h)",
    "measured (km/h)",
    "verdict",
)


def _fmt(value: float, se: float) -> str:
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.1f} ± {se:.1f}" if math.isfinite(se) else f"{value:.1f}"


def _state(state: TrafficState) -> str:
    if state.samples == 0:
        return "n/a"
    return (
        f"{state.flow_veh_h_lane:.0f} ± {state.flow_se:.0f}, "
        f"{state.density_veh_km_lane:.1f} ± {state.density_se:.1f} (n={state.samples})"
    )


NOT_ENOUGH_DATA = "not enough data"
AGREE_WITHIN_ERRORS = "agree within errors"
AGREE_WITHIN_SHARE = f"agree within {AGREE_RELATIVE:.0%}"
DISAGREE = "DISAGREE beyond errors"
"""The verdicts of a front (the report colours them as it does the expectations')."""


def verdict(check: ShockwaveCheck) -> str:
    """One word or phrase for the report."""
    if not (math.isfinite(check.predicted_km_h) and math.isfinite(check.measured_km_h)):
        return NOT_ENOUGH_DATA
    if check.within_errors:
        return AGREE_WITHIN_ERRORS
    if check.agrees:
        return AGREE_WITHIN_SHARE
    return DISAGREE


def _row(source: str, queue: str, check: ShockwaveCheck) -> dict[str, Any]:
    span = f"{check.detectors[-1]}..{check.detectors[0]}" if check.detectors else ""
    values = (
        source,
        queue,
        check.wave,
        span,
        _state(check.before),
        _state(check.after),
        _fmt(check.predicted_km_h, check.predicted_se_km_h),
        _fmt(check.measured_km_h, check.measured_se_km_h),
        verdict(check),
    )
    return dict(zip(ROW_COLUMNS, values, strict=True))


def shockwave_rows(
    checks: Mapping[tuple[str, str], Sequence[ShockwaveCheck]],
) -> list[dict[str, Any]]:
    """One row per front: ``checks[(source, queue name)]`` -> the report's table rows."""
    return [_row(source, queue, c) for (source, queue), found in checks.items() for c in found]


def report_rows(
    aligned: Aligned,
    jams: Mapping[str, pd.DataFrame],
    tails: Mapping[str, Mapping[str, MeasuredFront]],
    topology: Topology | None,
    *,
    samples: int = STATE_SAMPLES,
) -> list[dict[str, Any]]:
    """The report section's rows in one call: every source's queues, tail and recovery.

    ``tails[source][queue name]`` is each queue's measured tail
    (:meth:`MeasuredFront.of_queue`). Lanes come from ``topology``, else from the table.
    """
    checks: dict[tuple[str, str], list[ShockwaveCheck]] = {}
    for source in aligned.sources:
        table = aligned.table(source)
        lanes_at = topology.lanes_at if topology is not None else lanes_from_table(table)
        for name, tail in tails.get(source, {}).items():
            checks[(source, name)] = queue_checks(
                table,
                jams[source],
                tail,
                lanes_at,
                interval_min=aligned.interval_min,
                samples=samples,
            )
    return shockwave_rows(checks)
