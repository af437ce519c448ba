"""The Python package against the command line, across backends, and on bad input.

Run from the repository root after `pip install ./crates/iisph-py numpy pytest`:
`pytest tests/python`. The GPU tests need an adapter (lavapipe will do); without one
they skip, unless IISPH_REQUIRE_GPU is set (CI sets it), in which case they fail.
"""

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import iisph

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"simulation.scale": 0.55}


def cli(*args):
    """Runs the iisph binary (built by cargo if needed) from the repository root."""
    cmd = ["cargo", "run", "--release", "-q", "--bin", "iisph", "--", *args]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done


def read_ply(path):
    """(ids, positions) of a PLY the CLI wrote."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    body = data[end:]
    n = len(body) // 36
    rec = np.frombuffer(body, dtype=np.dtype([("id", "<u4"), ("x", "<f4", 3), ("v", "<f4", 3), ("rho", "<f4"), ("p", "<f4")]), count=n)
    return rec["id"], rec["x"]


def gpu_or_skip():
    try:
        return iisph.Simulation("breaking_dam", backend="gpu", overrides=SMALL)
    except iisph.GpuUnavailableError as e:
        if os.environ.get("IISPH_REQUIRE_GPU"):
            raise
        pytest.skip(f"no GPU adapter: {e}")


def test_bundled_scenes_are_listed():
    assert set(iisph.scenes()) >= {"breaking_dam", "simple", "two_blocks", "gallery", "hydrostatic", "dam_break_mm",
                                   "dam_break_mm_2d", "hydrostatic_2d"}


def test_probes_read_the_state_by_name(tmp_path):
    """probes() gives the scene's probes by name for the current state, the values that
    probes.csv gets from `iisph run` for the same state; a 2D scene's arrays keep z = 0."""
    probes = ('[{name = "level", kind = "level", position = [0.5, 0.0]}, '
              '{name = "front", kind = "front"}, {name = "wall", kind = "force", target = "x_max"}]')
    force = ["wall_pressure_x", "wall_pressure_y", "wall_friction_x", "wall_friction_y",
             "wall_torque_pressure_z", "wall_torque_friction_z"]
    sim = iisph.Simulation("hydrostatic_2d", backend="seq",
                           overrides={"probe": probes, "solver.boundary_pressure": "solved"})
    assert list(sim.probes()) == ["level", "front"] + force
    assert abs(sim.probes()["level"] - 1.0) < 1e-3
    sim.step(10)
    assert np.all(sim.positions[:, 2] == 0.0)
    out = tmp_path / "run"
    cli("run", "hydrostatic_2d", "--backend", "seq", "--frames", "10", "--set", f"probe={probes}",
        "--set", "solver.boundary_pressure=solved", "--out", str(out))
    rows = (out / "probes.csv").read_text().splitlines()
    assert rows[0].split(",") == ["time", "level", "front"] + force
    last = rows[-1].split(",")
    assert abs(float(last[0]) - sim.time) < 1e-9
    got = sim.probes()
    assert abs(float(last[1]) - got["level"]) < 1e-6 and abs(float(last[2]) - got["front"]) < 1e-6
    # The water pushes the right wall outward (+x), the same force (with the solved
    # boundary's own pressures) from the CLI and from Python.
    assert got["wall_pressure_x"] > 0.0
    assert abs(float(last[3]) - got["wall_pressure_x"]) <= 1e-6 * got["wall_pressure_x"]
    assert iisph.Simulation("hydrostatic", backend="seq").probes() == {}


def test_arrays_match_what_the_cli_writes(tmp_path):
    out = tmp_path / "run"
    cli("run", "two_blocks", "--backend", "seq", "--frames", "20", "--ply-every", "20",
        "--set", "simulation.scale=0.55", "--out", str(out))
    summary = json.loads((out / "summary.json").read_text())
    sim = iisph.Simulation("two_blocks", backend="seq", overrides=SMALL)
    sim.step(20 * 1)  # two_blocks has one step per frame
    assert sim.steps == summary["steps"] == 20
    assert sim.state_hash() == summary["state_hash"]
    ids, x = read_ply(out / "frame_00020.ply")
    assert np.array_equal(ids, np.arange(sim.fluid_count))
    assert np.array_equal(x, sim.positions)
    assert sim.fluid_count == summary["fluid_particles"]


