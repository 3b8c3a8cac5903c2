"""Fundamental diagrams on a periodic one-lane ring.

Densities in veh/cell, flows in veh/cell/step, speeds in cells/step: the model's own units,
so the exact results of the theory (NaSch with vmax = 1; deterministic NaSch) compare
directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from mchca import units
from mchca.ca import kernel as _kernel
from mchca.ca.model import FAST, ModelParams
from mchca.errors import OptionError
from mchca.record.codec import write_json
from mchca.record.staging import publish_dir
from mchca.record.versions import package_versions

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence


BATCHES = 20
"""Measured steps are split into this many batches for the flow's standard error."""
MIN_RING_CELLS = 2
MAX_RING_CELLS = 1_000_000
"""Longest ring (cells): 7500 km."""
MAX_RING_VMAX = 100
"""Highest top speed on a ring (cells/step)."""
MAX_RING_STEPS = 100_000_000
"""Most measured or warm-up steps per density."""
MAX_SEED = 2**63
"""Seeds are whole numbers from 0 to 2**63 - 1."""


def _check_ring_arguments(
    *, length: int, vmax: int, R: float, alpha: float, steps: int, warmup: int
) -> None:
    """Raise an OptionError naming the first argument out of its range."""
    ranges: list[tuple[str, float, float, float, str]] = [
        ("length", length, MIN_RING_CELLS, MAX_RING_CELLS, "cells"),
        ("vmax", vmax, 1, MAX_RING_VMAX, "cells/step"),
        ("R", R, 0.0, 1.0, ""),
        ("alpha", alpha, 0.0, 1.0, ""),
        ("steps", steps, BATCHES, MAX_RING_STEPS, "steps"),
        ("warmup", warmup, 0, MAX_RING_STEPS, "steps"),
    ]
    for name, value, low, high, unit in ranges:
        if not low <= value <= high:  # NaN fails too
            where = f"from {low:g} to {high:g} {unit}".rstrip()
            raise OptionError(f"{name} {value:g}: must be {where}", name)


