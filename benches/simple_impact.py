#!/usr/bin/env python3
"""The `simple` scene's impact: SPlisHSPlasH's IISPH (the C++ reference, Python wheel
`pysplishsplash` 2.19.0) and ours, at the scene's settings and finer time steps and
spacings, so that the edge jets of the impact (largest speed, 99.9th percentile, fluid
over the walls) can be compared.

    python -m venv /tmp/sph-venv && /tmp/sph-venv/bin/pip install pysplishsplash==2.19.0 numpy
    /tmp/sph-venv/bin/python benches/simple_impact.py --runs 1,2,3,4,6   # SPlisHSPlasH
    /tmp/sph-venv/bin/python benches/simple_impact.py --runs 5
    /tmp/sph-venv/bin/python benches/simple_impact.py --runs 7 --until 0.65
    /tmp/sph-venv/bin/python benches/simple_impact.py --runs 1,3,4 --sph-boundary-volume akinci
    cp target/release/iisph /tmp/iisph-old     # a copy that a rebuild does not replace
    /tmp/sph-venv/bin/python benches/simple_impact.py --ours --runs 1,2,3

Runs (`--runs`, comma-separated numbers; default 1-5): 1 spacing 0.09 m, dt 3.5 ms (the
scene's own); 2 0.09 m, 1.75 ms; 3 0.09 m, 0.875 ms; 4 0.0675 m, 3.5 ms; 5 0.045 m,
3.5 ms. Extra, not in the default set: 6 0.0675 m, 0.875 ms and 7 0.045 m, 0.875 ms: at
3.5 ms the finer spacings move 1.2 and 1.9 spacings per step at the jets' 24 m/s, far
past any CFL bound, so 4 and 5 change two things at once. Fluid particles: 25 740 at
0.09 m, 61 600 at 0.0675 m, 209 880 at 0.045 m. The geometry is the scene's in metres at
every spacing (the block [1.5, 4.5] x [1.2, 3.6] x [0.15, 2.85], the box [0, 6] x [0, 4] x
[0, 3] grown to a whole number of spacings, open at the top). Every run is one process
on one thread (OMP_NUM_THREADS=1; ours `--backend seq --threads 1`), to t = `--until`
(0.8 s). Cost on a 2-core host, SPlisHSPlasH: 1 min (run 1) to 14 min (run 5) and
21 min (run 7 to 0.65 s); ours 15-35 s.

Output: one row per output time, every 3.5 ms of simulated time (`--interval`), columns
solver, spacing, dt, t, max_speed, p999_speed, outside, iterations, lost, above_walls,
max_speed_inside, into docs/bench/simple_impact_sph.csv (SPlisHSPlasH) or
docs/bench/simple_impact_ours.csv (`--ours`). Rows of runs not run this time are kept
(a run's rows are replaced by its new ones). Then a table per run: the first t at
which max_speed exceeds 10 m/s, the peaks of max_speed and p999_speed in t in [0.45,
0.8] s, outside (lost, above the walls) at the last row, the mean iterations and the
run's wall time.

- max_speed: the largest fluid speed over the steps of the interval ending at t (ours:
  stats.csv's max_speed, the largest over a frame's steps, maximised over the frames of
  the interval; SPlisHSPlasH: the same from its velocities after every step).
- p999_speed: the 99.9th percentile of the fluid speeds at t (numpy's linear
  percentile; ours from the PLY of that frame, `--ply-every`).
- max_speed_inside: the largest speed at t of the particles inside the box (outside
  below), i.e. without those splashing over the walls or falling outside them.
- above_walls: fluid particles above the wall tops at t (part of outside): the jets that
  leave over the walls, as against those in or through a wall.
- outside: fluid particles outside the box at t, the rule of splishsplash.py's
  `outside_box` (Scene::domain_box: the domain out to the centres of the walls' first
  particle layer, up to the wall tops; in or past a wall, or above the walls), counting
  the lost too; ours: stats.csv's escaped + lost (escaped leaves out the lost).
- lost: particles that fell below the bottom of our grid (y < domain min - wall_layers
  spacings: past the floor, outside the walls). Ours removes them (v = 0, parked there);
  SPlisHSPlasH has no such rule, so its lost particles fall on for ever: they are kept
  out of its max_speed, p999_speed and max_speed_inside, as ours are (a particle once
  below that level outside the walls never comes back in either solver).
- iterations: the mean pressure iterations per step over the interval's steps.

What is matched (SPlisHSPlasH side): everything benches/splishsplash.py matches for
breaking_dam, by calling its worker (`sph_worker`) unchanged: the particles (its
`build_geometry`, the mirror of Scene::build, with the scene's spacing replaced; bgeo
files), our Akinci boundary volumes installed after its throw-away step, particle volume
spacing^3, the exact cubic spline with support 2 spacings, IISPH with relaxed Jacobi,
min/max iterations 2/100, maxError 0.1 % (`--max-error`), fixed time step (cflMethod 0),
gravity -9.81, the Standard viscosity with the scene's nu = 0.001 m^2/s fluid-fluid only
(slip walls); `--sph-boundary-volume akinci` keeps SPlisHSPlasH's own boundary volumes
(1 / sum W, 1 / 0.85 of ours on a flat wall) instead, in rows labelled so. This script
only wraps `SimulatorBase.setTimeStepCB`, so that its own recorder runs after that
worker's callback, every step. What splishsplash.py says is not
matched (the stopping rule, a_ii at walls, neighbour search) holds here too. Ours:
`iisph run simple --backend seq --threads 1 --set simulation.spacing=S --set
simulation.time_step=DT --until 0.8 --out DIR --ply-every K` (K steps per interval), the
PLYs deleted after reading unless `--keep`; its frame_00000.ply is checked bit for bit
against the mirrored geometry.

Output times: ours ends at exactly `--until` (its last step shortened); SPlisHSPlasH has
fixed steps, so it runs whole intervals up to the first output time at or past
`--until` (0.8015 s for 0.8 s). Ours' last interval is then shorter (with K = 4 it has
3 frames and no PLY: p999_speed, above_walls and max_speed_inside are empty there).

Hidden subcommand: `simple_impact.py _worker CONFIG.json` runs one SPlisHSPlasH
simulation (used by the driver; needs pysplishsplash).
"""

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import splishsplash as ss  # noqa: E402  (benches/splishsplash.py: geometry, files, worker)

