"""How fast the initial-state generator reaches the target solid fractions (granseg.initial; measured by
granseg.bench.packing).

For each built-in case: the periodic window (default length, and 16 periods for the scaling studies) at the
fully developed fractions (Fig 6) and the full race track at the cell means (Table 2). Prints a table and writes
benchmarks/results/initial_state.json. Times are wall-clock seconds on this machine (numba kernels compiled and
cached by a warm-up call first); `load` is the 1-minute load average, since the machine is shared.

    .venv/bin/python benchmarks/initial_state.py
"""
import json
import os
import platform
from pathlib import Path

from granseg.bench.packing import packing_speed

OUT = Path(__file__).resolve().parent / "results" / "initial_state.json"


def main():
    rows = packing_speed(progress=print)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                               "rows": rows}, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
