"""iisph.sweep and `iisph sweep` on a real Dask LocalCluster of 2 worker processes.

Needs the package with its sweep extra (`pip install './crates/iisph-py[sweep]'`) and the
CLI built (`cargo build --release`; IISPH_BIN overrides target/release/iisph).
"""

import csv
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import iisph
from iisph.sweep import pareto

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("IISPH_BIN", str(ROOT / "target" / "release" / "iisph"))
os.environ["IISPH_BIN"] = BIN
# A 2 x 3 sweep of a small 2D tank (400 particles, 3 frames: a fraction of a second each).
SMALL = {
    "scene": "hydrostatic_2d",
    "frames": 3,
    "axis": [
        {"key": "solver.eta", "values": [0.01, 0.001]},
        {"key": "simulation.time_step", "values": [0.002, 0.003, 0.004]},
    ],
}


def alone(tmp_path, name, *sets, backend="rayon", frames=3):
    """The state hash of one run made alone with the CLI."""
    cmd = [BIN, "run", "hydrostatic_2d", "--backend", backend, "--frames", str(frames), "--out", str(tmp_path / name)]
    for s in sets:
        cmd += ["--set", s]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return done.stderr.strip().split("state ")[-1]


def test_a_2x3_sweep_gives_6_rows_equal_to_running_each_alone(tmp_path):
    rows = iisph.sweep(SMALL, tmp_path / "out", workers=2, progress=False)
    assert len(rows) == 6 and len({r["key"] for r in rows}) == 6
    assert all(r["status"] == "ok" and r["exit_code"] == 0 for r in rows), rows
    for i, r in enumerate(rows):
        eta, dt = r["solver.eta"], r["simulation.time_step"]
        assert r["state_hash"] == alone(tmp_path, f"alone{i}", f"solver.eta={eta}", f"simulation.time_step={dt}")
        assert r["steps"] == 3 and r["fluid_particles"] == 400 and Path(r["out"]).is_dir()
    # The table on disk holds the same rows, in CSV and Parquet.
    with open(tmp_path / "out" / "results.csv", newline="") as f:
        on_disk = list(csv.DictReader(f))
    assert [r["key"] for r in on_disk] == [r["key"] for r in rows]
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "out" / "results.parquet").num_rows == 6
    assert (tmp_path / "out" / "cost_error.png").is_file()


def test_a_second_invocation_runs_nothing_new(tmp_path):
    out = tmp_path / "out"
    first = iisph.sweep(SMALL, out, workers=2, progress=False)
    stamps = {r["key"]: (Path(r["out"]) / "summary.json").stat().st_mtime_ns for r in first}
    started = time.time()
    second = iisph.sweep(SMALL, out, workers=2, progress=False)
    assert [r["key"] for r in second] == [r["key"] for r in first]
    assert {r["key"]: (Path(r["out"]) / "summary.json").stat().st_mtime_ns for r in second} == stamps
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(stamps)
    # No cluster was started: a few --print-scene calls only.
    assert time.time() - started < 20


def test_an_impossible_variant_is_a_row_with_its_error_and_the_rest_finish(tmp_path):
    spec = {
        "scene": "hydrostatic_2d",
        "frames": 5,
        "axis": [{"key": "solver.eta", "values": [0.01, -1.0]}, {"key": "simulation.time_step", "values": [0.003, 0.2]}],
        "combine": "zip",
    }
    rows = iisph.sweep(spec, tmp_path / "out", workers=2, progress=False)
    ok, bad = rows
    assert ok["status"] == "ok" and ok["exit_code"] == 0
    assert bad["status"] == "failed" and bad["exit_code"] == 2 and "solver.eta" in bad["error"], bad
    # A run that blows up exits 3 and is recorded as such.
    spec["axis"] = [{"key": "simulation.time_step", "values": [0.003, 0.2]}]
    rows = iisph.sweep(spec, tmp_path / "out2", workers=2, progress=False)
    assert rows[0]["status"] == "ok"
    assert rows[1]["status"] == "failed" and rows[1]["exit_code"] == 3 and "step" in rows[1]["error"], rows[1]
    # Failed runs are run again by the next invocation; finished ones are not.
    again = iisph.sweep(spec, tmp_path / "out2", workers=2, progress=False)
    assert again[1]["status"] == "failed" and (Path(again[0]["out"]) / "summary.json").stat().st_mtime_ns == (
        Path(rows[0]["out"]) / "summary.json"
    ).stat().st_mtime_ns


