"""Many runs of one scene on Dask: ``iisph.sweep(...)`` and ``iisph sweep FILE --out DIR``.

A sweep file (TOML) names a base scene and axes (an axis may also pick the backend or the
scene itself: ``key = "backend"``, ``key = "scene"``); every combination (``combine =
"product"``, the default) or the axes side by side (``"zip"``) is one run of ``iisph run``
on a Dask worker. Each run is keyed by a hash of its full scene (``iisph run
--print-scene``: the file with every override applied), its backend and its extra
arguments, so a second invocation skips the runs that finished and runs only what is
missing or failed. The results table (``results.parquet`` and ``results.csv``, one row per
run) is rewritten as each run finishes, so stopping the sweep loses nothing that finished.

Without a scheduler a ``LocalCluster`` is started here: one worker per GPU for a GPU sweep,
else one per two cores, each worker running one run at a time (resource ``RUN``) with as
many rayon threads as it has Dask threads. On any other cluster the workers must declare
``RUN=1`` (and ``GPU=1`` where there is a GPU) with ``dask worker --resources``; CPU runs
take their thread count from the worker's ``--nthreads``. A run whose worker dies (killed,
out of memory) is run again on another worker, ``retries`` times, then recorded as failed
with the reason. A run that fails (a scene value the solver refuses, a blow-up: exit codes
2 and 3) is a row with its exit code and one-line error, and the sweep goes on.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import itertools
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

TOP_KEYS = {"scene", "set", "backend", "combine", "until", "frames", "args", "retries", "timeout", "axis", "reference"}
AXIS_KEYS = {"key", "values"}
REFERENCE_KEYS = {"probe", "csv", "time_column", "value_column", "time_scale", "value_scale"}
BACKENDS = ("seq", "rayon", "gpu", "auto")
# Axis keys that are not scene keys: they pick the run's backend and its base scene.
SPECIAL_AXES = ("backend", "scene")
# `iisph run` flags the sweep sets itself.
MANAGED_FLAGS = ("--out", "--set", "--backend", "--until", "--frames", "--threads", "--resume", "--print-scene", "--overwrite")
# Columns after the axis values, in order.
COLUMNS = [
    "status", "exit_code", "error", "attempts", "wall_s", "sim_time_s", "steps", "iterations_per_step",
    "worst_avg_density_error", "worst_max_density_error", "escaped_particles", "lost_particles", "score",
    "backend", "adapter", "threads", "fluid_particles", "state_hash", "host", "out", "key",
]


class SweepError(Exception):
    """A sweep that cannot run (a bad sweep file or argument, a missing package or binary):
    one line naming the problem, raised before any run starts."""


Value = Union[bool, int, float, str, list]


@dataclass
class Variant:
    """One run: its axis values (in axis order), scene overrides and backend."""

    values: Dict[str, Value]
    overrides: List[Tuple[str, str]]
    backend: str
    scene: str = ""
    key: str = ""
    # (exit code, one-line error) where `iisph run --print-scene` refused the variant.
    scene_error: Optional[Tuple[int, str]] = None


@dataclass
class Sweep:
    """A checked sweep file. ``scene`` is the base scene, or None where an axis has the key
    ``scene`` (each value a bundled name or a file, resolved like ``scene``)."""

    scene: Optional[str]
    fixed: List[Tuple[str, str]] = field(default_factory=list)
    backend: str = "rayon"
    combine: str = "product"
    until: Optional[float] = None
    frames: Optional[int] = None
    args: List[str] = field(default_factory=list)
    retries: int = 2
    timeout: Optional[float] = None
    axes: List[Tuple[str, List[Value]]] = field(default_factory=list)
    reference: Optional[Dict[str, Any]] = None

    def variants(self) -> List[Variant]:
        keys = [k for k, _ in self.axes]
        lists = [v for _, v in self.axes]
        combos = itertools.product(*lists) if self.combine == "product" else zip(*lists)
        out = []
        for combo in combos:
            values = dict(zip(keys, combo))
            backend = str(values.get("backend", self.backend))
            scene = str(values.get("scene", self.scene))
            overrides = self.fixed + [(k, toml_literal(v)) for k, v in values.items() if k not in SPECIAL_AXES]
            out.append(Variant(values, overrides, backend, scene))
        return out or [Variant({}, [], self.backend, str(self.scene))]

    def scenes(self) -> List[str]:
        """Every scene a run starts from, each once, in axis order."""
        axis = dict(self.axes).get("scene")
        return list(dict.fromkeys(axis)) if axis is not None else [str(self.scene)]


def toml_literal(v: Value) -> str:
    """A value as `iisph run --set` reads it (a TOML value)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):  # an inline table, e.g. in a list of probes
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_literal(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(toml_literal(x) for x in v) + "]"


def _toml_load(path: Path) -> dict:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - exercised on Python < 3.11 only
        import tomli as tomllib
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise SweepError(f"{path}: no such sweep file") from None
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{path}: not TOML: {e}") from None


def load(spec: Union[str, os.PathLike, dict]) -> Tuple[Sweep, Path]:
    """The checked sweep from a file or a dict (paths in a dict are relative to the
    current folder), and the folder its relative paths start from."""
    if isinstance(spec, dict):
        data, base, origin = spec, Path.cwd(), "the sweep"
    else:
        path = Path(spec)
        data, base, origin = _toml_load(path), path.resolve().parent, str(path)

    def bad(msg: str) -> SweepError:
        return SweepError(f"{origin}: {msg}")

    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise bad(f"unknown key `{unknown[0]}` (a sweep has {', '.join(sorted(TOP_KEYS))})")
    def scene_path(scene: str) -> str:
        return str((base / scene).resolve()) if (base / scene).is_file() else scene

    axes = data.get("axis", [])
    scene_axis = isinstance(axes, list) and any(isinstance(a, dict) and a.get("key") == "scene" for a in axes)
    scene = data.get("scene")
    if scene_axis and scene is not None:
        raise bad("give `scene` or an axis with key = \"scene\", not both")
    if not scene_axis and (not isinstance(scene, str) or not scene):
        raise bad("`scene` must name a scene file or a bundled scene")
    s = Sweep(scene=None if scene_axis else scene_path(scene))
    fixed = data.get("set", {})
    if not isinstance(fixed, dict) or any(isinstance(v, dict) for v in fixed.values()):
        raise bad('`set` must be a table of scene keys and values, e.g. set = { "simulation.spacing" = 0.025 }')
    s.fixed = [(k, toml_literal(v)) for k, v in fixed.items()]
    s.backend = data.get("backend", "rayon")
    if s.backend not in BACKENDS:
        raise bad(f"backend `{s.backend}` is none of {', '.join(BACKENDS)}")
    s.combine = data.get("combine", "product")
    if s.combine not in ("product", "zip"):
        raise bad(f"combine `{s.combine}` is neither `product` nor `zip`")
    if "until" in data and "frames" in data:
        raise bad("give `until` or `frames`, not both")
    if "until" in data:
        u = data["until"]
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not (math.isfinite(u) and u > 0):
            raise bad(f"`until` must be a positive number of seconds, got {u!r}")
        s.until = float(u)
    if "frames" in data:
        f = data["frames"]
        if isinstance(f, bool) or not isinstance(f, int) or f < 1:
            raise bad(f"`frames` must be a whole number of at least 1, got {f!r}")
        s.frames = f
    args = data.get("args", [])
    if not isinstance(args, list) or not all(isinstance(a, str) for a in args):
        raise bad("`args` must be a list of `iisph run` arguments (strings)")
    managed = [a for a in args if a.split("=")[0] in MANAGED_FLAGS]
    if managed:
        raise bad(f"`args` must not contain {managed[0]}: the sweep sets it (axes for --set and --backend)")
    s.args = args
    s.retries = data.get("retries", 2)
    if isinstance(s.retries, bool) or not isinstance(s.retries, int) or s.retries < 0:
        raise bad(f"`retries` must be a whole number >= 0, got {s.retries!r}")
    if "timeout" in data:
        t = data["timeout"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not t > 0:
            raise bad(f"`timeout` must be a positive number of seconds, got {t!r}")
        s.timeout = float(t)
    if not isinstance(axes, list):
        raise bad("`axis` must be a list of tables ([[axis]] key = ..., values = [...])")
    for i, a in enumerate(axes):
        where = f"axis {i + 1}"
        if not isinstance(a, dict):
            raise bad(f"{where} is not a table")
        extra = sorted(set(a) - AXIS_KEYS)
        if extra:
            raise bad(f"{where}: unknown key `{extra[0]}` (an axis has key and values)")
        key, values = a.get("key"), a.get("values")
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise bad(f"{where}: `key` must be a scene key such as solver.eta, or backend, or scene")
        if not isinstance(values, list) or not values:
            raise bad(f"{where} ({key}): `values` must be a non-empty list")
        if any(isinstance(v, dict) for v in values):
            raise bad(f"{where} ({key}): a value must be a number, string, boolean or list, not a table")
        if key == "backend" and any(v not in BACKENDS for v in values):
            raise bad(f"{where}: backend values must be among {', '.join(BACKENDS)}")
        if key == "scene":
            if any(not isinstance(v, str) or not v for v in values):
                raise bad(f"{where}: scene values must name scene files or bundled scenes")
            values = [scene_path(v) for v in values]
        if key in (k for k, _ in s.axes) or key in fixed:
            raise bad(f"{where}: `{key}` is already an axis or in `set`")
        s.axes.append((key, values))
    if s.combine == "zip" and len({len(v) for _, v in s.axes}) > 1:
        lens = ", ".join(f"{k} {len(v)}" for k, v in s.axes)
        raise bad(f"combine = \"zip\" needs axes of one length, got {lens}")
    ref = data.get("reference")
    if ref is not None:
        if not isinstance(ref, dict):
            raise bad("`reference` must be a table (probe, csv)")
        extra = sorted(set(ref) - REFERENCE_KEYS)
        if extra:
            raise bad(f"reference: unknown key `{extra[0]}` (it has {', '.join(sorted(REFERENCE_KEYS))})")
        if not isinstance(ref.get("probe"), str) or not isinstance(ref.get("csv"), str):
            raise bad("reference needs `probe` (a probes.csv column) and `csv` (the data's file)")
        path = base / ref["csv"]
        if not path.is_file():
            raise bad(f"reference csv {path}: no such file")
        for k in ("time_scale", "value_scale"):
            v = ref.get(k, 1.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise bad(f"reference {k} must be a positive number, got {v!r}")
        s.reference = dict(ref, csv=str(path.resolve()), data=read_reference(path, ref, bad))
    return s, base


def read_reference(path: Path, ref: dict, bad) -> List[Tuple[float, float]]:
    """The reference curve (time in s, value in the probe's unit): the CSV's `time_column`
    and `value_column` (default its first two), times `time_scale` and `value_scale`;
    lines starting with # are comments."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#")) if r]
    if len(rows) < 3:
        raise bad(f"reference csv {path}: needs a header and at least two rows")
    header = [h.strip() for h in rows[0]]
    cols = []
    for k, default in (("time_column", 0), ("value_column", 1)):
        name = ref.get(k)
        if name is None:
            cols.append(default)
        elif name in header:
            cols.append(header.index(name))
        else:
            raise bad(f"reference csv {path}: no column `{name}` (it has {', '.join(header)})")
    ts, vs = float(ref.get("time_scale", 1.0)), float(ref.get("value_scale", 1.0))
    try:
        return [(float(r[cols[0]]) * ts, float(r[cols[1]]) * vs) for r in rows[1:]]
    except (ValueError, IndexError):
        raise bad(f"reference csv {path}: a row that is not two numbers") from None


def iisph_binary() -> str:
    """The `iisph` CLI the runs use: $IISPH_BIN (set by `iisph sweep`), else `iisph` on
    PATH."""
    exe = os.environ.get("IISPH_BIN") or shutil.which("iisph")
    if not exe or not os.access(exe, os.X_OK):
        raise SweepError("no iisph binary: set IISPH_BIN to target/release/iisph, or put iisph on PATH (cargo install --path .)")
    return exe


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """The run ends with its worker (Linux: PR_SET_PDEATHSIG), so a killed worker leaves
    no run behind writing into the folder its retry will use."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except OSError:
        pass


def _run_command(exe: str, v: Variant, s: Sweep) -> List[str]:
    cmd = [exe, "run", v.scene, "--backend", v.backend]
    for k, val in v.overrides:
        cmd += ["--set", f"{k}={val}"]
    if s.until is not None:
        cmd += ["--until", repr(s.until)]
    if s.frames is not None:
        cmd += ["--frames", str(s.frames)]
    return cmd + list(s.args)


def _last_error(stderr: str) -> str:
    lines = [l.strip() for l in stderr.splitlines() if l.strip()]
    errors = [l for l in lines if l.startswith("error:")]
    line = errors[-1] if errors else (lines[-1] if lines else "")
    return line[len("error:"):].strip() if line.startswith("error:") else line


def resolve(exe: str, s: Sweep, v: Variant) -> None:
    """Sets the variant's key (a hash of its full scene, backend and arguments), or its
    scene error where `iisph run --print-scene` refuses it."""
    cmd = _run_command(exe, v, s) + ["--print-scene"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    # A refused variant is keyed by what it asked for.
    text = p.stdout if p.returncode == 0 else json.dumps([v.scene, v.overrides])
    if p.returncode != 0:
        v.scene_error = (p.returncode, _last_error(p.stderr))
    h = hashlib.sha256()
    for part in (text, v.backend, json.dumps(s.args)):
        h.update(part.encode())
        h.update(b"\0")
    v.key = h.hexdigest()[:16]


def run_one(task: dict) -> dict:
    """One run on a worker: `iisph run` into a fresh folder, renamed to the run's folder
    when it ends; the row of the results table."""
    started = time.time()
    final = Path(task["out"])
    # An attempt whose worker was killed left its folder (one attempt runs at a time):
    # each one counts as an attempt.
    stale = list(final.parent.glob(f".{final.name}.*"))
    for path in stale:
        shutil.rmtree(path, ignore_errors=True)
    tmp = final.parent / f".{final.name}.{uuid.uuid4().hex[:8]}"
    threads = task.get("threads")
    if threads is None:
        try:
            from distributed import get_worker

            threads = get_worker().state.nthreads
        except (ImportError, ValueError, AttributeError):
            threads = os.cpu_count() or 1
    cmd = task["command"] + ["--out", str(tmp)]
    if task["backend"] in ("rayon", "auto"):
        cmd += ["--threads", str(threads)]
    row = dict(task["row"], host=socket.gethostname(), threads=threads, out=str(final), attempts=len(stale) + 1)
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=task.get("timeout"), preexec_fn=_die_with_parent)
        code, err = p.returncode, (_last_error(p.stderr) if p.returncode else "")
    except subprocess.TimeoutExpired:
        code, err = -1, f"stopped after the sweep's timeout of {task['timeout']} s"
    row.update(wall_s=time.time() - started, exit_code=code, error=err, status="ok" if code == 0 else "failed")
    summary_path = tmp / "summary.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text())
        row.update({k: summary.get(k) for k in (
            "sim_time_s", "steps", "iterations_per_step", "worst_avg_density_error", "worst_max_density_error",
            "escaped_particles", "lost_particles", "adapter", "fluid_particles", "state_hash")})
        row["backend"] = summary.get("backend", row["backend"])
        if code == 0 and task.get("reference"):
            row["score"], note = score(tmp / "probes.csv", task["reference"])
            if note:
                row["error"] = note
    if tmp.exists():
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    return row


def score(probes: Path, ref: dict) -> Tuple[Optional[float], str]:
    """RMS of the run's probe against the reference at the reference's times within the
    run (linear between the run's samples), or None and why."""
    if not probes.is_file():
        return None, "no probes.csv to score against the reference"
    with open(probes, newline="") as f:
        rows = list(csv.DictReader(f))
    name = ref["probe"]
    if not rows or name not in rows[0]:
        return None, f"probes.csv has no column `{name}`"
    pts = [(float(r["time"]), float(r[name])) for r in rows if r.get(name) not in (None, "")]
    if len(pts) < 2:
        return None, f"probe `{name}` has fewer than two samples"
    import numpy as np

    t, y = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    data = [(a, b) for a, b in ref["data"] if t[0] <= a <= t[-1]]
    if not data:
        return None, f"the run ({t[0]:.3f}-{t[-1]:.3f} s) does not reach the reference's times"
    rt, rv = np.array([d[0] for d in data]), np.array([d[1] for d in data])
    return float(np.sqrt(np.mean((np.interp(rt, t, y) - rv) ** 2))), ""


class Table:
    """The results table: one row per run, written whole (atomically) after each change
    as results.parquet and results.csv."""

    def __init__(self, out: Path, axis_keys: Sequence[str]):
        self.out, self.columns = out, list(axis_keys) + COLUMNS
        self.rows: Dict[str, dict] = {}
        for row in self._read():
            self.rows[row["key"]] = row

    def _read(self) -> List[dict]:
        pq, csv_path = self.out / "results.parquet", self.out / "results.csv"
        if pq.is_file():
            import pyarrow.parquet as parquet

            return parquet.read_table(pq).to_pylist()
        if csv_path.is_file():
            with open(csv_path, newline="") as f:
                return list(csv.DictReader(f))
        return []

    def finished(self, key: str) -> bool:
        row = self.rows.get(key)
        return bool(row) and row.get("status") == "ok" and Path(str(row.get("out"))).is_dir()

    def put(self, row: dict) -> None:
        self.rows[row["key"]] = row

    def write(self, keys: Sequence[str]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as parquet

        rows = [{c: self.rows[k].get(c) for c in self.columns} for k in keys if k in self.rows]
        tmp = self.out / ".results.csv.tmp"
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, self.columns)
            w.writeheader()
            w.writerows({c: ("" if r[c] is None else r[c]) for c in self.columns} for r in rows)
        os.replace(tmp, self.out / "results.csv")
        table = pa.Table.from_pylist([{c: r[c] for c in self.columns} for r in _typed(rows, self.columns)])
        parquet.write_table(table, self.out / ".results.parquet.tmp")
        os.replace(self.out / ".results.parquet.tmp", self.out / "results.parquet")
        # The same rows as JSON, for readers without Parquet (iisph validate --sweep).
        with open(self.out / ".results.json.tmp", "w") as f:
            json.dump(rows, f, default=str)
        os.replace(self.out / ".results.json.tmp", self.out / "results.json")


def _typed(rows: List[dict], columns: Sequence[str]) -> List[dict]:
    """Rows whose every column holds one Parquet type: a column of numbers stays numeric
    (ints and floats as floats where mixed), any other mix (an axis of 1 and "a", lists)
    is written as JSON text."""
    out = [dict(r) for r in rows]
    for c in columns:
        kinds = {type(r[c]) for r in out if r[c] is not None}
        if kinds <= {int, float} and len(kinds) == 2:
            for r in out:
                r[c] = None if r[c] is None else float(r[c])
        elif len(kinds) > 1 or list in kinds:
            for r in out:
                r[c] = None if r[c] is None else (r[c] if isinstance(r[c], str) else json.dumps(r[c]))
    return out


class Progress:
    """One line on stderr: done / running / failed of the total and an ETA."""

    def __init__(self, total: int, skipped: int, enabled: bool):
        self.total, self.done, self.failed, self.enabled = total, skipped, 0, enabled
        self.running = 0
        self.started, self.fresh = time.time(), 0
        self.tty = sys.stderr.isatty()

    def update(self, ok: bool, running: int) -> None:
        self.running = running
        self.done += 1
        self.fresh += 1
        self.failed += 0 if ok else 1
        self.show()

    def show(self) -> None:
        if not self.enabled:
            return
        left = self.total - self.done
        eta = (time.time() - self.started) / self.fresh * left if self.fresh else float("nan")
        width = 30
        bar = "#" * (width * self.done // max(self.total, 1))
        line = (f"sweep [{bar:<{width}}] {self.done}/{self.total} done, {self.running} running, "
                f"{left - self.running} waiting, {self.failed} failed"
                + (f", ETA {eta:.0f} s" if math.isfinite(eta) and left else ""))
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def _resources(backend: str) -> Dict[str, int]:
    """What a run of `backend` holds on its worker: the worker (RUN), and a GPU for gpu."""
    return {"RUN": 1, **({"GPU": 1} if backend == "gpu" else {})}


def _cluster(variants: List[Variant], workers: Optional[int], retries: int):
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as e:
        raise SweepError(f"iisph sweep needs Dask: pip install 'iisph[sweep]' ({e})") from None
    gpu = any(v.backend == "gpu" for v in variants)
    cores = os.cpu_count() or 1
    n = workers or ((_gpu_count() or 1) if gpu else max(1, cores // 2))
    resources = _resources("gpu" if gpu else "rayon")
    dask.config.set({"distributed.scheduler.allowed-failures": retries})
    cluster = LocalCluster(n_workers=n, threads_per_worker=max(1, cores // n), processes=True,
                           resources=resources, dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def _gpu_count() -> int:
    try:
        p = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
        return len([l for l in p.stdout.splitlines() if l.startswith("GPU ")])
    except (OSError, subprocess.SubprocessError):
        return 0


def _check_workers(client, gpu: bool) -> None:
    workers = client.scheduler_info().get("workers", {})
    if not workers:
        raise SweepError("the scheduler has no workers")
    have = [w.get("resources", {}) for w in workers.values()]
    if not any(r.get("RUN") for r in have):
        raise SweepError("no worker declares the RUN resource: start them with `dask worker ... --resources RUN=1` (RUN=1 GPU=1 on GPU hosts)")
    if gpu and not any(r.get("GPU") for r in have):
        raise SweepError("a run needs a GPU and no worker declares GPU=1 (`dask worker ... --resources \"RUN=1 GPU=1\"`)")


def sweep(spec: Union[str, os.PathLike, dict], out: Union[str, os.PathLike] = "sweep", client=None,
          workers: Optional[int] = None, retries: Optional[int] = None, progress: bool = True) -> List[dict]:
    """Runs a sweep (a file, or a dict with the file's keys) into ``out`` and returns its
    rows (one dict per run, the results table's columns). ``client``: a
    ``distributed.Client`` to run on (default: a LocalCluster of ``workers`` workers,
    closed at the end). Raises SweepError for a bad sweep before anything runs; a run that
    fails is a row with status "failed"."""
    s, _ = load(spec)
    if retries is not None:
        if retries < 0:
            raise SweepError(f"retries must be >= 0, got {retries}")
        s.retries = retries
    if workers is not None and workers < 1:
        raise SweepError(f"workers must be at least 1, got {workers}")
    exe = iisph_binary()
    for scene in s.scenes():
        base = subprocess.run([exe, "run", scene, "--print-scene"], capture_output=True, text=True)
        if base.returncode != 0:
            raise SweepError(f"scene {scene}: {_last_error(base.stderr)}")
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    variants = s.variants()
    for v in variants:
        resolve(exe, s, v)
    if len({v.key for v in variants}) < len(variants):
        raise SweepError("two variants resolve to the same scene (an axis value that changes nothing, or a repeated value)")
    table = Table(out, [k for k, _ in s.axes])
    keys = [v.key for v in variants]
    todo = []
    for v in variants:
        row = {**v.values, "key": v.key, "backend": v.backend, "attempts": 0,
               "status": None, "score": None}
        if v.scene_error is not None:
            code, err = v.scene_error
            table.put({**row, "status": "failed", "exit_code": code, "error": err, "out": None})
        elif not table.finished(v.key):
            todo.append((v, row))
    table.write(keys)
    bar = Progress(len(variants), len(variants) - len(todo), progress)
    bar.show()
    own = client is None and bool(todo)
    cluster = None
    if own:
        client, cluster = _cluster([v for v, _ in todo], workers, s.retries)
    try:
        if todo:
            _check_workers(client, any(v.backend == "gpu" for v, _ in todo))
            _run_all(client, s, exe, out, todo, table, keys, bar)
    finally:
        bar.close()
        if own:
            client.close()
            cluster.close()
    rows = [table.rows[k] for k in keys]
    chart(out, rows, s.reference is not None)
    return rows


def _run_all(client, s: Sweep, exe: str, out: Path, todo, table: Table, keys, bar: Progress) -> None:
    from distributed import as_completed

    futures = {}
    for v, row in todo:
        task = {
            "command": _run_command(exe, v, s), "backend": v.backend, "out": str((out / "runs" / v.key).resolve()),
            "timeout": s.timeout, "reference": s.reference, "row": row,
        }
        f = client.submit(run_one, task, key=f"iisph-run-{v.key}-{uuid.uuid4().hex[:6]}", resources=_resources(v.backend), pure=False)
        futures[f] = row
    for f in as_completed(futures):
        row = futures[f]
        try:
            result = f.result()
        except Exception as e:  # the worker died more than `retries` times, or the task raised
            name = type(e).__name__
            if name == "KilledWorker":
                reason = ("its worker died on every try (KilledWorker: killed or out of memory; "
                          "tries: retries + 1 on iisph's LocalCluster, the scheduler's allowed-failures + 1 otherwise)")
            else:
                reason = f"{name}: {e}"
            result = {**row, "status": "failed", "exit_code": None, "error": reason, "attempts": None}
        table.put(result)
        table.write(keys)
        try:
            # A worker runs one run at a time (RUN = 1); more tasks may be queued on it.
            running = sum(1 for t in client.processing().values() if t)
        except Exception:  # the count is for the progress line only
            running = 0
        bar.update(result["status"] == "ok", running)


def pareto(points: Sequence[Tuple[float, float]]) -> List[int]:
    """Indices of the points no other point beats on both cost and error (lower is
    better), cheapest first."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def chart(out: Path, rows: List[dict], scored: bool) -> Optional[Path]:
    """cost_error.png: wall seconds per simulated second against the error (the score
    against the reference, else the worst mean density error) of every run that finished,
    the Pareto front joined."""
    what = "score" if scored else "worst_avg_density_error"
    pts, labels = [], []
    for r in rows:
        try:
            cost = float(r["wall_s"]) / float(r["sim_time_s"])
            err = float(r[what])
        except (TypeError, ValueError, KeyError, ZeroDivisionError):
            continue
        if r.get("status") == "ok" and math.isfinite(cost) and math.isfinite(err):
            pts.append((cost, err))
            labels.append(r["key"][:6])
    if not pts:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=18, color="#4477aa", label="runs")
    front = pareto(pts)
    ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "-o", color="#cc3311", ms=5, label="Pareto front")
    ax.set_xscale("log")
    if all(p[1] > 0 for p in pts):
        ax.set_yscale("log")
    ax.set_xlabel("wall seconds per simulated second")
    ax.set_ylabel("RMS error against the reference" if scored else "worst mean density error")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "cost_error.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: Optional[Sequence[str]] = None) -> int:
    """`python -m iisph sweep FILE ...` (what `iisph sweep` runs)."""
    p = argparse.ArgumentParser(prog="iisph sweep", description="Run many variants of a scene on Dask.")
    p.add_argument("file")
    p.add_argument("--out", default="sweep")
    p.add_argument("--scheduler", help="a running Dask scheduler (tcp://host:8786); default: a LocalCluster")
    p.add_argument("--workers", type=int)
    p.add_argument("--retries", type=int)
    a = p.parse_args(argv)
    try:
        client = None
        if a.scheduler:
            try:
                from distributed import Client
            except ImportError as e:
                raise SweepError(f"iisph sweep needs Dask: pip install 'iisph[sweep]' ({e})") from None
            try:
                client = Client(a.scheduler, timeout=30)
            except OSError as e:
                raise SweepError(f"cannot reach the scheduler {a.scheduler}: {e}") from None
        rows = sweep(a.file, a.out, client=client, workers=a.workers, retries=a.retries)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    failed = [r for r in rows if r.get("status") != "ok"]
    print(f"iisph sweep: {len(rows) - len(failed)} of {len(rows)} runs ok -> {Path(a.out) / 'results.parquet'}", file=sys.stderr)
    if failed:
        print(f"error: {len(failed)} of {len(rows)} runs failed (the first: {failed[0].get('error')}); see {Path(a.out) / 'results.csv'}", file=sys.stderr)
        return 1
    return 0

