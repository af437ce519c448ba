"""Where the piston's waves lose height (VALIDATION.md section 6): the first-harmonic
amplitude of the volume flux Q = sum(u) s^2 / w through thin vertical slabs along the
bundled `wave_flume_2d` (1 Hz, 4 m), against linear theory's c a (c = omega / k, a half
Biesel's height), with the surface's amplitude (the top particle in the slab) and the
level gauges beside it. A gauge that misread the surface would show Q / (c eta) far
from 1; a piston that leaked or slipped would show Q low already near it.

    python benches/wavemaker_flux.py ['{"solver.method": "wcsph", "simulation.time_step": 0.0002}']

Needs the Python package (pip install ./crates/iisph-py) and numpy.
"""

import json
import math
import sys

import numpy as np

import iisph

F, DEPTH, STROKE, G = 1.0, 0.25, 0.04, 9.81
SLABS = [0.3, 0.6, 1.0, 1.5]
WINDOWS = [(2.5, 3.5), (3.0, 4.0), (4.0, 5.0)]


def dispersion(f, d):
    w = 2 * math.pi * f
    k = w * w / G
    for _ in range(100):
        k = w * w / (G * math.tanh(k * d))
    return w, k


def biesel(kd):
    return 2 * (math.cosh(2 * kd) - 1) / (math.sinh(2 * kd) + 2 * kd)


def amplitude(y, t, w):
    m = np.c_[np.sin(w * t), np.cos(w * t), np.ones_like(t)]
    c = np.linalg.lstsq(m, y, rcond=None)[0]
    return math.hypot(c[0], c[1])


def main():
    overrides = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
    sim = iisph.Simulation("wave_flume_2d", backend="rayon", overrides={"simulation.end_time": 6.0, **overrides})
    s = float(overrides.get("simulation.spacing", 0.01))  # the bundled scene's spacing unless overridden
    w, k = dispersion(F, DEPTH)
    a = STROKE * biesel(k * DEPTH) / 2
    c = w / k
    rows = []
    while sim.time < 5.0 - 1e-9:
        sim.advance_to(min(5.0, sim.time + 0.02))
        live = sim.live()
        x, v = sim.positions[live], sim.velocities[live]
        row = [sim.time]
        for x0 in SLABS:
            slab = np.abs(x[:, 0] - x0) < s
            row += [float(v[slab, 0].sum() * s * s / (2 * s)), float(x[slab, 1].max() + s / 2)]
        p = sim.probes()
        rows.append(row + [p["gauge_1m"], p["gauge_1.5m"]])
    r = np.array(rows)
    print(f"linear theory: a = {a * 1000:.2f} mm, c a = {c * a:.5f} m^2/s")
    for lo, hi in WINDOWS:
        m = (r[:, 0] > lo) & (r[:, 0] <= hi)
        t = r[m, 0]
        q = [amplitude(r[m, 1 + 2 * i], t, w) / (c * a) for i in range(len(SLABS))]
        eta = [amplitude(r[m, 2 + 2 * i], t, w) / a for i in range(len(SLABS))]
        gauges = [amplitude(r[m, 1 + 2 * len(SLABS) + j], t, w) / a for j in range(2)]
        print(f"t {lo}-{hi} s: Q / (c a) at x = {SLABS}: {[round(x, 3) for x in q]}; "
              f"eta / a: {[round(x, 3) for x in eta]}; gauges 1 m, 1.5 m: {[round(x, 3) for x in gauges]}")


if __name__ == "__main__":
    main()