ROOT = ss.ROOT
SCENE = os.path.join(ROOT, "scenes", "simple.toml")
RUNS = {1: (0.09, 0.0035), 2: (0.09, 0.00175), 3: (0.09, 0.000875), 4: (0.0675, 0.0035), 5: (0.045, 0.0035),
        6: (0.0675, 0.000875), 7: (0.045, 0.000875)}  # 6, 7: finer spacing at a CFL-safe step (extra)
FIELDS = ["solver", "spacing", "dt", "t", "max_speed", "p999_speed", "outside", "iterations", "lost",
          "above_walls", "max_speed_inside"]
WINDOW = (0.45, 0.8)  # the impact and after, for the peaks of the table
SPH = "SPlisHSPlasH IISPH"
OURS = "ours seq"


def geometry(spacing):
    """The simple scene at `spacing` (same metres), as Scene::build builds it."""
    scene = ss.load_scene(SCENE)
    scene["simulation"]["spacing"] = spacing
    return scene, ss.build_geometry(scene, 1.0)


def lost_level(geo):
    """Our grid's bottom (Scene::grid_geometry: the domain less the walls): below it a
    particle is lost."""
    return float(geo["domain_min"][1]) - geo["layers"] * geo["spacing"]


def speeds_at(x, v, geo):
    """(speeds with the lost set to 0, lost mask, outside count, largest speed inside,
    count above the wall tops)."""
    lost = x[:, 1] < lost_level(geo)
    speed = np.linalg.norm(v.astype(np.float64), axis=1)
    speed[lost] = 0.0
    half = 0.5 * geo["spacing"]
    lo = geo["domain_min"] - half
    hi = geo["domain_max"] + np.array([half, 0.0, half], np.float32)
    inside = ((x >= lo) & (x <= hi)).all(axis=1)
    assert int((~inside).sum()) == ss.outside_box(x, geo)
    inside_max = float(speed[inside].max()) if inside.any() else 0.0
    above = int((x[:, 1] > hi[1]).sum())
    return speed, lost, int((~inside).sum()), inside_max, above


def steps_per_interval(dt, interval):
    k = round(interval / dt)
    if k < 1 or abs(k * dt - interval) > 1e-9:
        sys.exit(f"dt {dt} does not divide the output interval {interval}")
    return k


# ----------------------------------------------------------------------------------------
# SPlisHSPlasH
# ----------------------------------------------------------------------------------------