def test_seq_and_rayon_give_identical_arrays():
    a = iisph.Simulation("breaking_dam", backend="seq", overrides=SMALL)
    b = iisph.Simulation(ROOT / "scenes" / "breaking_dam.toml", backend="rayon", overrides=SMALL)
    a.step(30)
    b.step(30)
    for name in ["positions", "velocities", "densities", "pressures"]:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.positions.dtype == np.float32 and a.positions.shape == (a.fluid_count, 3)
    assert a.densities.shape == (a.fluid_count,)
    assert a.stats["iterations"] == b.stats["iterations"] >= 2


def test_gpu_backend_agrees_with_the_cpu():
    """Within the GPU issue's bound (crates/iisph-gpu/tests/gpu.rs): after 50 steps the
    mean position difference is under 0.01 spacings and the worst under 0.2."""
    gpu = gpu_or_skip()
    cpu = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    gpu.step(50)
    cpu.step(50)
    assert gpu.backend == "gpu" and gpu.adapter
    spacing = 0.09
    d = np.linalg.norm(gpu.positions - cpu.positions, axis=1) / spacing
    print(f"GPU - CPU after 50 steps: mean {d.mean():.2e}, worst {d.max():.2e} spacings")
    assert d.mean() < 0.01 and d.max() < 0.2
    assert gpu.stats["avg_density_error"] <= 0.001
    assert gpu.stats["escaped"] == 0 and gpu.stats["lost"] == 0
    # Simulated time advances on the GPU as on the CPU (it stayed 0 once).
    assert gpu.time == cpu.time == pytest.approx(50 * 0.0035)


def test_advance_to_stops_at_the_time_asked_for():
    sim = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    taken = sim.advance_to(0.01)
    # 3.5 + 3.5 + 3.0 ms (a last step of at least half the wanted one is taken as it is).
    assert sim.time == 0.01 and taken == 3
    assert sim.stats["time_step"] == pytest.approx(0.003)
    assert sim.stats["rejected"] == 0
    with pytest.raises(ValueError, match="before the current time"):
        sim.advance_to(0.005)


