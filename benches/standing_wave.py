#!/usr/bin/env python3
"""A 2D linear standing wave (first sloshing mode) in a closed tank, ours against
SPlisHSPlasH's IISPH: does the wave lose height as fast in the C++ reference code as in
ours (VALIDATION.md section 6: the flume's waves lose 12-15 % a metre)?

    python3 -m venv /tmp/sph-venv && /tmp/sph-venv/bin/pip install pysplishsplash==2.19.0 numpy
    XDG_RUNTIME_DIR=/tmp /tmp/sph-venv/bin/python benches/standing_wave.py \
        --spacings 0.01,0.005 --viscosities 1e-4,0 --solvers ours,sph --until 8.5

(`--iisph` names our binary, default target/release/iisph; `--solvers ours` needs no
pysplishsplash, only numpy.) One run at a time: ours on `--threads` (2) rayon threads,
SPlisHSPlasH on `--sph-threads` (1) OpenMP thread (2 ran 6x slower on a 2-core host).

The case: a tank L = 1 m long (`--length`), water d = 0.25 m deep (`--depth`), the free
surface started at rest as eta(x) = a cos(pi x / L), a = 0.02 m (`--amp`). Linear theory:
omega^2 = g k tanh(k d), k = pi / L, no damping (inviscid; slip walls). The surface is
built on the lattice: one fluid block per column of particles, one spacing wide, its top
at round((d + a cos(pi x_c / L)) / s) s (x_c the column's centre).

Both solvers get the same particles: our scene (written here, one `[[fluid]]` block per
column) is run by `iisph run`, and its frame_00000.ply is what SPlisHSPlasH starts from
(bgeo file, z = 0, `sim2D`); the walls are our wall lattice (2 layers, floor and two side
walls, open top) with our calibrated Akinci volumes V_b = 0.84 / sum_k W_bk set into
SPlisHSPlasH after its own initialisation (the throw-away step of benches/splishsplash.py).
Same kernel (cubic spline, 2D normalisation, support 2 s), particle volume s^2, fixed
time step (`cflMethod` 0), IISPH (omega 0.5, min 2 / max 100 iterations), maxError 0.1 %
(our eta 0.1 %), gravity 9.81. Viscosity: SPlisHSPlasH's "Standard" (the same Monaghan
Laplacian, factor 2 (d + 2) = 8 in 2D, fluid-fluid only, viscosityBoundary 0) with the
same nu as our artificial_viscosity; nu = 0 switches it off (viscosityMethod 0). XSPH off.

The measurement is the same function for both, applied to fluid positions every
`--sample` (0.02) s: our `level` probe (crates/iisph-core/src/probes.rs, re-implemented
here in numpy and checked against our probes.csv) at 19 gauges from 0.05 L to 0.95 L.
From them: (1) the point signal (eta(0.05 L) - eta(0.95 L)) / (2 cos(0.05 pi)), (2) the
mode amplitude A1, a least-squares fit of c0 + A1 cos(pi x/L) + A2 cos(2 pi x/L) +
A3 cos(3 pi x/L) to the 19 levels. Each signal's extrema (parabolic interpolation) give
the period (twice the mean spacing of successive extrema) and the decay (a line through
ln|extremum| against time: gamma; log decrement delta = gamma T, ratio per period
exp(-delta)); the extremum at t = 0 is left out. A damped-cosine fit (variable projection,
grid refined) of A1 is printed too.

`--boundary-pressure` and `--wall-sampling` set ours' solver.boundary_pressure and
domain.wall_sampling (VALIDATION.md section 6b): at s 0.01, dt 2 ms, nu 1e-4 the ratio
per period is 0.737 (mirrored, 1), 0.853 (mirrored, 2), 0.600 (extrapolated, 1) and 0.923
(extrapolated, 2, the wave flume's setting).
`--set KEY=VALUE` (repeatable) passes a scene override to ours' `iisph run` (VALIDATION.md
section 6c). Since session 44 our 2D particle mass is rho0 s^2 over the kernel's lattice
sum (1.000862), 0.086 % under SPlisHSPlasH's rho0 s^2: its water starts that much
compressed. `--reanalyse` prints the table again from the levels kept in --work (no runs);
`--sph-boundary-volume akinci` keeps SPlisHSPlasH's own boundary volumes (1 / sum W, 1.19
times ours at a flat wall); `--time-steps` sets dt per spacing (default 0.2 s/m x s).

Measured 2026-12-24 (8.5 s, 2-core host shared with other work, ours rayon 2 threads,
SPlisHSPlasH 1 thread; ratio per period of the mode amplitude over the first 4 periods):
s 0.01, dt 2 ms: ours 0.737 (nu 1e-4) / 0.751 (nu 0), SPlisHSPlasH 0.681 / 0.659;
s 0.01, dt 1 ms, nu 1e-4: ours 0.743, SPlisHSPlasH 0.744; s 0.005, dt 1 ms: ours 0.840 /
0.844, SPlisHSPlasH 0.837 / 0.800. SPlisHSPlasH with its own boundary volumes: 0.809 (s
0.01, dt 2 ms) and 0.886 (s 0.005). Periods 0-4 % under the linear theory's 1.398 s.

Hidden subcommand: `standing_wave.py _sph_worker CONFIG.json` (one SPlisHSPlasH run).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

# The peer benchmark's helpers: its constants, the PLY types, the bgeo and box writers.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from splishsplash import PLY_TYPES, ROOT, run_worker, start_simulator, write_bgeo, write_box_obj  # noqa: E402
G = 9.81
f32 = np.float32

# ----------------------------------------------------------------------------------------
# Geometry and kernel (ours: 2D cubic spline, support h = 2 s, sigma = 40 / (7 pi h^2))
# ----------------------------------------------------------------------------------------


def cubic_w2(r, h):
    q = np.asarray(r, np.float64) / h
    sigma = 40.0 / (7.0 * math.pi * h * h)
    return np.where(q <= 0.5, sigma * (6.0 * q * q * (q - 1.0) + 1.0),
                    np.where(q <= 1.0, sigma * 2.0 * np.clip(1.0 - q, 0, None) ** 3, 0.0))


def columns(s, L, d, a):
    """Heights (in spacings) of the fluid columns: round((d + a cos(pi x_c / L)) / s)."""
    n = int(round(L / s))
    xc = (np.arange(n) + 0.5) * s
    return [int(round((d + a * math.cos(math.pi * x / L)) / s)) for x in xc]


def scene_toml(s, L, d, a, dt, nu, until, sample, gauges, top=0.5, boundary="mirrored", sampling=1):
    spf = int(round(sample / dt))
    lines = [
        "# written by benches/standing_wave.py: first sloshing mode in a closed 2D tank",
        f'description = "standing wave L={L} d={d} a={a} s={s}"',
        "", "[simulation]", "dimensions = 2", f"spacing = {s!r}", f"time_step = {dt!r}",
        f"steps_per_frame = {spf}", f"end_time = {until!r}", f"artificial_viscosity = {nu!r}",
        "", "[solver]", 'method = "iisph"', "eta = 0.001", f'boundary_pressure = "{boundary}"',
        "", "[domain]", "min = [0.0, 0.0]", f"max = [{L!r}, {top!r}]", f"wall_sampling = {sampling}", "",
    ]
    for i, m in enumerate(columns(s, L, d, a)):
        x0, x1, y1 = round(i * s, 9), round((i + 1) * s, 9), round(m * s, 9)
        lines += ["[[fluid]]", f"min = [{x0!r}, 0.0]", f"max = [{x1!r}, {y1!r}]", ""]
    for j, gx in enumerate(gauges):
        lines += ["[[probe]]", f'name = "g{j:02d}"', 'kind = "level"', f"position = [{gx!r}, 0.0]", ""]
    return "\n".join(lines)


def wall_particles(s, L, top, layers=2):
    """Scene::build's 2D walls: lattice points (i + 0.5, j + 0.5) s, i in -l..n0+l, j in
    -l..n1, outside the domain; and our calibrated volumes c / sum_k W_bk (c for a flat
    wall of `layers` lines, wall_calibration)."""
    s32 = f32(s)
    n0 = int(np.ceil(f32(L) / s32 - f32(1e-3)))
    n1 = int(np.ceil(f32(top) / s32 - f32(1e-3)))
    I, J = np.meshgrid(np.arange(-layers, n0 + layers), np.arange(-layers, n1), indexing="xy")
    inside = (I >= 0) & (I < n0) & (J >= 0)
    I, J = I[~inside], J[~inside]
    x = np.stack([(I.astype(f32) + f32(0.5)) * s32, (J.astype(f32) + f32(0.5)) * s32,
                  np.zeros(len(I), f32)], 1).astype(f32)
    h = 2.0 * s
    occ = np.zeros((n1 + layers + 4, n0 + 2 * layers + 4), bool)
    occ[2 + J + layers, 2 + I + layers] = True
    total = np.zeros(occ.shape)
    for oj in range(-2, 3):
        for oi in range(-2, 3):
            w = float(cubic_w2(s * math.hypot(oi, oj), h))
            if w:
                total += w * np.roll(np.roll(occ, -oj, 0), -oi, 1)
    cal = sum(float(cubic_w2(s * math.hypot(i, k), h)) for k in range(layers) for i in range(-2, 3)) * s * s
    vol = cal / total[2 + J + layers, 2 + I + layers]
    return x, vol.astype(f32), cal


# ----------------------------------------------------------------------------------------
# Measurement (the same for both solvers): our level probe, then mode fits
# ----------------------------------------------------------------------------------------


def level(x, y, gx, s, floor=0.0):
    """probes.rs `level`: integral of c(y') = sum_j s^2 W(|q(y') - x_j|) along the vertical
    line at gx, from floor - h + step/2 in steps of s/8, up to the first y' > floor where
    c < 0.01 (the sum is taken in f32 there; here in f64)."""
    h = 2.0 * s
    d2 = (x - gx) ** 2
    m = d2 < h * h
    py, pd2 = y[m].astype(np.float64), d2[m].astype(np.float64)
    step = 0.125 * s
    top = (py.max() if len(py) else floor) + h + step
    ys = floor - h + 0.5 * step + step * np.arange(int((top - floor + h) / step) + 2)
    r = np.sqrt(pd2[None, :] + (py[None, :] - ys[:, None]) ** 2)
    c = (s * s * cubic_w2(r, h)).sum(1)
    stop = np.nonzero((ys > floor) & (c < 0.01))[0]
    k = stop[0] if len(stop) else len(ys)
    return float(c[:k].sum() * step)


def levels(xy, gauges, s):
    return np.array([level(xy[:, 0], xy[:, 1], g, s) for g in gauges])


def mode_fit(lv, gauges, L):
    g = np.asarray(gauges)
    m = np.c_[np.ones_like(g), np.cos(math.pi * g / L), np.cos(2 * math.pi * g / L), np.cos(3 * math.pi * g / L)]
    return np.linalg.lstsq(m, lv, rcond=None)[0]


def extrema(t, y):
    """Interior local extrema of |y| between sign changes, parabolic-interpolated:
    (times, values)."""
    ts, vs = [], []
    for k in range(1, len(y) - 1):
        if (y[k] - y[k - 1]) * (y[k + 1] - y[k]) < 0 or (y[k] == y[k - 1]):
            if abs(y[k]) < 0.2 * np.abs(y).max():
                continue  # small wiggles near a zero crossing
            a, b, c = y[k - 1], y[k], y[k + 1]
            den = a - 2 * b + c
            off = 0.5 * (a - c) / den if den != 0 else 0.0
            off = max(-1.0, min(1.0, off))
            dt = t[k + 1] - t[k]
            ts.append(t[k] + off * dt)
            vs.append(b - 0.25 * (a - c) * off)
    # keep one extremum per half period: merge those of equal sign close together
    out_t, out_v = [], []
    for tt, vv in zip(ts, vs):
        if out_v and np.sign(vv) == np.sign(out_v[-1]):
            if abs(vv) > abs(out_v[-1]):
                out_t[-1], out_v[-1] = tt, vv
            continue
        out_t.append(tt)
        out_v.append(vv)
    return np.array(out_t), np.array(out_v)


def decay(t, y, until=None, after=0.0):
    """Period, gamma, log decrement and ratio per period from the extrema after `after` s
    (the start's transient; t = 0 always left out) and up to `until` s where given."""
    te, ve = extrema(t, y)
    keep = (te > max(after, 0.25 * (t[1] - t[0]) + t[0])) & (te <= (until if until is not None else np.inf))
    te, ve = te[keep], ve[keep]
    if len(te) < 3:
        return None
    period = 2.0 * np.polyfit(np.arange(len(te)), te, 1)[0]
    slope, icpt = np.polyfit(te, np.log(np.abs(ve)), 1)
    gamma = -slope
    delta = gamma * period
    # the first and the last full period's ratio too (extrema two apart)
    r = np.abs(ve[2:]) / np.abs(ve[:-2])
    return {"period": period, "gamma": gamma, "delta": delta, "ratio": math.exp(-delta),
            "n_extrema": len(te), "A_first": float(abs(ve[0])), "A_last": float(abs(ve[-1])),
            "t_last": float(te[-1]), "ratio_first": float(r[0]), "ratio_last": float(r[-1]),
            "extrema": list(zip(te.round(4).tolist(), ve.round(6).tolist()))}


def damped_fit(t, y):
    """y ~ e^{-g t} (b1 cos w t + b2 sin w t) + b0: least squares over (w, g) by a grid
    refined five times (variable projection)."""
    def resid(w, g):
        e = np.exp(-g * t)
        m = np.c_[e * np.cos(w * t), e * np.sin(w * t), np.ones_like(t)]
        c, res, *_ = np.linalg.lstsq(m, y, rcond=None)
        return float(np.sum((m @ c - y) ** 2)), c
    w0, g0, dw, dg = 4.5, 0.05, 1.5, 0.3
    for _ in range(6):
        best = None
        for w in np.linspace(w0 - dw, w0 + dw, 31):
            for g in np.linspace(max(-0.2, g0 - dg), g0 + dg, 31):
                r, c = resid(w, g)
                if best is None or r < best[0]:
                    best = (r, w, g, c)
        _, w0, g0, _ = best
        dw, dg = dw / 6, dg / 6
    r, c = resid(w0, g0)
    T = 2 * math.pi / w0
    return {"period": T, "gamma": g0, "delta": g0 * T, "ratio": math.exp(-g0 * T),
            "A0": float(math.hypot(c[0], c[1])), "rms": math.sqrt(r / len(t))}


def theory(L, depth):
    k = math.pi / L
    w = math.sqrt(G * k * math.tanh(k * depth))
    return 2 * math.pi / w


# ----------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------

def read_ply(path):
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n, props, current, t = None, [], None, None
    for line in header[2:]:
        w = line.split()
        if not w:
            continue
        if w[0] == "comment" and "time" in w:
            t = float(w[w.index("time") + 1])
        if w[0] in ("comment", "obj_info", "end_header"):
            continue
        if w[0] == "element":
            current = w[1]
            if current == "vertex":
                n = int(w[2])
        elif w[0] == "property" and current == "vertex":
            props.append((w[2], PLY_TYPES[w[1]]))
    a = np.frombuffer(data, dtype=np.dtype(props), count=n, offset=end)
    return np.stack([a["x"], a["y"], a["z"]], 1).astype(f32), t


def sph_worker(config_path):
    with open(config_path) as f:
        cfg = json.load(f)
    import pysplishsplash as sph

    work = cfg["work"]
    s = cfg["spacing"]
    r = 0.5 * s
    dt = cfg["time_step"]
    steps = cfg["steps"]
    every = cfg["sample_every"]
    nu = cfg["viscosity"]
    scene = {
        "Configuration": {
            "sim2D": True, "particleRadius": r, "timeStepSize": dt, "cflMethod": 0,
            "simulationMethod": 3, "boundaryHandlingMethod": 0, "gravitation": [0.0, -G, 0.0],
            "kernel": 0, "gradKernel": 0, "minIterations": 2, "maxIterations": 100,
            "maxError": cfg["max_error_percent"], "stopAt": (steps - 0.5) * dt,
            "numberOfStepsPerRenderUpdate": 1, "enablePartioExport": False, "enableVTKExport": False,
            "enableRigidBodyExport": False, "enableStateExport": False, "enableZSort": True,
        },
        "Materials": [{
            "id": "Fluid", "density0": 1000.0, "viscosityMethod": 1 if nu > 0 else 0, "viscosity": nu,
            "viscosityBoundary": 0.0, "xsph": 0.0, "xsphBoundary": 0.0, "maxEmitterParticles": 0,
        }],
        "RigidBodies": [{
            "geometryFile": "box.obj", "particleFile": "boundary.bgeo", "translation": [0, 0, 0],
            "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": [1, 1, 1], "isDynamic": False,
            "isWall": True,
        }],
        "FluidModels": [{"id": "Fluid", "particleFile": "fluid.bgeo", "translation": [0, 0, 0], "scale": [1, 1, 1]}],
    }
    base, sim, fm, ts, tm = start_simulator(sph, scene, work, (steps - 0.5) * dt)
    n = fm.numActiveParticles()
    # the JSON's maxError / iteration bounds do not reach the time step here (it reads back
    # its default 0.01 %): set them through the API and read them back
    ts.setValueFloat(sph.TimeStepIISPH.MAX_ERROR, cfg["max_error_percent"])
    ts.setValueUInt(sph.TimeStepIISPH.MIN_ITERATIONS, 2)
    ts.setValueUInt(sph.TimeStepIISPH.MAX_ITERATIONS, 100)
    facts = {"fluid_particles": n, "sim2D": bool(sim.is2DSimulation()),
             "kernel_method": sim.getKernel(), "grad_kernel_method": sim.getGradKernel(),
             "simulation_method": sim.getSimulationMethod(), "time_step_class": type(ts).__name__,
             "time_step_size": tm.getTimeStepSize(), "cfl_method": sim.getValueInt(sph.Simulation.CFL_METHOD),
             "boundary_handling": int(sim.getBoundaryHandlingMethod()),
             "max_error": ts.getValueFloat(sph.TimeStepIISPH.MAX_ERROR),
             "min_iterations": ts.getValueUInt(sph.TimeStepIISPH.MIN_ITERATIONS),
             "max_iterations": ts.getValueUInt(sph.TimeStepIISPH.MAX_ITERATIONS),
             "support_radius": sim.getSupportRadius(), "default_volume": fm.getVolume(0)}
    # particle volume s^2 (initMasses: V = c (2r)^2; 0.8 in this release's 2D branch)
    target = s ** 2
    c = fm.getVolume(0) / (2.0 * r) ** 2
    facts["volume_factor_c"] = c
    if abs(fm.getVolume(0) / target - 1.0) > 1e-6:
        sim.setParticleRadius(0.5 * (target / c) ** 0.5)
        fm.setDensity0(1000.0)
        sim.setParticleRadius(r)
    facts.update(volume=fm.getVolume(0), mass=fm.getMass(0), particle_radius=sim.getParticleRadius(),
                 support_radius_after=sim.getSupportRadius())
    visc = fm.getViscosityBase()
    facts["viscosity_method"] = fm.getViscosityMethod()
    if visc is not None:
        visc.setValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT, nu)
        visc.setValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT_BOUNDARY, 0.0)
        facts["viscosity"] = visc.getValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT)
        facts["viscosity_class"] = type(visc).__name__
    for name in ("getSurfaceTensionMethod", "getVorticityMethod", "getDragMethod", "getElasticityMethod"):
        if hasattr(fm, name):
            facts[name] = getattr(fm, name)()
    xsph = getattr(fm, "getXSPH", lambda: None)()
    if xsph is not None:
        try:
            facts["xsph_params"] = {xsph.getParameter(i).getName(): xsph.getValueFloat(i)
                                    for i in range(xsph.numParameters()) if xsph.getType(i) == xsph.FLOAT}
        except Exception as e:  # noqa: BLE001
            facts["xsph_params"] = str(e)
    bvol = np.fromfile(os.path.join(work, "boundary_volume.f32"), "<f4")
    bpos = np.fromfile(os.path.join(work, "boundary.f32"), "<f4").reshape(-1, 3)
    fm.setNumActiveParticles(0)  # the throw-away step moves nothing
    state = {"k": 0}
    times, snaps, iters = [], [], []

    def positions():
        return np.array(fm.getFieldBuffer("position"), copy=True).reshape(-1, 3)[:n]

    def callback():
        k = state["k"]
        if k == 0:
            nb = 0
            for b in range(sim.numberOfBoundaryModels()):
                bm = sim.getBoundaryModel(b)
                m = bm.numberOfParticles()
                bx = np.array([bm.getPosition(i) for i in range(m)], np.float64).reshape(m, 3)
                own = np.array([bm.getVolume(i) for i in range(m)], np.float64)
                facts["sph_own_boundary_volume_median"] = float(np.median(own))
                # ours by position (lattice key)
                key = lambda p: np.rint(p[:, 0] / s * 2).astype(np.int64) * 100000 + np.rint(p[:, 1] / s * 2).astype(np.int64)
                kr = key(bpos.astype(np.float64))
                order = np.argsort(kr)
                pos = np.searchsorted(kr[order], key(bx))
                pos = np.minimum(pos, len(kr) - 1)
                if not (kr[order][pos] == key(bx)).all():
                    raise RuntimeError("boundary particles not on our wall lattice")
                ours = bvol[order][pos]
                if cfg["boundary_volume"] == "ours":
                    for i in range(m):
                        bm.setVolume(i, float(ours[i]))
                facts["boundary_volume_ours_over_sph_median"] = float(np.median(ours / own))
                nb += m
            facts["boundary_particles"] = nb
            fm.setNumActiveParticles(n)
            tm.setTime(0.0)
            times.append(0.0)
            snaps.append(positions()[:, :2].astype(f32))
        else:
            iters.append(ts.getNumIterations())
            if k % every == 0:
                times.append(tm.getTime())
                snaps.append(positions()[:, :2].astype(f32))
        state["k"] = k + 1

    base.setTimeStepCB(callback)
    t0 = time.time()
    base.runSimulation()
    facts["wall_s"] = time.time() - t0
    facts["steps_run"] = state["k"] - 1
    facts["sim_time"] = tm.getTime()
    facts["mean_iterations"] = float(np.mean(iters)) if iters else None
    xs = positions()
    facts["max_abs_z"] = float(np.abs(xs[:, 2]).max())
    np.save(os.path.join(work, "positions.npy"), np.stack(snaps))
    np.save(os.path.join(work, "times.npy"), np.array(times))
    with open(os.path.join(work, "result.json"), "w") as f:
        json.dump({"facts": facts}, f)
    base.cleanup()


