#!/usr/bin/env python3
"""Peer comparison: SPlisHSPlasH's IISPH (the C++ reference implementation, Python wheel
`pysplishsplash` 2.19.0) against ours on the same dam break, in one command.

    python -m venv /tmp/sph-venv && /tmp/sph-venv/bin/pip install pysplishsplash==2.19.0 numpy
    cargo build --release && cargo build --release -p iisph-core --example compression
    /tmp/sph-venv/bin/python benches/splishsplash.py --sizes 1,2 --steps 100 \
        --out docs/bench/splishsplash.csv

For each size (`simulation.scale` of `breaking_dam`: 1 gives 24 750 fluid particles, 2
gives 198 000) it runs, `--reps` times and interleaved (ours, then SPlisHSPlasH at each
`--sph-errors` value, then ours again ...): our solver (`iisph run --backend rayon
--threads T`) and SPlisHSPlasH (`OMP_NUM_THREADS=T`), each a fresh process from the
initial state for `--steps` steps. It reports, as medians over the repetitions:

- ms per step over the window after `--warmup` steps (the same steps for both): ours from
  stats.csv's physics_ms, SPlisHSPlasH's as the wall time of `TimeStep::step()` plus its
  (static) boundary update, taken between the Python callbacks around each step;
- mean pressure iterations per step over the same window (ours from stats.csv,
  SPlisHSPlasH's from `TimeStepIISPH.getNumIterations()` after each step);
- measured mean and max compression, the same way for both: the fluid positions at every
  `--measure-every`-th step of the window go through our density sum
  (`examples/compression`: our kernel, particle mass spacing^3 rho0 and Akinci boundary
  of our walls) and mean(max(rho/rho0 - 1, 0)) and max(rho/rho0 - 1) are averaged over
  those steps (mean) and maximised (max);
- at its nominal eta (SPlisHSPlasH `maxError` 0.1 %, our eta 0.1 %) and at equal measured
  compression: SPlisHSPlasH at the smaller `maxError` values, and the ms, iterations and
  compression interpolated (linearly in log maxError) to the maxError at which its
  measured mean compression equals ours.

It writes one CSV row per (size, solver, setting) and the interpolated equal-compression
row, and prints a markdown table. If the `--sph-errors` values do not bracket our measured
compression in the first repetition, smaller (or larger) values are added, up to three.
`--check` runs one repetition at the nominal settings with extra checks (SPlisHSPlasH's
own density against ours of the same positions). The CSV also has sanity columns for the
last step: front_x (largest x of the fluid), mean_y, and outside_box (fluid particles
outside the box our solver counts as inside: in or past a wall, or above the walls).

Cost: each SPlisHSPlasH run is a few times slower than ours, and more at small maxError;
at scale 2 one repetition of the default set is of the order of half an hour on 2 cores.

What is matched
- Geometry: the fluid block and the box are built here exactly as `Scene::build` builds
  them (the lattice of the spacing, fluid at min + (i + 0.5) s, `wall_layers` layers of
  boundary particles outside the domain, open top); the fluid positions are checked
  bit for bit against our frame_00000.ply. SPlisHSPlasH gets both sets of particles as
  bgeo files (FluidModels / RigidBodies `particleFile`), so the particles are the same.
- Boundary volumes (Akinci 2012): SPlisHSPlasH would use V_b = 1 / sum_k W_bk; ours
  calibrates it so that a flat wall gives the rest density (`wall_calibration`: V_b =
  c / sum_k W_bk, c = 0.85 for two layers). The script sets every SPlisHSPlasH boundary
  volume to ours (`BoundaryModelAkinci2012.setVolume`), after SPlisHSPlasH's own
  initialisation computed them (see "throw-away step" below). `--sph-boundary-volume
  akinci` keeps SPlisHSPlasH's own.
- Particle mass/volume: SPlisHSPlasH's density, IISPH coefficients and viscosity use one
  particle volume V (mass = V rho0) that `FluidModel::initMasses` sets to c (2r)^3. Older
  releases have c = 0.8; 2.19.0 has c = 1, i.e. V = spacing^3 = our mass / rho0 already
  (read back: V = 7.29e-4 m^3, m = 0.729 kg at s = 0.09 m). Where V differs (another
  release), the script sets the simulation's radius to s / (2 c^(1/3)) for one
  `setDensity0` call (which reruns initMasses) and then back to s / 2, which restores the
  kernels (support radius 4 r = 2 s = our h). Checked end to end: SPlisHSPlasH's own
  density field and our density sum of the same positions agree to a few 1e-6 (`--check`).
- Kernel: the cubic spline with support radius 2 s in both (SPlisHSPlasH `kernel` and
  `gradKernel` 0, the exact spline; its simulator's default for 3D scenes without a
  `kernel` key is the tabulated spline, `--sph-kernel precomputed`: no clear speed
  difference in short runs).
- IISPH: `simulationMethod` 3, relaxed Jacobi with omega 0.5 and the halved warm start in
  both (SPlisHSPlasH's constants), `minIterations` 2 and `maxIterations` 100 as ours,
  fixed time step 3.5 ms (`cflMethod` 0), gravity -9.81.
- Viscosity: SPlisHSPlasH's "Standard" viscosity is the same Monaghan Laplacian as ours
  (factor 2 (d + 2) = 10, softening 0.01 h^2, fluid-fluid only: `viscosityBoundary` 0, slip
  walls), with the scene's nu = 0.001 m^2/s. The one difference: it divides by rho_j where
  ours uses (rho_i + rho_j) / 2. `--viscosity 0` switches it off in both.
- Threads: `--threads` (2) rayon threads for ours, OMP_NUM_THREADS for SPlisHSPlasH.

What is not matched
- The stopping rule. Ours stops when the mean predicted compression over all particles,
  mean(max(rho'_i/rho0 - 1, 0)), is below a target that follows the last step's
  measured-to-predicted ratio (0.9 eta / ratio), so that the *measured* mean stays under
  eta. SPlisHSPlasH's stops when sum(rho'_i - rho0) / (N rho0) <= maxError, the sum over
  the particles with non-zero pressure only and signed: expanded particles with pressure
  cancel compressed ones, and it does not look at the measured density. So its nominal
  maxError gives more measured compression than ours; hence the equal-compression rows.
- The diagonal a_ii at walls. Ours uses d_bi = 0 (a boundary particle does not move):
  a_ii = sum_j m (d_ii - d_ji) . gradW_ij + sum_b psi_b d_ii . gradW_ib. SPlisHSPlasH's
  `TimeStepIISPH::predictAdvection` also subtracts d_ji for boundary neighbours,
  sum_b V_b (d_ii - d_ji) . gradW_ib, as if the wall moved. Checked on its a_ii field: for
  the fluid particle in the tank's corner it is -53.45, the formula with that term, where
  ours gives -24.87 (an interior particle agrees: -52.45 both). The larger diagonal gives
  wall particles too little pressure at convergence, most at edges and corners: in the
  20- and 30-step check runs the corner particle is pushed into the corner (measured
  compression 15-24 %, at maxError 0.1 % and 0.02 % alike; at 0.1 % it is inside the wall
  at step 30), so SPlisHSPlasH's max compression is not comparable, only its mean.
- Its neighbour search (CompactNSearch, z-sort every 500 steps) and data layout are its
  own; that is part of what is timed.
- The throw-away step: SPlisHSPlasH computes its boundary volumes inside
  `runSimulation()`, just before its first step, and the Python API has no hook between
  the two. So the first step runs with zero active fluid particles (nothing moves, the
  fluid state stays the initial one exactly; checked), the callback after it installs
  our boundary volumes, re-activates the fluid and sets the time back to 0, and the
  `--steps` steps that follow are the ones measured. That first step is not timed.
- SPlisHSPlasH's Python module segfaults at import on hosts whose system libGLX meets its
  bundled libGLdispatch; the worker is started with the system libGLdispatch in
  LD_PRELOAD when there is one (`--no-preload` turns that off).

Hidden subcommand: `splishsplash.py _sph_worker CONFIG.json` runs one SPlisHSPlasH
simulation (used by the driver; needs pysplishsplash).
"""