def ring_state(
    length: int, vehicles: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random start: ``vehicles`` distinct cells of a ``length``-cell ring, all at rest."""
    pos = np.sort(rng.choice(length, size=vehicles, replace=False)).astype(np.int64)
    return pos, np.zeros(vehicles, np.int64), np.full(vehicles, FAST, np.int64)


def ring_flow(
    *,
    length: int,
    vehicles: int,
    vmax: int,
    R: float,
    alpha: float,
    steps: int,
    warmup: int,
    rng: np.random.Generator,
    update: str = "ordered",
) -> dict[str, float]:
    """Measure one point of the fundamental diagram.

    Returns density (veh/cell), flow (veh/cell/step: cells moved per cell per step, i.e.
    density x mean speed), speed (cells/step), clamps (parallel update interventions),
    the per-step flow's standard error (batch means over 20 batches), and the steps and
    vehicle-updates it ran (warm-up included).
    """
    params = ModelParams(vmax=(vmax, vmax), alpha=(alpha, alpha), R=R, slow_share=0.0)
    antic = params.anticipation_table()
    vmax_arr = np.array(params.vmax, np.int64)
    pos, vel, typ = ring_state(length, vehicles, rng)
    counters = np.zeros(_kernel.N_COUNTERS, np.int64)
    mode = _kernel.UPDATE_ORDERED if update == "ordered" else _kernel.UPDATE_PARALLEL
    stream = _kernel.seed_stream(rng)
    _kernel.ring_advance(pos, vel, vmax_arr, antic, typ, length, R, mode, warmup, stream, counters)
    counters[:] = 0
    per_batch = max(1, steps // BATCHES)
    flows = np.empty(BATCHES)
    for b in range(BATCHES):
        moved, _ = _kernel.ring_advance(
            pos, vel, vmax_arr, antic, typ, length, R, mode, per_batch, stream, counters
        )
        flows[b] = moved / (length * per_batch)
    density = vehicles / length
    flow = float(flows.mean())
    return {
        "density": density,
        "flow": flow,
        "speed": flow / density,
        "flow_stderr": float(flows.std(ddof=1) / np.sqrt(BATCHES)),
        "clamps": int(counters[_kernel.CLAMPS]),
        "steps": warmup + per_batch * BATCHES,
        "vehicle_updates": vehicles * (warmup + per_batch * BATCHES),
    }


def fundamental_diagram(
    *,
    length: int,
    vmax: int,
    R: float,
    alpha: float,
    densities: Sequence[float],
    steps: int,
    warmup: int,
    seed: int | np.random.Generator = 1,
    update: str = "ordered",
    progress: bool = False,
) -> pd.DataFrame:
    """Flow and speed at each density on a ring (columns density, flow, speed, ...)."""
    _check_ring_arguments(length=length, vmax=vmax, R=R, alpha=alpha, steps=steps, warmup=warmup)
    if update not in {"ordered", "parallel"}:
        raise OptionError(f"update {update!r}: must be 'ordered' or 'parallel'", "update")
    if not isinstance(seed, np.random.Generator) and not 0 <= seed < MAX_SEED:
        raise OptionError(f"seed {seed}: must be a whole number from 0 to 2**63 - 1", "seed")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    rows = []
    for rho in tqdm(densities, desc="mchca fd", disable=not progress, leave=False):
        vehicles = round(rho * length)
        if not 0 < vehicles < length:
            msg = f"densities: {rho} veh/cell gives {vehicles} vehicles on {length} cells"
            raise OptionError(msg, "densities")
        rows.append(
            ring_flow(
                length=length,
                vehicles=vehicles,
                vmax=vmax,
                R=R,
                alpha=alpha,
                steps=steps,
                warmup=warmup,
                rng=rng,
                update=update,
            )
        )
    return pd.DataFrame.from_records(rows)


def write_fd(
    table: pd.DataFrame,
    out_dir: str | Path,
    options: Mapping[str, Any],
    *,
    replace: bool = False,
    wall_seconds: float | None = None,
) -> Path:
    """Write ``fd.csv`` (density, flow, speed), ``fd.png`` and ``fd.json`` (metadata).

    The metadata: options, versions, clamps per density, vehicle-updates and simulated
    seconds of all the rings, and ``wall_seconds`` (how long the measurement took, if
    given). Staged; an existing non-empty ``out_dir`` is refused unless ``replace``.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415 - plotting is optional at import time

    target = Path(out_dir)
    with publish_dir(target, replace=replace) as staging:
        table.loc[:, ["density", "flow", "speed"]].to_csv(
            staging / "fd.csv", index=False, float_format="%.6g"
        )
        fig = Figure(figsize=(9, 3.6), constrained_layout=True)
        ax_q, ax_v = fig.subplots(1, 2)
        ax_q.errorbar(table["density"], table["flow"], yerr=table["flow_stderr"], fmt="o-")
        ax_q.set_xlabel("density (veh/cell)")
        ax_q.set_ylabel("flow (veh/cell/step)")
        ax_q.set_title("fundamental diagram")
        ax_v.plot(table["density"], table["speed"], "o-")
        ax_v.set_xlabel("density (veh/cell)")
        ax_v.set_ylabel("mean speed (cells/step)")
        ax_v.set_title("speed-density")
        for ax in (ax_q, ax_v):
            ax.grid(alpha=0.3)
            ax.set_xlim(0, 1)
        fig.savefig(staging / "fd.png", dpi=120)
        write_json(
            staging / "fd.json",
            {
                "options": dict(options),
                "versions": package_versions(),
                "clamps": table["clamps"].tolist(),
                "vehicle_updates": int(table["vehicle_updates"].sum()),
                "sim_seconds": float(table["steps"].sum()) * units.STEP_S,
                "wall_seconds": wall_seconds,
            },
        )
    return target