# ----------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------


def gauges_for(L):
    return [round(L * (0.05 + 0.05 * j), 6) for j in range(19)]


def analyse(times, frames, s, L, gauges):
    """frames: iterable of (N, >=2) positions. Returns the per-frame levels (nf, ng)."""
    return np.array([levels(np.asarray(xy, np.float64), gauges, s) for xy in frames])


def summarise(times, lv, gauges, L, depth_theory):
    times = np.asarray(times)
    coef = np.array([mode_fit(row, gauges, L) for row in lv])
    point = (lv[:, 0] - lv[:, -1]) / (2 * math.cos(0.05 * math.pi))
    a1 = coef[:, 1]
    mean_depth = float(coef[:, 0].mean())
    T = theory(L, mean_depth)
    # extrema before 0.3 T are the start's transient (the first true one is at T / 2)
    res = {"mean_depth": mean_depth, "T_theory": T, "A1_0": float(a1[0]),
           "point": decay(times, point, after=0.3 * T), "mode": decay(times, a1, after=0.3 * T),
           "fit": damped_fit(times, a1),
           # the same window for every run: the extrema of the first four periods
           "mode4": decay(times, a1, until=4.0 * T + 0.1, after=0.3 * T),
           "point4": decay(times, point, until=4.0 * T + 0.1, after=0.3 * T),
           "A1_t": [float(v) for v in a1],
           "A2_rms": float(np.sqrt(np.mean(coef[:, 2] ** 2))), "A3_rms": float(np.sqrt(np.mean(coef[:, 3] ** 2)))}
    return res


