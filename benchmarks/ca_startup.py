"""Where ``mchca run`` on the default topology spends its time outside the CA kernel.

Each repeat starts fresh processes (numba's cache and the toll calibration's cache warm:
one untimed run first) and prints, in seconds:

* ``import``: ``import mchca.cli.main`` in a fresh interpreter (what every command pays);
* a run of ``mchca.cli.main.main(["run", ...])`` in a child process whose kernel entry
  (``_model._advance_road``) and the run record's writer are wrapped by timers:
  ``run imports`` (the modules the run needs beyond ``mchca.cli.main``), ``to kernel`` (from
  the command's start to the first kernel call: topology, road layout, toll), ``numba load``
  (the first call's dispatch: loading the cached machine code), ``kernel`` (the compiled
  kernel proper, every call), ``driver`` (Python between kernel calls), ``after`` (from the
  last kernel call to the record: trips, metrics, tables), ``write`` (the run record) and
  ``start+exit`` (the child's wall time before its first line and after ``main``
  returned: the interpreter's start and end) and ``outside`` (the child's whole wall time
  less ``kernel``);
* ``mchca run``: the plain command's wall time from a subprocess.

Prints figures only. ``--repeat N`` (default 3). To time another checkout with this venv,
put its root first on ``PYTHONPATH`` (numba caches beside that checkout's sources).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

_BIN = Path(sys.executable).parent
_PHASES = ("run imports", "to kernel", "numba load", "kernel", "driver", "after", "write")


def _child(out: str) -> None:
    """One instrumented ``mchca run``; prints its phases as JSON on stdout's last line."""
    t0 = time.perf_counter()
    import mchca.cli.main as cli  # noqa: PLC0415 - the import is what is timed

    t_import = time.perf_counter()
    from mchca.ca import kernel as _kernel  # noqa: PLC0415 - timed as the run's imports
    from mchca.ca import model as _model  # noqa: PLC0415
    from mchca.record import run as _record  # noqa: PLC0415 - timed as the run's imports

    t_modules = time.perf_counter()
    kernel = _kernel.advance_road
    calls: list[tuple[float, float]] = []
    load = [0.0]

    def timed_kernel(*args: Any) -> None:  # noqa: ANN401 - the kernel's own arguments
        if not calls:
            start = time.perf_counter()
            kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))
            load[0] = time.perf_counter() - start
        start = time.perf_counter()
        kernel(*args)
        calls.append((start, time.perf_counter()))

    # the writer; before the CA's record became columns (main at c9224ad), RunRecord.write
    owner: Any = _record if hasattr(_record, "_write_record") else _record.RunRecord
    name = "_write_record" if owner is _record else "write"
    write = getattr(owner, name)
    wrote: list[float] = []

    def timed_write(*args: Any, **kwargs: Any) -> Any:  # noqa: ANN401 - the writer's own
        wrote.append(time.perf_counter())
        result = write(*args, **kwargs)
        wrote.append(time.perf_counter())
        return result

    _model._advance_road = timed_kernel  # noqa: SLF001 - the benchmark wraps the entry
    setattr(owner, name, timed_write)
    t_main = time.perf_counter()
    status = cli.main(["run", "--out", out, "--quiet", "--force"])
    t_end = time.perf_counter()
    kernel_s = sum(b - a for a, b in calls)
    first = calls[0][0] - load[0]
    phases = {
        "import": t_import - t0,
        "run imports": t_modules - t_import,
        "to kernel": first - t_main,
        "numba load": load[0],
        "kernel": kernel_s,
        "driver": calls[-1][1] - calls[0][0] - kernel_s,
        "after": wrote[0] - calls[-1][1],
        "write": wrote[1] - wrote[0],
        "calls": len(calls),
        "status": status,
        "inside": t_end - t0,
    }
    sys.stdout.write("\n" + json.dumps(phases) + "\n")


def _wall(command: list[str]) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(command, check=True, capture_output=True, text=True)  # noqa: S603
    return time.perf_counter() - start, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--child", metavar="OUT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(args.child)
        return
    python = sys.executable
    import_code = "import time; t = time.perf_counter(); import mchca.cli.main; "
    import_code += "print(time.perf_counter() - t)"
    with tempfile.TemporaryDirectory() as scratch:
        out = str(Path(scratch) / "run")
        plain = [str(_BIN / "mchca"), "run", "--out", out, "--quiet", "--force"]
        _wall(plain)  # numba's cache and the toll calibration's, warm
        print("repeat  import  " + "  ".join(_PHASES) + "  start+exit  outside  mchca-run (s)")
        for repeat in range(1, args.repeat + 1):
            _, text = _wall([python, "-c", import_code])
            import_s = float(text.split()[-1])
            wall, text = _wall([python, __file__, "--child", out])
            phases: dict[str, Any] = json.loads(text.strip().splitlines()[-1])
            run_s, _ = _wall(plain)
            cells = "  ".join(f"{phases[p]:{len(p)}.3f}" for p in _PHASES)
            ends = wall - phases["inside"]
            outside = wall - phases["kernel"]
            print(
                f"{repeat:6d}  {import_s:6.3f}  {cells}  {ends:10.3f}  {outside:7.3f}  {run_s:9.3f}"
            )
    load = os.getloadavg()[0]
    print(f"kernel calls: {phases['calls']}; machine load (1-min average): {load:.2f}")


if __name__ == "__main__":
    main()