def worker(config_path):
    """One SPlisHSPlasH run: splishsplash.py's worker with a recorder after every step."""
    with open(config_path) as f:
        cfg = json.load(f)
    scene, geo = geometry(cfg["spacing"])
    ss.GEO = geo  # the worker looks our boundary volumes up in it
    import pysplishsplash as sph

    k_out = cfg["steps_per_interval"]
    rows, state = [], {"k": -1, "vmax": 0.0, "iters": []}

    def recorder():
        # after splishsplash.py's callback: k = 0 is its throw-away step (the fluid is
        # re-activated and the clock set back to 0 there), k >= 1 the steps of the run
        state["k"] += 1
        k = state["k"]
        s = sph.Simulation.getCurrent()
        fm = s.getFluidModel(0)
        if k == 0:
            return
        n = fm.numActiveParticles()
        x = np.array(fm.getFieldBuffer("position"), copy=True).reshape(-1, 3)[:n].astype(np.float32)
        v = np.array(fm.getFieldBuffer("velocity"), copy=True).reshape(-1, 3)[:n]
        speed, lost, outside, inside_max, above = speeds_at(x, v, geo)
        state["vmax"] = max(state["vmax"], float(speed.max()))
        state["iters"].append(s.getTimeStep().getNumIterations())
        if k % k_out == 0:
            t = sph.TimeManager.getCurrent().getTime()
            rows.append({"t": t, "max_speed": state["vmax"], "p999_speed": float(np.percentile(speed[~lost], 99.9)),
                         "outside": outside, "iterations": float(np.mean(state["iters"])),
                         "lost": int(lost.sum()), "max_speed_inside": inside_max, "above_walls": above,
                         "step": k})
            state["vmax"], state["iters"] = 0.0, []
            if len(rows) % 20 == 0:
                r = rows[-1]
                print(f"t = {t:.4f} s: max {r['max_speed']:.2f} m/s, p99.9 {r['p999_speed']:.2f} m/s, "
                      f"outside {outside}, {r['iterations']:.1f} it", flush=True)

    class Recording(sph.Exec.SimulatorBase):
        def setTimeStepCB(self, cb):
            def both():
                cb()
                recorder()
            super().setTimeStepCB(both)

    sph.Exec.SimulatorBase = Recording
    ss.sph_worker(config_path)  # writes result.json (per-step ms and iterations, facts)
    with open(os.path.join(cfg["work"], "rows.json"), "w") as f:
        json.dump(rows, f)
    sys.stdout.flush()
    os._exit(0)  # skip SPlisHSPlasH's static destructors (timing printouts)


def run_sph(args, number):
    spacing, dt = RUNS[number]
    scene, geo = geometry(spacing)
    k_out = steps_per_interval(dt, args.interval)
    intervals = math.ceil(args.until / args.interval - 1e-9)
    own = args.sph_boundary_volume == "akinci"
    label = SPH + " (own boundary volumes)" if own else SPH
    wdir = os.path.join(args.work, f"sph_run{number}" + ("_akinci" if own else ""))
    os.makedirs(wdir, exist_ok=True)
    ss.write_bgeo(os.path.join(wdir, "fluid.bgeo"), geo["fluid"])
    ss.write_bgeo(os.path.join(wdir, "boundary.bgeo"), geo["boundary"])
    ss.write_box_obj(os.path.join(wdir, "box.obj"), geo["domain_min"], geo["domain_max"])
    sim, solver = scene["simulation"], scene.get("solver", {})
    cfg = {  # splishsplash.py's worker's keys, and ours
        "work": wdir, "spacing": geo["spacing"], "time_step": dt, "steps": intervals * k_out,
        "gravity": sim.get("gravity", [0.0, -9.81, 0.0]), "rest_density": sim.get("rest_density", 1000.0),
        "viscosity": float(sim.get("artificial_viscosity", 0.001)),
        "min_iterations": solver.get("min_iterations", 2), "max_iterations": solver.get("max_iterations", 100),
        "max_error_percent": args.max_error, "kernel": "cubic", "boundary_volume": args.sph_boundary_volume,
        "snapshot_steps": [], "check_density": False, "steps_per_interval": k_out,
    }
    print(f"# run {number}: SPlisHSPlasH, spacing {spacing:g} m, dt {1000 * dt:g} ms, {len(geo['fluid'])} fluid, "
          f"{len(geo['boundary'])} boundary particles, {cfg['steps']} steps (log: {wdir}/worker.log)", flush=True)
    result, wall = ss.run_worker(args.sph_python, __file__, "_worker", cfg, wdir, 1)
    facts = result["facts"]
    with open(os.path.join(wdir, "rows.json")) as f:
        rows = json.load(f)
    keep = ("fluid_particles", "boundary_particles", "boundary_volume_max_rel_diff", "volume", "mass",
            "support_radius", "max_error_percent", "cfl_method", "time_step_size", "gravity", "viscosity",
            "viscosity_boundary", "steps_run", "sim_time", "throwaway_kept_state")
    print("#   facts: " + json.dumps({k: facts.get(k) for k in keep}), flush=True)
    if facts["fluid_particles"] != len(geo["fluid"]) or facts["boundary_particles"] != len(geo["boundary"]):
        sys.exit("SPlisHSPlasH's particle counts differ from the geometry's")
    for r in rows:
        r.update(solver=label, spacing=spacing, dt=dt)
    return rows, wall