import argparse
import csv
import gzip
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import time

import numpy as np

try:
    import tomllib
except ImportError:  # Python < 3.11
    tomllib = None

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SUPPORT_PER_SPACING = 2.0
SYSTEM_GLDISPATCH = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"

# ----------------------------------------------------------------------------------------
# Geometry: a mirror of Scene::build / snapped_domain / block_counts / wall_calibration
# (crates/iisph-core/src/scene.rs, passes.rs), in f32 as there.
# ----------------------------------------------------------------------------------------

f32 = np.float32


def load_scene(path):
    if tomllib is None:
        sys.exit("splishsplash.py needs Python 3.11+ (tomllib) to read the scene")
    with open(path, "rb") as f:
        return tomllib.load(f)


def build_geometry(scene, scale):
    """Fluid positions (Scene::build order: block by block, x fastest), boundary positions
    and the boundary volumes V_b = calibration / sum_k W_bk (psi_b / rho0), all f32."""
    if scene.get("obstacle"):
        sys.exit("splishsplash.py: scenes with obstacles are not supported (only the open box)")
    sim = scene["simulation"]
    s = f32(sim["spacing"])
    sc = f32(sim.get("scale", 1.0) * scale)
    layers = int(scene.get("domain", {}).get("wall_layers", 2))
    dmin = np.array(scene["domain"]["min"], f32) * sc
    dmax_asked = np.array(scene["domain"]["max"], f32) * sc
    extent = dmax_asked - dmin
    dn = np.maximum(np.ceil(extent / s - f32(1e-3)), f32(0)).astype(np.int64)
    dmax = dmin + dn.astype(f32) * s

    fluid = []
    for block in scene["fluid"]:
        bmin = np.array(block["min"], f32) * sc
        bmax = np.array(block["max"], f32) * sc
        e = (bmax - bmin) / s
        n = np.maximum(np.floor(e + f32(1e-3)), f32(0)).astype(np.int64)
        k, j, i = np.meshgrid(np.arange(n[2]), np.arange(n[1]), np.arange(n[0]), indexing="ij")
        idx = np.stack([i.ravel(), j.ravel(), k.ravel()], 1).astype(f32)
        fluid.append(bmin + (idx + f32(0.5)) * s)
        if any(abs(v) > 0 for v in block.get("velocity", [0, 0, 0])):
            sys.exit("splishsplash.py: fluid blocks with an initial velocity are not supported")
    fluid = np.concatenate(fluid).astype(f32)

    L = layers
    # boundary lattice: i in -L..dn0+L, j in -L..dn1 (open top), k in -L..dn2+L
    gi = np.arange(-L, dn[0] + L)
    gj = np.arange(-L, dn[1])
    gk = np.arange(-L, dn[2] + L)
    K, J, I = np.meshgrid(gk, gj, gi, indexing="ij")
    inside = (I >= 0) & (I < dn[0]) & (J >= 0) & (K >= 0) & (K < dn[2])
    occ = ~inside  # occupancy on the (k, j, i) lattice
    I, J, K = I[occ], J[occ], K[occ]
    boundary = dmin + (np.stack([I, J, K], 1).astype(f32) + f32(0.5)) * s

    # sum_k W_bk over the boundary lattice (the particles are lattice points, so a
    # neighbour is a lattice offset with |o| s < h)
    h = float(s) * SUPPORT_PER_SPACING
    reach = int(math.ceil(SUPPORT_PER_SPACING))
    pad = reach
    grid = np.zeros((occ.shape[0] + 2 * pad, occ.shape[1] + 2 * pad, occ.shape[2] + 2 * pad), np.float64)
    grid[pad:-pad, pad:-pad, pad:-pad] = occ
    total = np.zeros(occ.shape, np.float64)
    for ok in range(-reach, reach + 1):
        for oj in range(-reach, reach + 1):
            for oi in range(-reach, reach + 1):
                w = cubic_w(float(s) * math.sqrt(oi * oi + oj * oj + ok * ok), h)
                if w == 0.0:
                    continue
                total += w * grid[pad + ok:pad + ok + occ.shape[0], pad + oj:pad + oj + occ.shape[1],
                                  pad + oi:pad + oi + occ.shape[2]]
    calibration = 0.0
    for k in range(layers):
        for j in range(-reach, reach + 1):
            for i in range(-reach, reach + 1):
                calibration += cubic_w(float(s) * math.sqrt(i * i + j * j + k * k), h)
    calibration *= float(s) ** 3
    volume = (calibration / total[occ]).astype(f32)
    return {
        "spacing": float(s), "h": h, "fluid": fluid, "boundary": boundary.astype(f32),
        "boundary_volume": volume, "lattice_origin": dmin, "layers": layers,
        "domain_min": dmin, "domain_max": dmax, "calibration": calibration,
    }