def test_a_killed_worker_has_its_run_retried_and_every_run_is_in_the_table_once(tmp_path):
    import dask
    from distributed import Client, LocalCluster

    spec = {
        "scene": "hydrostatic_2d",
        "frames": 1500,
        "set": {"simulation.spacing": 0.025},
        "axis": [{"key": "solver.eta", "values": [0.01, 0.005, 0.002, 0.001]}],
    }
    dask.config.set({"distributed.scheduler.allowed-failures": 3})
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, resources={"RUN": 1}, dashboard_address=None) as cluster, Client(cluster) as client:
        killed = []

        runs = tmp_path / "out" / "runs"

        def kill_one():
            # A worker seen running a run, killed by pid once every busy worker's run has
            # its folder (the run is under way; each takes seconds). Its nanny starts a new one.
            deadline = time.time() + 60
            while time.time() < deadline and not killed:
                busy = [w for w, tasks in client.processing().items() if tasks]
                started = list(runs.glob(".*")) if runs.is_dir() else []
                if busy and len(started) >= len(busy):
                    pids = client.run(os.getpid, workers=[busy[0]])
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append(busy[0])
                time.sleep(0.05)

        killer = threading.Thread(target=kill_one)
        killer.start()
        rows = iisph.sweep(spec, tmp_path / "out", client=client, progress=False)
        killer.join()
    assert killed, "no worker was seen running"
    assert len(rows) == 4 and len({r["key"] for r in rows}) == 4
    assert all(r["status"] == "ok" for r in rows), [(r["status"], r["error"]) for r in rows]
    # The killed run was tried twice, the others once.
    assert sorted(r["attempts"] for r in rows) == [1, 1, 1, 2], [r["attempts"] for r in rows]
    with open(tmp_path / "out" / "results.csv", newline="") as f:
        assert sorted(r["key"] for r in csv.DictReader(f)) == sorted(r["key"] for r in rows)
    # Nothing left behind by the killed attempt but the retry's folder.
    assert sorted(p.name for p in (tmp_path / "out" / "runs").iterdir()) == sorted(r["key"] for r in rows)


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"frames": 3}, "`scene` must name"),
        ({"scene": "hydrostatic_2d", "axes": []}, "unknown key `axes`"),
        ({"scene": "hydrostatic_2d", "combine": "cross"}, "neither `product` nor `zip`"),
        ({"scene": "hydrostatic_2d", "axis": [{"key": "solver.eta", "values": []}]}, "non-empty list"),
        ({"scene": "hydrostatic_2d", "axis": [{"key": "solver.eta"}]}, "non-empty list"),
        ({"scene": "hydrostatic_2d", "combine": "zip", "axis": [{"key": "a.b", "values": [1, 2]}, {"key": "c.d", "values": [1]}]}, "one length"),
        ({"scene": "hydrostatic_2d", "until": 1, "frames": 3}, "not both"),
        ({"scene": "hydrostatic_2d", "frames": 0}, "at least 1"),
        ({"scene": "hydrostatic_2d", "args": ["--out", "x"]}, "must not contain --out"),
        ({"scene": "hydrostatic_2d", "backend": "cuda"}, "none of"),
        ({"scene": "hydrostatic_2d", "reference": {"probe": "P1", "csv": "nowhere.csv"}}, "no such file"),
        ({"scene": "no_such_scene"}, "no_such_scene"),
        ({"scene": "hydrostatic_2d", "axis": [{"key": "solver.eta", "values": [0.01, 0.01]}]}, "same scene"),
    ],
)
def test_bad_sweeps_are_refused_with_one_line_before_anything_runs(tmp_path, spec, message):
    with pytest.raises(iisph.SweepError, match=message) as e:
        iisph.sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "out" / "runs").exists() or not any((tmp_path / "out" / "runs").iterdir())