def run_ours(args, s, dt, nu, work):
    os.makedirs(work, exist_ok=True)
    gauges = gauges_for(args.length)
    scene = os.path.join(work, "scene.toml")
    with open(scene, "w") as f:
        f.write(scene_toml(s, args.length, args.depth, args.amp, dt, nu, args.until, args.sample, gauges,
                           boundary=args.boundary_pressure, sampling=args.wall_sampling))
    out = os.path.join(work, "out")
    cmd = [args.iisph, "run", scene, "--backend", "rayon", "--threads", str(args.threads), "--out", out,
           "--overwrite", "--ply-every", "1"]
    for kv in args.set:
        cmd += ["--set", kv]
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, XDG_RUNTIME_DIR="/tmp"))
    wall = time.time() - t0
    with open(os.path.join(work, "run.log"), "w") as f:
        f.write(" ".join(cmd) + "\n" + p.stdout + p.stderr)
    if p.returncode != 0:
        sys.exit(f"iisph run failed ({p.returncode}): {p.stderr[-2000:]}")
    plys = sorted(n for n in os.listdir(out) if n.startswith("frame_") and n.endswith(".ply"))
    times, frames = [], []
    for name in plys:
        x, t = read_ply(os.path.join(out, name))
        times.append(t if t is not None else int(name[6:11]) * args.sample)
        frames.append(x)
    lv = analyse(times, frames, s, args.length, gauges)
    # check the numpy level against our probes.csv (same frames)
    probe = np.genfromtxt(os.path.join(out, "probes.csv"), delimiter=",", names=True)
    cols = [f"g{j:02d}" for j in range(len(gauges))]
    pl = np.stack([probe[c] for c in cols], 1)
    check = float(np.abs(pl[: len(lv)] - lv[: len(pl)]).max()) if len(pl) == len(lv) else float("nan")
    with open(os.path.join(out, "summary.json")) as f:
        summ = json.load(f)
    np.save(os.path.join(work, "levels.npy"), lv)
    np.save(os.path.join(work, "times.npy"), np.array(times))
    if not args.keep:
        for name in plys[1:]:
            os.remove(os.path.join(out, name))
    return {"times": times, "levels": lv, "wall_s": wall, "fluid_particles": len(frames[0]),
            "x0": frames[0], "probe_check": check, "summary": summ}