def cubic_w(r, h):
    q = r / h
    sigma = 8.0 / (math.pi * h ** 3)
    if q <= 0.5:
        return sigma * (6.0 * q * q * (q - 1.0) + 1.0)
    if q <= 1.0:
        return sigma * 2.0 * (1.0 - q) ** 3
    return 0.0


def boundary_volume_of(positions, geo):
    """Our V_b for boundary particle positions (any order): looked up by lattice index."""
    s = geo["spacing"]
    idx = np.rint((positions.astype(np.float64) - geo["lattice_origin"]) / s - 0.5).astype(np.int64)
    ref = np.rint((geo["boundary"].astype(np.float64) - geo["lattice_origin"]) / s - 0.5).astype(np.int64)
    key = lambda a: (a[:, 0] + 1000) + 4000 * ((a[:, 1] + 1000) + 4000 * (a[:, 2] + 1000))
    kr = key(ref)
    order = np.argsort(kr)
    pos = np.searchsorted(kr[order], key(idx))
    pos = np.minimum(pos, len(kr) - 1)
    found = kr[order][pos] == key(idx)
    if not found.all():
        raise RuntimeError(f"{(~found).sum()} SPlisHSPlasH boundary particles are not on our wall lattice")
    return geo["boundary_volume"][order][pos]


# ----------------------------------------------------------------------------------------
# Files: PLY (ours), bgeo (SPlisHSPlasH input), f32 triples (compression tool input)
# ----------------------------------------------------------------------------------------

PLY_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "uint": "<u4", "uint32": "<u4",
             "int": "<i4", "int32": "<i4", "uchar": "u1", "uint8": "u1", "char": "i1", "short": "<i2",
             "ushort": "<u2"}