# ----------------------------------------------------------------------------------------
# Ours
# ----------------------------------------------------------------------------------------

def run_ours(args, number):
    spacing, dt = RUNS[number]
    scene, geo = geometry(spacing)
    k_out = steps_per_interval(dt, args.interval)
    out = os.path.join(args.work, f"ours_run{number}")
    shutil.rmtree(out, ignore_errors=True)
    cmd = [args.iisph, "run", "simple", "--backend", "seq", "--threads", "1",
           "--set", f"simulation.spacing={spacing}", "--set", f"simulation.time_step={dt}",
           "--until", str(args.until), "--out", out, "--ply-every", str(k_out)]
    print(f"# run {number}: ours, spacing {spacing:g} m, dt {1000 * dt:g} ms, {len(geo['fluid'])} fluid particles: "
          + " ".join(cmd), flush=True)
    start = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - start
    if p.returncode != 0:
        print(f"#   iisph exited {p.returncode}: {p.stderr.strip()[-800:]}", flush=True)
    x0 = ss.ply_positions(os.path.join(out, "frame_00000.ply"))
    same = x0.shape == geo["fluid"].shape and np.array_equal(x0, geo["fluid"])
    print(f"#   fluid lattice equal to our frame_00000.ply bit for bit: {same}", flush=True)
    if not same:
        sys.exit("the geometry mirror does not match Scene::build")
    with open(os.path.join(out, "stats.csv")) as f:
        stats = list(csv.DictReader(f))
    rows = []
    for g in range(0, len(stats), k_out):
        group = stats[g:g + k_out]
        last = group[-1]
        frame = int(last["frame"])
        row = {"solver": OURS, "spacing": spacing, "dt": dt, "t": float(last["sim_time_s"]),
               "max_speed": max(float(r["max_speed"]) for r in group),
               "outside": int(last["escaped"]) + int(last["lost"]), "lost": int(last["lost"]),
               "iterations": sum(float(r["iterations_per_step"]) * int(r["steps"]) for r in group)
               / sum(int(r["steps"]) for r in group)}
        ply = os.path.join(out, f"frame_{frame:05d}.ply")
        if os.path.exists(ply):  # every K-th frame; the last (shortened) interval has none
            a = ss.read_ply(ply)
            x = np.stack([a["x"], a["y"], a["z"]], 1).astype(np.float32)
            v = np.stack([a["vx"], a["vy"], a["vz"]], 1)
            speed, lost, outside, inside_max, above = speeds_at(x, v, geo)
            row.update(p999_speed=float(np.percentile(speed[~lost], 99.9)), max_speed_inside=inside_max,
                       above_walls=above)
            if outside != row["outside"] or int(lost.sum()) != row["lost"]:
                print(f"#   frame {frame}: PLY outside {outside} / lost {int(lost.sum())} vs stats.csv "
                      f"{row['outside']} / {row['lost']}", flush=True)
        rows.append(row)
    if not args.keep:
        for name in os.listdir(out):
            if name.endswith(".ply"):
                os.remove(os.path.join(out, name))
    return rows, wall


# ----------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------

def summarise(rows):
    first = next((r["t"] for r in rows if r["max_speed"] > 10.0), None)
    win = [r for r in rows if WINDOW[0] <= r["t"] <= WINDOW[1] + 0.002]
    peak = max(win, key=lambda r: r["max_speed"]) if win else None
    p999 = [r["p999_speed"] for r in win if r.get("p999_speed") not in (None, "")]
    inside = [r["max_speed_inside"] for r in win if r.get("max_speed_inside") not in (None, "")]
    its = [r["iterations"] for r in rows]
    above = [r for r in rows if r.get("above_walls") not in (None, "")]
    return {"first_over_10": first, "peak_max": peak["max_speed"] if peak else None,
            "peak_max_t": peak["t"] if peak else None, "peak_p999": max(p999) if p999 else None,
            "peak_inside": max(inside) if inside else None, "last_t": rows[-1]["t"],
            "outside_end": rows[-1]["outside"], "lost_end": rows[-1]["lost"],
            "above_end": above[-1]["above_walls"] if above else None, "above_t": above[-1]["t"] if above else None,
            "iterations": sum(its) / len(its)}