def test_render_writes_a_png(tmp_path):
    sim = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    try:
        ms = sim.render(tmp_path / "frame.png", width=64, height=48)
    except iisph.GpuUnavailableError as e:
        if os.environ.get("IISPH_REQUIRE_GPU"):
            raise
        pytest.skip(f"no GPU adapter: {e}")
    data = (tmp_path / "frame.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == (64, 48)
    assert ms > 0
    # The water style draws the same state: a PNG of the same size, other pixels.
    sim.render(tmp_path / "water.png", width=64, height=48, style="water")
    water = (tmp_path / "water.png").read_bytes()
    assert struct.unpack(">II", water[16:24]) == (64, 48) and water != data
    # The fields derived on the CPU colour the spheres too (once the block moves, each
    # field its own picture); an unknown one is refused.
    sim.step(20)
    pictures = []
    for color in ("speed", "density-error", "vorticity"):
        sim.render(tmp_path / f"{color}.png", width=64, height=48, color=color)
        pictures.append((tmp_path / f"{color}.png").read_bytes())
    assert len(set(pictures)) == 3
    with pytest.raises(ValueError, match="unknown colouring"):
        sim.render(tmp_path / "x.png", color="curl")
    with pytest.raises(ValueError, match="unknown style `glass`"):
        sim.render(tmp_path / "x.png", style="glass")


def test_positions_and_velocities_can_be_set():
    sim = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    x = sim.positions
    x[:, 1] += 0.01
    sim.positions = x
    assert np.array_equal(sim.positions, x)
    v = np.zeros_like(x)
    v[:, 0] = 0.5
    sim.velocities = v
    assert np.array_equal(sim.velocities, v)
    sim.step(2)
    assert sim.stats["escaped"] == 0
    n = sim.fluid_count
    with pytest.raises(ValueError, match=rf"float32 numpy array of shape \({n}, 3\), got float64"):
        sim.positions = x.astype(np.float64)
    with pytest.raises(ValueError, match=rf"shape \({n}, 3\)"):
        sim.positions = x[:10]
    with pytest.raises(ValueError, match="not finite"):
        bad = x.copy()
        bad[3, 0] = np.nan
        sim.positions = bad
    with pytest.raises(ValueError, match="not an array"):
        sim.velocities = [[0.0, 0.0, 0.0]]


@pytest.mark.parametrize("backend", ["rayon", "gpu"])
def test_each_setter_writes_only_its_field(backend):
    """Setting the velocities leaves positions, densities and pressures as they were;
    setting the positions keeps the velocities and pressures and recomputes the densities."""
    sim = gpu_or_skip() if backend == "gpu" else iisph.Simulation("breaking_dam", backend=backend, overrides=SMALL)
    sim.step(3)
    x, rho, p = sim.positions, sim.densities, sim.pressures
    assert p.max() > 0
    v = np.zeros_like(x)
    v[:, 2] = np.linspace(-0.2, 0.3, len(v), dtype=np.float32)
    sim.velocities = v
    assert np.array_equal(sim.velocities, v)
    assert np.array_equal(sim.positions, x) and np.array_equal(sim.densities, rho) and np.array_equal(sim.pressures, p)
    moved = x.copy()
    moved[:, 0] += 0.002
    sim.positions = moved
    assert np.array_equal(sim.positions, moved) and np.array_equal(sim.velocities, v) and np.array_equal(sim.pressures, p)
    assert not np.array_equal(sim.densities, rho), "the densities follow the new positions"
    with pytest.raises(ValueError, match="not finite"):
        bad = v.copy()
        bad[7, 1] = np.inf
        sim.velocities = bad
    assert np.array_equal(sim.velocities, v)


def test_bad_input_raises_the_right_exception(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        iisph.Simulation(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="neither a file nor a bundled scene"):
        iisph.Simulation("no_such_scene")
    with pytest.raises(ValueError, match="unknown backend `cuda`"):
        iisph.Simulation("simple", backend="cuda")
    with pytest.raises(ValueError, match="simulation.spacing must be a positive"):
        iisph.Simulation("simple", overrides={"simulation.spacing": -1.0})
    with pytest.raises(ValueError, match="unknown field `viscosty`"):
        iisph.Simulation("simple", overrides={"simulation.viscosty": 0.1})
    with pytest.raises(ValueError, match="expected a number, bool, string or list"):
        iisph.Simulation("simple", overrides={"simulation.time_step": None})
    scene = (ROOT / "scenes" / "breaking_dam.toml").read_text().replace("artificial_viscosity = 0.001", "artificial_viscosty = 0.001")
    (tmp_path / "typo.toml").write_text(scene)
    with pytest.raises(ValueError, match="unknown field `artificial_viscosty`"):
        iisph.Simulation(tmp_path / "typo.toml")
    sim = iisph.Simulation("simple", overrides=SMALL)
    with pytest.raises(ValueError, match="at least 0"):
        sim.step(-1)


def test_a_blow_up_raises_simulation_error_and_keeps_the_last_good_state():
    # WCSPH at the IISPH step blows up by itself with the retakes of rejected steps off.
    overrides = {**SMALL, "solver.method": "wcsph", "simulation.max_retakes": 0}
    sim = iisph.Simulation("breaking_dam", backend="rayon", overrides=overrides)
    with pytest.raises(iisph.SimulationError, match="step"):
        sim.step(300)
    assert np.isfinite(sim.positions).all()
    assert sim.stats["step"] == sim.steps


def test_gpu_unavailable_raises_gpu_unavailable_error():
    code = (
        "import iisph\n"
        "try:\n"
        "    iisph.Simulation('simple', backend='gpu')\n"
        "except iisph.GpuUnavailableError as e:\n"
        "    print('GpuUnavailableError:', e)\n"
    )
    env = dict(os.environ, VK_ICD_FILENAMES="/nonexistent.json", VK_DRIVER_FILES="/nonexistent.json", WGPU_BACKEND="vulkan")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "GpuUnavailableError: no GPU adapter found" in done.stdout


def test_step_releases_the_gil():
    sim = iisph.Simulation("breaking_dam", backend="seq", overrides=SMALL)
    count = [0]
    running = threading.Event()
    stop = threading.Event()

    def spin():
        running.set()
        while not stop.is_set():
            count[0] += 1

    worker = threading.Thread(target=spin)
    worker.start()
    running.wait()
    time.sleep(0.05)
    before = count[0]
    start = time.perf_counter()
    sim.step(40)
    elapsed = time.perf_counter() - start
    during = count[0] - before
    stop.set()
    worker.join()
    print(f"step(40) took {elapsed:.2f} s; the other thread counted {during} meanwhile")
    # Holding the GIL for the whole call would leave the counter where it was.
    assert during > 10_000


def test_ctrl_c_interrupts_step_cleanly():
    sim = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    # SIGINT to the main thread, as a terminal's Ctrl-C reaches Python (a process-directed
    # kill may land on a rayon worker). 5 000 steps take over 30 s here: a missed
    # interrupt fails the test instead of hanging it.
    # Python raises KeyboardInterrupt only if SIGINT was not ignored when it started, and a
    # shell's background job (`scripts/test-all &`) starts with it ignored: install
    # Python's own handler for the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    main = threading.main_thread().ident
    timer = threading.Timer(0.3, lambda: signal.pthread_kill(main, signal.SIGINT))
    timer.start()
    start = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.step(5_000)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert time.perf_counter() - start < 5.0
    assert 0 < sim.steps < 5_000
    steps = sim.steps
    sim.step(1)
    assert sim.steps == steps + 1


def test_checkpoints_resume_bitwise_and_bad_files_are_refused(tmp_path):
    whole = iisph.Simulation("breaking_dam", backend="seq", overrides=SMALL)
    whole.step(30)
    part = iisph.Simulation("breaking_dam", backend="rayon", overrides=SMALL)
    part.step(12)
    part.save_checkpoint(tmp_path / "c.iisph")
    resumed = iisph.Simulation.from_checkpoint(tmp_path / "c.iisph", backend="seq")
    assert resumed.steps == 12
    resumed.step(18)
    assert resumed.state_hash() == whole.state_hash()
    assert np.array_equal(resumed.pressures, whole.pressures)
    (tmp_path / "bad.iisph").write_bytes(b"IISPHCKP\x02\x00\x00\x00")
    with pytest.raises(ValueError, match="not a usable iisph checkpoint: truncated"):
        iisph.Simulation.from_checkpoint(tmp_path / "bad.iisph")
    with pytest.raises(FileNotFoundError):
        iisph.Simulation.from_checkpoint(tmp_path / "none.iisph")


def test_vtk_output_opens_in_a_vtk_reader(tmp_path):
    """`--vtk-every` writes .vtu files that an independent reader (meshio) opens, holding
    the state the PLY of the same frame holds, and a .pvd series listing them."""
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "vtk"
    cli("run", "breaking_dam", "--backend", "seq", "--frames", "6", "--vtk-every", "3", "--ply-every", "6",
        "--set", "simulation.scale=0.55", "--out", str(out))
    mesh = meshio.read(out / "frame_00006.vtu")
    ids, x = read_ply(out / "frame_00006.ply")
    assert np.array_equal(mesh.points, x)
    assert np.array_equal(mesh.point_data["id"].ravel(), ids)
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == len(ids)
    assert set(mesh.point_data) == {"id", "velocity", "density", "pressure"}
    series = (out / "series.pvd").read_text()
    assert 'file="frame_00003.vtu"' in series and 'file="frame_00006.vtu"' in series


def test_scene_name_cannot_break_ply_or_vtu_headers(tmp_path):
    """A scene name with a newline and `-->` went unescaped into the PLY header's comment
    line and the VTU's XML comment: the PLY header gained a bogus line and the XML comment
    closed mid-name."""
    name = "a\nb-->c"
    sim = iisph.Simulation("breaking_dam", backend="seq", overrides={**SMALL, "name": name})
    assert sim.scene == name
    sim.write_ply(tmp_path / "a.ply")
    data = (tmp_path / "a.ply").read_bytes()
    lines = data[: data.index(b"end_header\n")].decode().splitlines()
    assert lines[0] == "ply"
    assert all(line.split(" ")[0] in {"format", "comment", "element", "property"} for line in lines[1:]), lines
    ids, x = read_ply(tmp_path / "a.ply")
    assert np.array_equal(ids, np.arange(sim.fluid_count)) and np.array_equal(x, sim.positions)
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "vtk"
    cli("run", "breaking_dam", "--backend", "seq", "--frames", "1", "--vtk-every", "1",
        "--set", "simulation.scale=0.55", "--set", f"name={name}", "--out", str(out))
    text = (out / "frame_00001.vtu").read_bytes().split(b"<AppendedData")[0].decode()
    comment = text[text.index("<!--") + 4 : text.index("-->")]
    assert "--" not in comment and "\n" not in comment and " step " in comment, comment
    assert len(meshio.read(out / "frame_00001.vtu").points) == sim.fluid_count


def test_surface_mesh_shapes_and_obj_read_back(tmp_path):
    """surface_mesh() gives float32 (V, 3) vertices and uint32 (T, 3) triangles indexing
    them; `iisph run --mesh-every` writes the same reconstruction as an OBJ that meshio
    reads back with the same counts; a 2D scene raises ValueError."""
    import meshio
    sim = iisph.Simulation("hydrostatic", backend="seq", overrides={"simulation.spacing": 0.1})
    v, t = sim.surface_mesh()
    assert v.dtype == np.float32 and v.ndim == 2 and v.shape[1] == 3 and len(v) > 0
    assert t.dtype == np.uint32 and t.ndim == 2 and t.shape[1] == 3 and t.max() < len(v)
    out = tmp_path / "run"
    cli("run", "hydrostatic", "--backend", "seq", "--frames", "1", "--mesh-every", "1",
        "--set", "simulation.spacing=0.1", "--out", str(out))
    m = meshio.read(out / "frame_00000.obj")
    assert m.points.shape == v.shape and m.cells_dict["triangle"].shape == t.shape
    # The reconstruction is multithreaded: run to run the vertices come in another order and
    # differ in their last bits, so the two meshes are compared by what they enclose.
    def volume(p, tri):
        p = p.astype(np.float64)
        return np.einsum("ij,ij->i", p[tri[:, 0]], np.cross(p[tri[:, 1]], p[tri[:, 2]])).sum() / 6.0
    vol = volume(v, t)
    assert vol > 0.9 and abs(volume(m.points, m.cells_dict["triangle"]) / vol - 1.0) < 1e-5, vol
    assert np.allclose(m.points.min(axis=0), v.min(axis=0), atol=1e-5) and np.allclose(m.points.max(axis=0), v.max(axis=0), atol=1e-5)
    with pytest.raises(ValueError, match="is 2D"):
        iisph.Simulation("hydrostatic_2d", backend="seq").surface_mesh()


def test_a_moving_obstacle_runs_from_python_and_matches_the_cli(tmp_path):
    """wave_flume_2d's piston ([obstacle.motion]) from Python: the same state as `iisph run`
    after the same steps, seq equal to rayon, the gauges by name; a bad motion raises
    ValueError with the one-line reason."""
    fast = {"obstacle.0.motion.frequency": "2.0", "obstacle.0.motion.ramp": "0.1"}
    a = iisph.Simulation("wave_flume_2d", backend="seq", overrides=fast)
    b = iisph.Simulation("wave_flume_2d", backend="rayon", overrides=fast)
    a.advance_to(0.2)
    b.advance_to(0.2)
    assert np.array_equal(a.positions, b.positions)
    out = tmp_path / "run"
    cli("run", "wave_flume_2d", "--backend", "seq", "--until", "0.2", "--set", "obstacle.0.motion.frequency=2.0",
        "--set", "obstacle.0.motion.ramp=0.1", "--out", str(out))
    assert a.state_hash() == json.loads((out / "summary.json").read_text())["state_hash"]
    assert set(a.probes()) == {"gauge_1m", "gauge_1.5m"}
    assert abs(a.probes()["gauge_1m"] - 0.25) < 0.01
    with pytest.raises(ValueError, match="strictly increasing"):
        iisph.Simulation("wave_flume_2d", backend="seq",
                         overrides={"obstacle.0.motion": '{type = "keyframes", times = [1.0, 0.5], offsets = [[0, 0], [0.1, 0]]}'})


def test_a_rigid_body_runs_from_python_and_matches_the_cli(tmp_path):
    """crate_dam_break_2d's crate ([obstacle.body]) from Python: bodies() by column, the
    same state as `iisph run` after the same (fixed) steps and the values of the last row
    of its bodies.csv; the crate starts on the pool's surface and settles into it; a bad
    body raises ValueError."""
    fixed = {"simulation.adaptive_time_step": "false"}
    sim = iisph.Simulation("crate_dam_break_2d", backend="seq", overrides=fixed)
    cols = list(sim.bodies())
    assert cols[:4] == ["obstacle.0.x", "obstacle.0.y", "obstacle.0.angle", "obstacle.0.vx"]
    assert abs(sim.bodies()["obstacle.0.y"] - 0.16) < 1e-6
    sim.advance_to(0.1)
    got = sim.bodies()
    assert 0.1 < got["obstacle.0.y"] < 0.16 and got["obstacle.0.vy"] < 0.0, got
    out = tmp_path / "run"
    cli("run", "crate_dam_break_2d", "--backend", "seq", "--until", "0.1", "--set", "simulation.adaptive_time_step=false",
        "--out", str(out))
    assert sim.state_hash() == json.loads((out / "summary.json").read_text())["state_hash"]
    rows = (out / "bodies.csv").read_text().splitlines()
    assert rows[0].split(",") == ["time"] + cols
    last = [float(c) for c in rows[-1].split(",")]
    assert abs(last[0] - sim.time) < 1e-9
    # The pose and velocities; the forces are means over different spans (the CLI's over
    # its last frame, Python's since the previous bodies() call).
    for name, value in zip(cols, last[1:]):
        if name.split(".")[-1][0] not in "ft":
            assert abs(value - got[name]) <= 1e-5 * max(1.0, abs(got[name])), name
    # Settling into the pool, the water's mean push over 0.1 s is upward and of the order of
    # the crate's weight (0.24 x 0.16 m at 500 kg/m^3: 188 N/m).
    assert 0.0 < got["obstacle.0.fy"] < 400.0, got["obstacle.0.fy"]
    with pytest.raises(ValueError, match="exactly one of density"):
        iisph.Simulation("crate_dam_break_2d", overrides={"obstacle.0.body.mass": "3.0"})


def test_an_emitter_and_a_drain_run_from_python_and_match_the_cli(tmp_path):
    """fountain_2d's jet ([[emitter]]) and weir ([[drain]]) from Python: the arrays hold
    the capacity from the start, born_count grows as the jet emits, live() leaves out the
    unborn and the drained, stats counts the drained, and the state is the CLI's after the
    same (fixed) steps, whose PLY holds the live particles alone."""
    fixed = {"simulation.adaptive_time_step": "false"}
    sim = iisph.Simulation("fountain_2d", backend="rayon", overrides=fixed)
    n, born0 = sim.fluid_count, sim.born_count
    assert born0 == 6000 + 6 and n > born0  # the pool and the jet's first layer
    sim.advance_to(1.6)
    live = sim.live()
    assert live.shape == (n,) and live.dtype == np.bool_
    assert sim.born_count > born0 and sim.stats["drained"] > 0
    assert live.sum() == sim.born_count - sim.stats["drained"] - sim.stats["lost"]
    assert not live[sim.born_count:].any()
    out = tmp_path / "run"
    cli("run", "fountain_2d", "--backend", "rayon", "--until", "1.6", "--ply-every", "80",
        "--set", "simulation.adaptive_time_step=false", "--out", str(out))
    assert sim.state_hash() == json.loads((out / "summary.json").read_text())["state_hash"]
    ids, x = read_ply(out / "frame_00080.ply")
    assert list(ids) == list(np.flatnonzero(live))
    assert np.array_equal(x, sim.positions[live])