def read_ply(path):
    """The vertex element of a binary little-endian PLY file, as a numpy record array."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if header[0] != "ply" or not header[1].startswith("format binary_little_endian"):
        raise ValueError(f"{path}: not a binary little-endian PLY")
    n, props, current = None, [], None
    for line in header[2:]:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info", "end_header"):
            continue
        if w[0] == "element":
            current = w[1]
            if current == "vertex":
                n = int(w[2])
            elif n is None:
                raise ValueError(f"{path}: element {current} before vertex")
        elif w[0] == "property" and current == "vertex":
            if w[1] == "list":
                raise ValueError(f"{path}: list property in vertex element")
            props.append((w[2], PLY_TYPES[w[1]]))
    return np.frombuffer(data, dtype=np.dtype(props), count=n, offset=end)


def ply_positions(path):
    a = read_ply(path)
    return np.stack([a["x"], a["y"], a["z"]], 1).astype(f32)


def write_bgeo(path, x):
    """Houdini bgeo v5 (the subset Partio's readBGEO reads): points only, gzip."""
    x = np.asarray(x, f32)
    n = len(x)
    head = struct.pack(">4scii", b"Bgeo", b"V", 5, n) + struct.pack(">7i", 0, 0, 0, 0, 0, 0, 0)
    pts = np.empty((n, 4), ">f4")
    pts[:, :3] = x
    pts[:, 3] = 1.0
    with gzip.open(path, "wb", compresslevel=1) as f:
        f.write(head)
        f.write(pts.tobytes())
        f.write(b"\x00\xff")


def write_box_obj(path, lo, hi):
    """The inner box as a mesh (SPlisHSPlasH wants one per rigid body; with a particle
    file it is only drawn, never sampled)."""
    v = [(x, y, z) for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    with open(path, "w") as f:
        for p in v:
            f.write("v %.6f %.6f %.6f\n" % p)
        for a, b, c, d in faces:
            f.write(f"f {a} {b} {c}\nf {a} {c} {d}\n")


def outside_box(x, geo):
    """Fluid particles outside the box our solver counts as inside (the domain out to the
    centres of the first wall layer, up to the wall tops; Scene::domain_box): inside or
    past a wall, or above the walls."""
    half = 0.5 * geo["spacing"]
    lo = geo["domain_min"] - half
    hi = geo["domain_max"] + np.array([half, 0.0, half], f32)
    return int((~((x >= lo) & (x <= hi)).all(axis=1)).sum())


def compression(tool, scene_path, x, scale, work, tag):
    """(mean, max) compression of fluid positions x by our density sum."""
    path = os.path.join(work, f"{tag}.f32")
    np.asarray(x, "<f4").tofile(path)
    out = subprocess.run([tool, scene_path, path, f"simulation.scale={scale}"], check=True,
                         capture_output=True, text=True).stdout.strip().splitlines()
    os.remove(path)
    header, values = out[0].split(","), out[-1].split(",")
    row = dict(zip(header, values))
    return float(row["mean_compression"]), float(row["max_compression"]), int(row["in_grid"])


# ----------------------------------------------------------------------------------------
# SPlisHSPlasH worker (runs in its own process, with pysplishsplash)
# ----------------------------------------------------------------------------------------

def start_simulator(sph, scene, work, stop_at):
    """SPlisHSPlasH started headless on the scene dict `scene` (written to WORK/scene.json):
    its SimulatorBase, Simulation, fluid model 0, time step and TimeManager."""
    scene_file = os.path.join(work, "scene.json")
    with open(scene_file, "w") as f:
        json.dump(scene, f, indent=1)
    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=scene_file, useCache=False, outputDir=os.path.join(work, "sph_output"),
              initialPause=False, useGui=False, stopAt=stop_at)
    base.initSimulation()
    sim = sph.Simulation.getCurrent()
    return base, sim, sim.getFluidModel(0), sim.getTimeStep(), sph.TimeManager.getCurrent()


def run_worker(python, script, verb, cfg, wdir, threads, preload=True):
    """Runs `python script verb wdir/config.json` (a driver's SPlisHSPlasH worker, in its
    own process) on `threads` OpenMP threads, with the system libGLdispatch preloaded where
    there is one and `preload` is set, its output in wdir/worker.log; exits with one line
    if it fails. Returns the worker's wdir/result.json and the run's wall time, s."""
    cfg_path = os.path.join(wdir, "config.json")
    with open(cfg_path, "w") as f:
        json.dump(cfg, f)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    if preload and os.path.exists(SYSTEM_GLDISPATCH):
        env["LD_PRELOAD"] = (SYSTEM_GLDISPATCH + " " + env.get("LD_PRELOAD", "")).strip()
    start = time.time()
    with open(os.path.join(wdir, "worker.log"), "w") as log:
        p = subprocess.run([python, os.path.abspath(script), verb, cfg_path], env=env, stdout=log, stderr=subprocess.STDOUT)
    wall = time.time() - start
    if p.returncode != 0:
        sys.exit(f"SPlisHSPlasH worker failed (exit {p.returncode}); see {wdir}/worker.log")
    with open(os.path.join(wdir, "result.json")) as f:
        return json.load(f), wall


def sph_worker(config_path):
    with open(config_path) as f:
        cfg = json.load(f)
    import pysplishsplash as sph

    work = cfg["work"]
    s = cfg["spacing"]
    r = 0.5 * s
    dt = cfg["time_step"]
    steps = cfg["steps"]
    snap = set(cfg["snapshot_steps"])
    scene = {
        "Configuration": {
            "particleRadius": r,
            "timeStepSize": dt,
            "cflMethod": 0,
            "simulationMethod": 3,
            "boundaryHandlingMethod": 0,
            "gravitation": cfg["gravity"],
            "kernel": 0,
            "gradKernel": 0,
            "minIterations": cfg["min_iterations"],
            "maxIterations": cfg["max_iterations"],
            "maxError": cfg["max_error_percent"],
            "stopAt": (steps - 0.5) * dt,
            "numberOfStepsPerRenderUpdate": 1,
            "enablePartioExport": False,
            "enableVTKExport": False,
            "enableRigidBodyExport": False,
            "enableStateExport": False,
        },
        "Materials": [{
            "id": "Fluid",
            "density0": cfg["rest_density"],
            "viscosityMethod": 1 if cfg["viscosity"] > 0 else 0,
            "viscosity": cfg["viscosity"],
            "viscosityBoundary": 0.0,
            "maxEmitterParticles": 0,
        }],
        "RigidBodies": [{
            "geometryFile": "box.obj",
            "particleFile": "boundary.bgeo",
            "translation": [0, 0, 0],
            "rotationAxis": [1, 0, 0],
            "rotationAngle": 0,
            "scale": [1, 1, 1],
            "isDynamic": False,
            "isWall": True,
        }],
        "FluidModels": [{
            "id": "Fluid",
            "particleFile": "fluid.bgeo",
            "translation": [0, 0, 0],
            "scale": [1, 1, 1],
        }],
    }
    base, sim, fm, ts, tm = start_simulator(sph, scene, work, (steps - 0.5) * dt)
    n = fm.numActiveParticles()
    facts = {"fluid_particles": n}

    def setter(obj, idx):
        t = obj.getType(idx)
        if t in (obj.UINT8, obj.UINT16, obj.UINT32):
            return obj.setValueUInt, obj.getValueUInt
        if t in (obj.INT8, obj.INT16, obj.INT32, obj.ENUM):
            return obj.setValueInt, obj.getValueInt
        if t == obj.BOOL:
            return obj.setValueBool, obj.getValueBool
        return obj.setValueFloat, obj.getValueFloat

    def put(obj, idx, value):
        set_, get = setter(obj, idx)
        set_(idx, value)
        return get(idx)

    def get(obj, idx):
        return setter(obj, idx)[1](idx)

    # IISPH settings, set again through the API and read back
    facts.update(
        simulation_method=sim.getSimulationMethod(), time_step_class=type(ts).__name__,
        min_iterations=put(ts, sph.TimeStepIISPH.MIN_ITERATIONS, cfg["min_iterations"]),
        max_iterations=put(ts, sph.TimeStepIISPH.MAX_ITERATIONS, cfg["max_iterations"]),
        max_error_percent=put(ts, sph.TimeStepIISPH.MAX_ERROR, cfg["max_error_percent"]),
        cfl_method=get(sim, sph.Simulation.CFL_METHOD),
        kernel=put(sim, sph.Simulation.KERNEL_METHOD, sph.Simulation.ENUM_KERNEL_PRECOMPUTED_CUBIC
                   if cfg["kernel"] == "precomputed" else sph.Simulation.ENUM_KERNEL_CUBIC),
        grad_kernel=put(sim, sph.Simulation.GRAD_KERNEL_METHOD, sph.Simulation.ENUM_GRADKERNEL_PRECOMPUTED_CUBIC
                        if cfg["kernel"] == "precomputed" else sph.Simulation.ENUM_GRADKERNEL_CUBIC),
        kernel_enum={"cubic": sph.Simulation.ENUM_KERNEL_CUBIC,
                     "precomputed_cubic": sph.Simulation.ENUM_KERNEL_PRECOMPUTED_CUBIC},
        simulation_method_enum_iisph=int(sph.SimulationMethods.IISPH.value),
        boundary_enum_akinci=int(sph.BoundaryHandlingMethods.Akinci2012.value),
        z_sort=get(sim, sph.Simulation.ENABLE_Z_SORT),
        boundary_handling=int(sim.getBoundaryHandlingMethod()),
        time_step_size=tm.getTimeStepSize(),
        gravity=list(map(float, sim.getVec3ValueReal(sph.Simulation.GRAVITATION))),
        default_volume=fm.getVolume(0), default_mass=fm.getMass(0),
    )

    # particle volume spacing^3. initMasses() sets V = c (2 r)^3 with the simulation's r
    # (c = 0.8 in older releases, 1 in 2.19): where V is not s^3 already, r is set to
    # s / (2 c^(1/3)) for one setDensity0() (which calls initMasses) and then back to s / 2
    target = s ** 3
    c = fm.getVolume(0) / (2.0 * r) ** 3
    facts["volume_factor_c"] = c
    if abs(fm.getVolume(0) / target - 1.0) > 1e-6:
        sim.setParticleRadius(0.5 * (target / c) ** (1.0 / 3.0))
        fm.setDensity0(cfg["rest_density"])
        sim.setParticleRadius(r)
    facts.update(volume=fm.getVolume(0), mass=fm.getMass(0), particle_radius=sim.getParticleRadius(),
                 support_radius=sim.getSupportRadius(), density0=fm.getDensity0())

    visc = fm.getViscosityBase()
    if visc is not None:
        visc.setValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT, cfg["viscosity"])
        visc.setValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT_BOUNDARY, 0.0)
        facts.update(viscosity_method=fm.getViscosityMethod(),
                     viscosity=visc.getValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT),
                     viscosity_boundary=visc.getValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT_BOUNDARY))
    else:
        facts.update(viscosity_method=fm.getViscosityMethod(), viscosity=0.0)
    for name, getter in (("surface_tension", fm.getSurfaceTensionMethod), ("vorticity", fm.getVorticityMethod),
                         ("drag", fm.getDragMethod), ("elasticity", fm.getElasticityMethod)):
        facts[name + "_method"] = getter()
    xsph = fm.getXSPH()
    if xsph is not None:
        try:
            facts["xsph"] = [xsph.getValueFloat(i) for i in range(xsph.numParameters())
                             if xsph.getType(i) == xsph.FLOAT]
        except Exception:  # noqa: BLE001 - informational only
            pass

    x0 = np.array(fm.getFieldBuffer("position"), copy=True).reshape(-1, 3)[:n]
    fm.setNumActiveParticles(0)  # the throw-away step moves nothing

    state = {"k": 0, "t_out": 0.0}
    ms, iters, snapshots = [], [], {}
    read_density = cfg.get("check_density", False)

    def positions():
        return np.array(fm.getFieldBuffer("position"), copy=True).reshape(-1, 3)[:n]

    def callback():
        t_in = time.perf_counter()
        k = state["k"]
        if k == 0:
            xs = positions()
            facts["throwaway_kept_state"] = bool(np.array_equal(np.sort(xs.view("V12").ravel()),
                                                                np.sort(x0.view("V12").ravel())))
            nb = 0
            for b in range(sim.numberOfBoundaryModels()):
                bm = sim.getBoundaryModel(b)
                m = bm.numberOfParticles()
                nb += m
                bx = np.array([bm.getPosition(i) for i in range(m)], f32).reshape(m, 3)
                own = np.array([bm.getVolume(i) for i in range(m)], np.float64)
                facts.setdefault("sph_own_boundary_volume_median", float(np.median(own)))
                if cfg["boundary_volume"] == "ours":
                    ours = boundary_volume_of(bx, GEO)
                    for i in range(m):
                        bm.setVolume(i, float(ours[i]))
                    back = np.array([bm.getVolume(i) for i in range(m)], np.float64)
                    facts["boundary_volume_max_rel_diff"] = float(np.max(np.abs(back / ours - 1.0)))
            facts["boundary_particles"] = nb
            fm.setNumActiveParticles(n)
            tm.setTime(0.0)
        else:
            ms.append(1000.0 * (t_in - state["t_out"]))
            iters.append(ts.getNumIterations())
            if read_density and (k + 1) in snap:
                snapshots[f"before_{k + 1}"] = positions()
            if read_density and f"before_{k}" in snapshots:
                rho = np.array(fm.getFieldBuffer("density"), copy=True)[:n] / cfg["rest_density"] - 1.0
                snapshots[f"density_{k}"] = rho.astype(f32)  # per particle, in the order of before_{k}
                facts.setdefault("density_check", []).append(
                    {"step": k, "sph_mean": float(np.mean(np.maximum(rho, 0.0))), "sph_max": float(rho.max())})
            if k in snap:
                snapshots[k] = positions()
        state["k"] = k + 1
        state["t_out"] = time.perf_counter()

    base.setTimeStepCB(callback)
    base.runSimulation()
    facts["steps_run"] = state["k"] - 1
    facts["sim_time"] = tm.getTime()
    vel = np.array(fm.getFieldBuffer("velocity"), copy=True).reshape(-1, 3)[:n]
    facts["max_speed"] = float(np.linalg.norm(vel, axis=1).max())
    for k, x in snapshots.items():
        np.asarray(x, "<f4").tofile(os.path.join(work, f"sph_{k}.f32"))
    with open(os.path.join(work, "result.json"), "w") as f:
        json.dump({"ms": ms, "iterations": iters, "facts": facts,
                   "snapshots": sorted(str(k) for k in snapshots)}, f)
    base.cleanup()