def run_sph(args, s, dt, nu, work, x0):
    os.makedirs(work, exist_ok=True)
    bx, bvol, cal = wall_particles(s, args.length, 0.5)
    write_bgeo(os.path.join(work, "fluid.bgeo"), np.c_[x0[:, :2], np.zeros(len(x0))])
    write_bgeo(os.path.join(work, "boundary.bgeo"), bx)
    bx.astype("<f4").tofile(os.path.join(work, "boundary.f32"))
    bvol.astype("<f4").tofile(os.path.join(work, "boundary_volume.f32"))
    write_box_obj(os.path.join(work, "box.obj"), (0, 0, -0.05), (args.length, 0.5, 0.05))
    steps = int(round(args.until / dt))
    every = int(round(args.sample / dt))
    cfg = {"work": work, "spacing": s, "time_step": dt, "steps": steps, "sample_every": every, "viscosity": nu,
           "max_error_percent": args.sph_max_error, "boundary_volume": args.sph_boundary_volume}
    result, wall = run_worker(args.sph_python, __file__, "_sph_worker", cfg, work, args.sph_threads)
    facts = result["facts"]
    pos = np.load(os.path.join(work, "positions.npy"))
    times = np.load(os.path.join(work, "times.npy"))
    gauges = gauges_for(args.length)
    lv = analyse(times, pos, s, args.length, gauges)
    np.save(os.path.join(work, "levels.npy"), lv)
    if not args.keep:
        os.remove(os.path.join(work, "positions.npy"))
    return {"times": times, "levels": lv, "wall_s": wall, "fluid_particles": facts["fluid_particles"],
            "facts": facts, "boundary_calibration": cal}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spacings", default="0.01,0.005")
    p.add_argument("--time-steps", default=None, help="per spacing, comma-separated (default 0.2 s/m x spacing: 2 ms at 0.01)")
    p.add_argument("--viscosities", default="1e-4,0", help="nu values (ours: artificial_viscosity; SPlisHSPlasH: Standard)")
    p.add_argument("--solvers", default="ours,sph")
    p.add_argument("--length", type=float, default=1.0)
    p.add_argument("--depth", type=float, default=0.25)
    p.add_argument("--amp", type=float, default=0.02)
    p.add_argument("--until", type=float, default=8.5)
    p.add_argument("--sample", type=float, default=0.02)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--sph-threads", type=int, default=1,
                   help="OMP_NUM_THREADS for SPlisHSPlasH (default 1: on this 2-core host 2 threads ran 6x slower)")
    p.add_argument("--sph-max-error", type=float, default=0.1, help="SPlisHSPlasH maxError, per cent (default 0.1)")
    p.add_argument("--boundary-pressure", choices=["mirrored", "extrapolated", "solved"], default="mirrored",
                   help="ours: solver.boundary_pressure (SPlisHSPlasH's Akinci boundary mirrors, as our default)")
    p.add_argument("--wall-sampling", type=int, default=1, help="ours: domain.wall_sampling (boundary particles per spacing)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="ours: a scene override passed to `iisph run --set` (repeatable)")
    p.add_argument("--sph-boundary-volume", choices=["ours", "akinci"], default="ours")
    p.add_argument("--iisph", default=os.path.join(ROOT, "target", "release", "iisph"))
    p.add_argument("--sph-python", default=sys.executable)
    p.add_argument("--work", default="/tmp/standing-wave")
    p.add_argument("--keep", action="store_true", help="keep every PLY / the SPlisHSPlasH positions")
    p.add_argument("--json", default=None, help="also write the results here")
    p.add_argument("--reanalyse", action="store_true", help="run nothing: the table from the runs kept in --work")
    args = p.parse_args()
    if args.reanalyse:
        rows = reanalyse(args)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1, default=float)
        return

    spacings = [float(v) for v in args.spacings.split(",")]
    dts = ([float(v) for v in args.time_steps.split(",")] if args.time_steps else [0.2 * s for s in spacings])
    nus = [float(v) for v in args.viscosities.split(",")]
    solvers = args.solvers.split(",")
    gauges = gauges_for(args.length)
    rows = []
    for s, dt in zip(spacings, dts):
        x0 = None
        for nu in nus:
            for solver in solvers:
                tag = f"{solver}_s{s:g}_dt{dt:g}_nu{nu:g}"
                work = os.path.join(args.work, tag)
                print(f"# {tag} ...", flush=True)
                if solver == "ours":
                    r = run_ours(args, s, dt, nu, work)
                    x0 = r.pop("x0")
                    print(f"#   numpy level vs probes.csv, max |diff| {r['probe_check']:.2e} m", flush=True)
                else:
                    if x0 is None:
                        # the initial particles from our scene (frame 0 only)
                        r0 = run_ours(argparse.Namespace(**{**vars(args), "until": args.sample}), s, dt, nu,
                                      os.path.join(args.work, f"init_s{s:g}"))
                        x0 = r0["x0"]
                    r = run_sph(args, s, dt, nu, work, x0)
                    print("#   SPlisHSPlasH facts: " + json.dumps(r["facts"]), flush=True)
                res = summarise(r["times"], r["levels"], gauges, args.length, args.depth)
                row = {"solver": solver, "spacing": s, "dt": dt, "nu": nu, "particles": r["fluid_particles"],
                       "wall_s": r["wall_s"], **res}
                with open(os.path.join(work, "meta.json"), "w") as f:
                    json.dump({"particles": r["fluid_particles"], "wall_s": r["wall_s"],
                               **({"facts": r["facts"]} if "facts" in r else {})}, f, default=float)
                rows.append(row)
                print("#   " + json.dumps({k: v for k, v in row.items()}, default=float), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1, default=float)
    print(f"\nstanding wave, L {args.length} m, d {args.depth} m, a {args.amp} m, {args.until} s, "
          f"T theory from each run's mean depth\n")
    print_table(rows)