def test_the_command_line_runs_a_sweep_file_and_refuses_a_bad_one(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('scene = "hydrostatic_2d"\nframes = 2\n[[axis]]\nkey = "solver.eta"\nvalues = [0.01, 0.001]\n')
    env = dict(os.environ, IISPH_PYTHON=sys.executable)
    done = subprocess.run([BIN, "sweep", str(good), "--out", str(tmp_path / "out"), "--workers", "2"], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert "2 of 2 runs ok" in done.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('scene = "hydrostatic_2d"\n[[axis]]\nkey = "solver.eta"\nvalue = [0.01]\n')
    done = subprocess.run([BIN, "sweep", str(bad), "--out", str(tmp_path / "out2")], capture_output=True, text=True, env=env)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown key `value`" in lines[0], done.stderr


def test_a_reference_scores_each_run(tmp_path):
    # The tank's floor sensor against its own hydrostatic value: rho0 g L over time.
    ref = tmp_path / "ref.csv"
    ref.write_text("# a flat line at 9810 Pa\nt,p\n0.05,9810\n0.1,9810\n0.2,9810\n0.3,9810\n0.9,9810\n")
    scene = tmp_path / "tank.toml"
    base = subprocess.run([BIN, "run", "hydrostatic_2d", "--print-scene"], capture_output=True, text=True, check=True).stdout
    scene.write_text(base + '\n[[probe]]\nname = "floor"\nkind = "pressure"\nposition = [0.5, 0.0]\nsize = 0.1\n')
    spec = {"scene": str(scene), "until": 0.3, "axis": [{"key": "solver.eta", "values": [0.01, 0.001]}],
            "reference": {"probe": "floor", "csv": str(ref)}}
    rows = iisph.sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert all(r["status"] == "ok" for r in rows), rows
    import numpy as np

    for r in rows:
        # The RMS over the reference's times within the run (0.9 s is past its end).
        with open(Path(r["out"]) / "probes.csv", newline="") as f:
            samples = [(float(x["time"]), float(x["floor"])) for x in csv.DictReader(f) if x["floor"]]
        t, p = np.array(samples).T
        expected = np.sqrt(np.mean((np.interp([0.05, 0.1, 0.2, 0.3], t, p) - 9810.0) ** 2))
        assert r["score"] == pytest.approx(expected, rel=1e-9) and r["score"] > 0


def test_a_scene_axis_runs_each_scene_with_the_other_axes(tmp_path):
    # Two bundled scenes, zipped with a probe list each (inline tables in an axis value).
    probes = [[{"name": "level", "kind": "level", "position": [0.5, 0.0]}],
              [{"name": "level", "kind": "level", "position": [0.5, 0.0, 0.5]}]]
    spec = {"combine": "zip", "frames": 2, "axis": [{"key": "scene", "values": ["hydrostatic_2d", "hydrostatic"]},
                                                     {"key": "probe", "values": probes}]}
    rows = iisph.sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    assert [r["fluid_particles"] for r in rows] == [400, 8000]
    assert rows[0]["state_hash"] == alone(tmp_path, "alone2d", frames=2)
    for r in rows:
        with open(Path(r["out"]) / "probes.csv", newline="") as f:
            levels = [float(x["level"]) for x in csv.DictReader(f)]
        assert len(levels) == 3 and all(0.95 < h < 1.1 for h in levels), levels
    with pytest.raises(iisph.SweepError, match="not both"):
        iisph.sweep(dict(spec, scene="hydrostatic_2d"), tmp_path / "out2", workers=1, progress=False)
    with pytest.raises(iisph.SweepError, match="no_such_scene"):
        iisph.sweep({"axis": [{"key": "scene", "values": ["hydrostatic_2d", "no_such_scene"]}]}, tmp_path / "out3", workers=1, progress=False)


def test_validate_runs_the_dam_break_study_as_a_sweep_with_the_same_results(tmp_path):
    # The same five runs in one process and as `iisph run` processes on Dask: seq ==
    # rayon bitwise on any thread count, so every error is the same number.
    env = dict(os.environ, IISPH_PYTHON=sys.executable, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    tables = []
    for name, extra in (("in_process", []), ("sweep", ["--sweep", "--workers", "2"])):
        cmd = [BIN, "validate", "--cases", "dam-break", "--quick", "--out", str(tmp_path / name), *extra]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        assert done.returncode == 0, done.stderr
        with open(tmp_path / name / "dam_break_error.csv", newline="") as f:
            tables.append([{k: v for k, v in r.items() if k not in ("wall_s", "sim_s")} for r in csv.DictReader(f)])
    assert len(tables[0]) == 5 and tables[0] == tables[1]
    assert len(list((tmp_path / "sweep" / "dam_break_sweep" / "runs").iterdir())) == 5


def test_gpu_runs_hold_the_gpu_resource_and_a_cluster_without_it_is_refused(tmp_path):
    # The GPU run on whatever adapter wgpu finds (lavapipe in CI) beside a rayon run.
    spec = {"scene": "hydrostatic_2d", "frames": 3, "axis": [{"key": "backend", "values": ["gpu", "rayon"]}]}
    rows = iisph.sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    assert [r["backend"] for r in rows] == ["gpu", "rayon"]
    assert rows[0]["adapter"] and rows[1]["adapter"] in (None, "")
    assert all(r["steps"] == 3 and r["worst_avg_density_error"] < 0.2 for r in rows), rows
    # A cluster whose workers hold no GPU cannot take a GPU run.
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, resources={"RUN": 1}, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            with pytest.raises(iisph.SweepError, match="needs a GPU"):
                iisph.sweep(spec, tmp_path / "out2", client=client, progress=False)


def test_pareto_front():
    pts = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (0.5, 9.0), (4.0, 0.5)]
    assert pareto(pts) == [4, 0, 1, 5]