GEO = None  # the worker's geometry (for the boundary volume lookup)


def worker_main(config_path):
    global GEO
    with open(config_path) as f:
        cfg = json.load(f)
    GEO = build_geometry(load_scene(cfg["scene_path"]), cfg["scale"])
    sph_worker(config_path)
    sys.stdout.flush()
    os._exit(0)  # skip SPlisHSPlasH's static destructors (timing printouts)


# ----------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------

def run_ours(args, scene_path, scale, geo, work, tag, eta=None):
    out = os.path.join(work, tag)
    cmd = [args.iisph, "run", scene_path, "--backend", "rayon", "--threads", str(args.threads),
           "--frames", str(args.steps), "--set", f"simulation.scale={scale}",
           "--set", f"simulation.artificial_viscosity={args.viscosity}", "--set", "simulation.steps_per_frame=1",
           "--out", out, "--overwrite", "--ply-every", str(args.measure_every)]
    if eta is not None:
        cmd += ["--set", f"solver.eta={eta}"]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(os.path.join(out, "stats.csv")) as f:
        rows = list(csv.DictReader(f))
    window = [r for r in rows if int(r["frame"]) > args.warmup]
    res = {
        "ms": statistics.fmean(float(r["physics_ms"]) for r in window),
        "iterations": statistics.fmean(float(r["iterations_per_step"]) for r in window),
        "fluid_particles": int(rows[-1]["fluid_particles"]),
    }
    means, maxes, selfcheck = [], [], []
    for step in measure_steps(args):
        x = ply_positions(os.path.join(out, f"frame_{step:05d}.ply"))
        mean, mx, _ = compression(args.compression, scene_path, x, scale, work, f"{tag}_{step}")
        means.append(mean)
        maxes.append(mx)
        row = rows[step - 1]
        selfcheck.append(abs(mean - float(row["avg_density_error"])))
        if step == args.steps:
            res["front_x"] = float(x[:, 0].max())
            res["mean_y"] = float(x[:, 1].mean())
            res["outside_box"] = outside_box(x, geo)
    x0 = ply_positions(os.path.join(out, "frame_00000.ply"))
    res.update(mean_compression=statistics.fmean(means), max_compression=max(maxes),
               tool_vs_stats=max(selfcheck), initial=x0)
    if not args.keep:
        for name in os.listdir(out):
            if name.endswith(".ply"):
                os.remove(os.path.join(out, name))
    return res