def write_csv(path, new_rows, replaced):
    """Rows of `path` whose (solver, spacing, dt) is not in `replaced`, then the new ones."""
    old = []
    if os.path.exists(path):
        with open(path) as f:
            old = [r for r in csv.DictReader(f)
                   if (r["solver"], float(r["spacing"]), float(r["dt"])) not in replaced]
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fmt = {"t": "{:.6f}", "max_speed": "{:.4f}", "p999_speed": "{:.4f}", "iterations": "{:.3f}",
           "max_speed_inside": "{:.4f}", "spacing": "{:g}", "dt": "{:g}"}
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in old:
            w.writerow(r)
        for r in new_rows:
            w.writerow({k: (fmt[k].format(r[k]) if k in fmt and r.get(k) is not None else r.get(k, ""))
                        for k in FIELDS})


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="1,2,3,4,5", help="run numbers, comma-separated (default 1,2,3,4,5)")
    p.add_argument("--ours", action="store_true", help="run our CLI instead of SPlisHSPlasH")
    p.add_argument("--until", type=float, default=0.8, help="simulated seconds (default 0.8)")
    p.add_argument("--interval", type=float, default=0.0035, help="output interval, s (default 0.0035)")
    p.add_argument("--max-error", type=float, default=0.1, help="SPlisHSPlasH maxError, per cent (default 0.1)")
    p.add_argument("--sph-boundary-volume", choices=["ours", "akinci"], default="ours",
                   help="SPlisHSPlasH's boundary volumes: ours (default, as splishsplash.py) or its own "
                   "(1 / sum W, rows labelled 'own boundary volumes')")
    p.add_argument("--iisph", default="/tmp/iisph-old", help="our binary (default /tmp/iisph-old, a copy of "
                   "target/release/iisph that a rebuild does not replace)")
    p.add_argument("--sph-python", default=sys.executable, help="a Python with pysplishsplash (default: this one)")
    p.add_argument("--work", default="/tmp/simple-impact", help="scratch folder")
    p.add_argument("--keep", action="store_true", help="keep our PLY files")
    p.add_argument("--out", default=None, help="CSV (default docs/bench/simple_impact_sph.csv, "
                   "or docs/bench/simple_impact_ours.csv with --ours)")
    args = p.parse_args()
    out = args.out or os.path.join(ROOT, "docs", "bench", "simple_impact_ours.csv" if args.ours
                                   else "simple_impact_sph.csv")
    numbers = [int(v) for v in args.runs.split(",")]
    if any(n not in RUNS for n in numbers):
        sys.exit(f"--runs: the runs are {sorted(RUNS)}")
    if args.ours and not os.path.exists(args.iisph):
        sys.exit(f"missing {args.iisph} (cp target/release/iisph {args.iisph} once it is built)")
    os.makedirs(args.work, exist_ok=True)

    done, table = [], []
    for n in numbers:
        rows, wall = (run_ours if args.ours else run_sph)(args, n)
        done += rows
        spacing, dt = RUNS[n]
        write_csv(out, done, {(r["solver"], r["spacing"], r["dt"]) for r in done})
        s = summarise(rows)
        s.update(run=n, spacing=spacing, dt=dt, wall=wall, solver=rows[0]["solver"])
        table.append(s)
        print(f"#   run {n} took {wall:.0f} s: {json.dumps(s)}", flush=True)
    print(f"\nwrote {out}\n")
    print(f"| run | solver | spacing | dt | first t with max > 10 m/s | peak max speed in [{WINDOW[0]}, {WINDOW[1]}] s "
          f"(at t) | peak p99.9 | peak max inside the box | outside at the end | of which lost | above the walls "
          f"(at t) | mean iterations | wall |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    f = lambda v, fmt="{:.2f}": "-" if v is None else fmt.format(v)  # noqa: E731
    for s in table:
        first = "never" if s["first_over_10"] is None else f"{s['first_over_10']:.4f} s"
        print(f"| {s['run']} | {s['solver']} | {s['spacing']:g} m | {1000 * s['dt']:g} ms | {first} | "
              f"{f(s['peak_max'])} m/s ({f(s['peak_max_t'], '{:.4f}')} s) | {f(s['peak_p999'])} m/s | "
              f"{f(s['peak_inside'])} m/s | {s['outside_end']} at {s['last_t']:.4f} s | {s['lost_end']} | "
              f"{f(s['above_end'], '{}')} ({f(s['above_t'], '{:.4f}')} s) | "
              f"{s['iterations']:.2f} | {s['wall']:.0f} s |")


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "_worker":
        worker(sys.argv[2])
    else:
        main()
