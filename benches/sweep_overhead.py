"""The sweep engine's cost (issue 28): 32 tiny runs (hydrostatic_2d, 400 particles, 3
frames; 32 values of solver.eta) run three ways, interleaved over rounds so that the
machine's drift falls on all three alike:

- a loop of `iisph run` subprocesses, one after another (what a shell loop does);
- iisph.sweep on a LocalCluster of 1 worker;
- iisph.sweep on a LocalCluster of 2 workers.

Each sweep's time includes starting and closing its cluster and the 32 `--print-scene`
calls that key the runs. Also a 2-worker sweep of 8 longer runs (1 500 frames at spacing
0.025, ~2 s each) against 1 worker: the throughput of work that is not overhead.

    IISPH_BIN=target/release/iisph python benches/sweep_overhead.py [ROUNDS]
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import iisph

BIN = os.environ.get("IISPH_BIN", "target/release/iisph")
os.environ["IISPH_BIN"] = str(Path(BIN).resolve())
ETAS = [0.001 + 0.0003 * i for i in range(32)]
TINY = {"scene": "hydrostatic_2d", "frames": 3, "axis": [{"key": "solver.eta", "values": ETAS}]}
LONG = {"scene": "hydrostatic_2d", "frames": 1500, "set": {"simulation.spacing": 0.025},
        "axis": [{"key": "solver.eta", "values": ETAS[:8]}]}


def loop(tmp):
    for i, eta in enumerate(ETAS):
        subprocess.run([BIN, "run", "hydrostatic_2d", "--backend", "rayon", "--threads", "1", "--frames", "3",
                        "--set", f"solver.eta={eta!r}", "--out", f"{tmp}/loop{i}"], check=True, capture_output=True)


def timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    res = {k: [] for k in ("loop", "sweep1", "sweep2", "long1", "long2")}
    for r in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            res["loop"].append(timed(lambda: loop(tmp)))
            res["sweep1"].append(timed(lambda: iisph.sweep(TINY, f"{tmp}/s1", workers=1, progress=False)))
            res["sweep2"].append(timed(lambda: iisph.sweep(TINY, f"{tmp}/s2", workers=2, progress=False)))
            res["long1"].append(timed(lambda: iisph.sweep(LONG, f"{tmp}/l1", workers=1, progress=False)))
            res["long2"].append(timed(lambda: iisph.sweep(LONG, f"{tmp}/l2", workers=2, progress=False)))
        print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1]:.2f} s" for k, v in res.items()), flush=True)
    med = {k: sorted(v)[len(v) // 2] for k, v in res.items()}
    print(f"median of {rounds}: " + ", ".join(f"{k} {v:.2f} s" for k, v in med.items()))
    print(f"per tiny run: loop {1e3 * med['loop'] / 32:.0f} ms, sweep on 1 worker {1e3 * med['sweep1'] / 32:.0f} ms, "
          f"on 2 workers {1e3 * med['sweep2'] / 32:.0f} ms; engine overhead per run on 1 worker "
          f"{1e3 * (med['sweep1'] - med['loop']) / 32:.0f} ms")
    print(f"8 runs of ~2 s: 1 worker {med['long1']:.1f} s, 2 workers {med['long2']:.1f} s, "
          f"throughput x{med['long1'] / med['long2']:.2f}")


if __name__ == "__main__":
    main()