def run_sph(args, scene_path, scale, geo, scene, work, tag, max_error, check_density=False):
    wdir = os.path.join(work, tag)
    os.makedirs(wdir, exist_ok=True)
    write_bgeo(os.path.join(wdir, "fluid.bgeo"), geo["fluid"])
    write_bgeo(os.path.join(wdir, "boundary.bgeo"), geo["boundary"])
    write_box_obj(os.path.join(wdir, "box.obj"), geo["domain_min"], geo["domain_max"])
    sim = scene["simulation"]
    solver = scene.get("solver", {})
    cfg = {
        "work": wdir, "scene_path": scene_path, "scale": scale, "spacing": geo["spacing"],
        "time_step": sim["time_step"], "steps": args.steps, "gravity": sim.get("gravity", [0, -9.81, 0]),
        "rest_density": sim.get("rest_density", 1000.0), "viscosity": args.viscosity,
        "min_iterations": solver.get("min_iterations", 2), "max_iterations": solver.get("max_iterations", 100),
        "max_error_percent": max_error, "kernel": args.sph_kernel, "boundary_volume": args.sph_boundary_volume,
        "snapshot_steps": measure_steps(args), "check_density": check_density,
    }
    out, _ = run_worker(args.sph_python, __file__, "_sph_worker", cfg, wdir, args.threads, preload=not args.no_preload)
    facts = out["facts"]
    first = args.warmup  # ms[k-1] is step k
    res = {
        "ms": statistics.fmean(out["ms"][first:]),
        "iterations": statistics.fmean(out["iterations"][first:]),
        "fluid_particles": facts["fluid_particles"], "facts": facts,
    }
    means, maxes = [], []
    for step in measure_steps(args):
        path = os.path.join(wdir, f"sph_{step}.f32")
        x = np.fromfile(path, "<f4").reshape(-1, 3)
        mean, mx, _ = compression(args.compression, scene_path, x, scale, work, f"{tag}_{step}")
        means.append(mean)
        maxes.append(mx)
        if step == args.steps:
            res["front_x"] = float(x[:, 0].max())
            res["mean_y"] = float(x[:, 1].mean())
            res["outside_box"] = outside_box(x, geo)
    if check_density:
        checks = []
        for c in facts.get("density_check", []):
            x = np.fromfile(os.path.join(wdir, f"sph_before_{c['step']}.f32"), "<f4").reshape(-1, 3)
            mean, mx, _ = compression(args.compression, scene_path, x, scale, work, f"{tag}_b{c['step']}")
            checks.append(dict(c, ours_mean=mean, ours_max=mx))
        res["density_check"] = checks
    res.update(mean_compression=statistics.fmean(means), max_compression=max(maxes))
    if not args.keep:
        for name in os.listdir(wdir):
            if name.endswith((".f32", ".bgeo")):
                os.remove(os.path.join(wdir, name))
    return res