def print_table(rows):
    print("| solver | spacing | dt | nu | fluid | wall s | T theory | T mode | T point "
          "| ratio/period, mode, first 4 T (delta) | same, point gauges | ratio/period, mode, all extrema "
          "| damped fit, whole run: T, ratio | A1(0) | A1 last extremum (t) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    nan = float("nan")
    for r in rows:
        m, fit = r["mode"], r["fit"]
        m4, p4 = r.get("mode4"), r.get("point4")
        name = "ours IISPH" if r["solver"] == "ours" else "SPlisHSPlasH IISPH"
        fmt = lambda d: f"{d['ratio']:.3f} ({d['delta']:.3f})" if d else "-"
        print(f"| {name} | {r['spacing']:g} | {r['dt']:g} | {r['nu']:g} | {r['particles']} | {r['wall_s']:.0f} | "
              f"{r['T_theory']:.4f} | {m4['period'] if m4 else nan:.4f} | {p4['period'] if p4 else nan:.4f} | "
              f"{fmt(m4)} | {fmt(p4)} | {fmt(m)} | {fit['period']:.4f}, {fit['ratio']:.3f} | {1000 * r['A1_0']:.2f} mm | "
              f"{1000 * m['A_last'] if m else nan:.2f} mm ({m['t_last'] if m else nan:.2f} s) |")


def reanalyse(args):
    """The table again from the levels.npy / times.npy of earlier runs in --work."""
    gauges = gauges_for(args.length)
    rows = []
    for tag in sorted(os.listdir(args.work)):
        d = os.path.join(args.work, tag)
        if not os.path.exists(os.path.join(d, "levels.npy")) or tag.startswith("init_"):
            continue
        solver, s, dt, nu = tag.split("_")
        lv, t = np.load(os.path.join(d, "levels.npy")), np.load(os.path.join(d, "times.npy"))
        meta = {}
        if os.path.exists(os.path.join(d, "meta.json")):
            with open(os.path.join(d, "meta.json")) as f:
                meta = json.load(f)
        rows.append({"solver": solver, "spacing": float(s[1:]), "dt": float(dt[2:]), "nu": float(nu[2:]),
                     "particles": meta.get("particles", "?"), "wall_s": meta.get("wall_s", nan_()),
                     **summarise(t, lv, gauges, args.length, args.depth)})
    rows.sort(key=lambda r: (-r["spacing"], -r["nu"], r["solver"]))
    print_table(rows)
    return rows


def nan_():
    return float("nan")


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "_sph_worker":
        sph_worker(sys.argv[2])
        sys.stdout.flush()
        os._exit(0)
    else:
        main()