def measure_steps(args):
    """The steps whose positions are measured: every --measure-every-th after the warm-up
    (the last step is one: --steps is a multiple of --measure-every)."""
    return [k for k in range(args.measure_every, args.steps + 1, args.measure_every) if k > args.warmup]


def interpolate(points, target):
    """points: [(max_error, row)] with row['mean_compression']; the row at the max_error
    whose mean compression equals target, linear in log(max_error) between the bracketing
    pair (None where no pair brackets it)."""
    pts = sorted(points, key=lambda p: p[0])
    for (e0, r0), (e1, r1) in zip(pts, pts[1:]):
        c0, c1 = r0["mean_compression"], r1["mean_compression"]
        if (c0 - target) * (c1 - target) <= 0 and c0 != c1:
            t = (target - c0) / (c1 - c0)
            le = math.log(e0) + t * (math.log(e1) - math.log(e0))
            row = {k: r0[k] + t * (r1[k] - r0[k]) for k in ("ms", "iterations", "mean_compression", "max_compression")}
            row["max_error"] = math.exp(le)
            return row
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="1,2", help="simulation.scale values, comma-separated (default 1,2)")
    p.add_argument("--steps", type=int, default=100, help="steps per run (default 100)")
    p.add_argument("--warmup", type=int, default=20, help="steps before the timing window (default 20)")
    p.add_argument("--measure-every", type=int, default=10,
                   help="measure compression at every K-th step of the window (default 10)")
    p.add_argument("--reps", type=int, default=3, help="interleaved repetitions (default 3)")
    p.add_argument("--threads", type=int, default=2, help="threads for both (default 2)")
    p.add_argument("--sph-errors", default="0.1,0.05,0.03,0.02",
                   help="SPlisHSPlasH maxError values in per cent; the first is the nominal one (default 0.1,0.05,0.03,0.02)")
    p.add_argument("--eta", type=float, default=None, help="our eta (default: the scene's, 0.001)")
    p.add_argument("--viscosity", type=float, default=None, help="nu for both (default: the scene's)")
    p.add_argument("--scene", default=os.path.join(ROOT, "scenes", "breaking_dam.toml"))
    p.add_argument("--iisph", default=os.path.join(ROOT, "target", "release", "iisph"))
    p.add_argument("--compression", default=os.path.join(ROOT, "target", "release", "examples", "compression"))
    p.add_argument("--sph-python", default=sys.executable, help="a Python with pysplishsplash (default: this one)")
    p.add_argument("--sph-kernel", choices=["cubic", "precomputed"], default="cubic")
    p.add_argument("--sph-boundary-volume", choices=["ours", "akinci"], default="ours")
    p.add_argument("--no-preload", action="store_true", help="do not LD_PRELOAD the system libGLdispatch")
    p.add_argument("--work", default="/tmp/splishsplash-bench", help="scratch folder")
    p.add_argument("--keep", action="store_true", help="keep PLY/bgeo/f32 files in --work")
    p.add_argument("--check", action="store_true",
                   help="correctness mode: one repetition, nominal settings only, with the density and geometry checks")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "bench", "splishsplash.csv"))
    args = p.parse_args()

    scene = load_scene(args.scene)
    if args.viscosity is None:
        args.viscosity = float(scene["simulation"].get("viscosity", 0.001))
    eta = args.eta if args.eta is not None else float(scene.get("solver", {}).get("eta", 0.001))
    errors = [float(e) for e in args.sph_errors.split(",")]
    if args.check:
        args.reps, errors = 1, errors[:1]
    for tool in (args.iisph, args.compression):
        if not os.path.exists(tool):
            sys.exit(f"missing {tool} (cargo build --release; cargo build --release -p iisph-core --example compression)")
    if args.steps % args.measure_every or not measure_steps(args):
        sys.exit("--steps must be a multiple of --measure-every and exceed --warmup")
    os.makedirs(args.work, exist_ok=True)

    rows = []
    for scale in [float(v) for v in args.sizes.split(",")]:
        geo = build_geometry(scene, scale)
        print(f"# scale {scale:g}: {len(geo['fluid'])} fluid, {len(geo['boundary'])} boundary particles, "
              f"wall calibration {geo['calibration']:.4f}", flush=True)
        errs = list(errors)
        runs = {"ours": []}
        runs.update({e: [] for e in errs})
        for rep in range(args.reps):
            t = time.time()
            ours = run_ours(args, args.scene, scale, geo, args.work, f"ours_s{scale:g}_r{rep}", eta)
            if rep == 0:
                same = (ours["initial"].shape == geo["fluid"].shape
                        and np.array_equal(ours["initial"], geo["fluid"]))
                print(f"#   fluid lattice equal to our frame_00000.ply bit for bit: {same}", flush=True)
                if not same:
                    sys.exit("the geometry mirror does not match Scene::build")
            del ours["initial"]
            runs["ours"].append(ours)
            print(f"#   rep {rep} ours: {ours['ms']:.1f} ms, {ours['iterations']:.2f} it, "
                  f"{100 * ours['mean_compression']:.4f} % / {100 * ours['max_compression']:.3f} % "
                  f"(tool vs stats.csv {ours['tool_vs_stats']:.1e})", flush=True)
            def sph_run(e):
                r = run_sph(args, args.scene, scale, geo, scene, args.work, f"sph_s{scale:g}_e{e:g}_r{rep}", e,
                            check_density=args.check)
                runs.setdefault(e, []).append(r)
                print(f"#   rep {rep} SPlisHSPlasH maxError {e:g} %: {r['ms']:.1f} ms, {r['iterations']:.2f} it, "
                      f"{100 * r['mean_compression']:.4f} % / {100 * r['max_compression']:.3f} %", flush=True)
                if rep == 0 and e == errs[0]:
                    print("#   SPlisHSPlasH facts: " + json.dumps(r["facts"]), flush=True)
                    if "density_check" in r:
                        print("#   density check (SPlisHSPlasH's own density vs ours of the same positions): "
                              + json.dumps(r["density_check"]), flush=True)
                        worst = max(max(abs(c["sph_mean"] / c["ours_mean"] - 1), abs(c["sph_max"] / c["ours_max"] - 1))
                                    for c in r["density_check"])
                        print(f"#   density check: largest relative difference {worst:.1e} "
                              f"({'PASS' if worst < 1e-3 else 'FAIL'}: same mass, boundary volumes and kernel)", flush=True)
                return r

            for e in list(errs):
                sph_run(e)
            # rep 0: extend the maxError list until it brackets our measured compression
            # (halving below the smallest, doubling above the largest; at most 3 more)
            min_it = scene.get("solver", {}).get("min_iterations", 2)
            max_it = scene.get("solver", {}).get("max_iterations", 100)
            for _ in range(3 if rep == 0 and len(errs) > 1 else 0):
                target = ours["mean_compression"]
                comp = [runs[e][0]["mean_compression"] for e in errs]
                if min(comp) <= target <= max(comp):
                    break
                down = min(comp) > target
                edge = runs[min(errs) if down else max(errs)][0]
                if (down and edge["iterations"] >= max_it) or (not down and edge["iterations"] <= min_it):
                    break  # at its iteration cap / minimum: another maxError changes nothing
                e = min(errs) / 2 if down else max(errs) * 2
                e = float(f"{e:.3g}")
                errs.append(e)
                print(f"#   extending the maxError list with {e:g} % to bracket ours", flush=True)
                sph_run(e)
            print(f"#   rep {rep} took {time.time() - t:.0f} s", flush=True)

        def median_row(solver, setting, rs):
            keys = ("ms", "iterations", "mean_compression", "max_compression", "front_x", "mean_y", "outside_box")
            row = {"scale": scale, "fluid_particles": rs[0]["fluid_particles"], "solver": solver, "setting": setting,
                   "reps": len(rs)}
            row.update({k: statistics.median(r[k] for r in rs) for k in keys})
            row["ms_all"] = " ".join(f"{r['ms']:.2f}" for r in rs)
            return row

        ours_row = median_row("ours rayon", f"eta {100 * eta:g} %", runs["ours"])
        rows.append(ours_row)
        sph_rows = []
        for e in sorted(errs, reverse=True):
            row = median_row("SPlisHSPlasH IISPH", f"maxError {e:g} %", runs[e])
            row["max_error"] = e
            rows.append(row)
            sph_rows.append((e, row))
        if len(sph_rows) > 1:
            eq = interpolate(sph_rows, ours_row["mean_compression"])
            if eq is not None:
                rows.append({"scale": scale, "fluid_particles": sph_rows[0][1]["fluid_particles"],
                             "solver": "SPlisHSPlasH IISPH", "setting": f"equal compression (maxError {eq['max_error']:.3g} %, interpolated)",
                             "reps": args.reps, **{k: eq[k] for k in ("ms", "iterations", "mean_compression", "max_compression")},
                             "max_error": eq["max_error"]})
            else:
                # no bracket: the cheapest SPlisHSPlasH run that measures no worse than ours
                ok = [r for _, r in sph_rows if r["mean_compression"] <= ours_row["mean_compression"]]
                if ok:
                    best = min(ok, key=lambda r: r["ms"])
                    rows.append(dict(best, setting=f"at least equal compression (maxError {best['max_error']:g} %, no bracket)"))
                print(f"#   no maxError in {errs} brackets our measured compression "
                      f"{100 * ours_row['mean_compression']:.4f} %: widen --sph-errors", flush=True)

    fields = ["scale", "fluid_particles", "solver", "setting", "reps", "ms", "ms_all", "iterations",
              "mean_compression", "max_compression", "front_x", "mean_y", "outside_box", "max_error"]
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k, "")) for k in fields})
    print(f"\nwrote {args.out}\n")
    print(f"breaking_dam, {args.steps} steps of {1000 * scene['simulation']['time_step']:g} ms, window steps "
          f"{args.warmup + 1}-{args.steps}, {args.threads} threads, medians of {args.reps} interleaved runs\n")
    print("| fluid | solver | setting | ms/step | ours ms / its ms | iterations | measured mean compression | measured max compression |")
    print("|---:|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        ours = next(o for o in rows if o["scale"] == r["scale"] and o["solver"].startswith("ours"))
        ratio = ours["ms"] / r["ms"]
        fluid = f"{r['fluid_particles']:,}".replace(",", " ")
        print(f"| {fluid} | {r['solver']} | {r['setting']} | {r['ms']:.1f} | {ratio:.2f} | "
              f"{r['iterations']:.2f} | {100 * r['mean_compression']:.4f} % | {100 * r['max_compression']:.3f} % |")


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "_sph_worker":
        worker_main(sys.argv[2])
    else:
        main()
