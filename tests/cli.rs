//! The `iisph` command line: outputs, exit codes and one-line errors.

use std::path::Path;
use std::process::{Command, Output};

fn iisph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_iisph")).args(args).output().expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The one line that starts with `error:`.
fn error_line(o: &Output) -> String {
    let e = stderr(o);
    let lines: Vec<&str> = e.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got: {e}");
    lines[0].to_string()
}

const SMALL: [&str; 4] = ["--set", "simulation.scale=0.55", "--set", "simulation.artificial_viscosity=0.001"];

#[test]
fn run_writes_stats_summary_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iisph(&[&["run", "breaking_dam", "--frames", "6", "--ply-every", "3", "--out", out.to_str().unwrap()], &SMALL[..]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    // The block is not a whole number of spacings: one warning line says what was built.
    let warnings: Vec<String> = stderr(&o).lines().filter(|l| l.contains("warning")).map(String::from).collect();
    assert!(warnings.len() == 1 && warnings[0].contains("less water"), "{warnings:?}");
    let csv = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "frame",
        "sim_time_s",
        "fluid_particles",
        "steps",
        "iterations_per_step",
        "solver_error",
        "avg_density_error",
        "max_density_error",
        "escaped",
        "lost",
        "physics_ms",
    ] {
        assert!(header.contains(&col), "stats.csv lacks {col}");
    }
    assert_eq!(lines.count(), 6);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "backend",
        "adapter",
        "scene",
        "fluid_particles",
        "boundary_particles",
        "frames",
        "mean_physics_ms",
        "iterations_per_step",
        "worst_avg_density_error",
        "worst_max_density_error",
        "escaped_particles",
        "lost_particles",
        "memory_bytes",
        "bytes_per_particle",
        "state_hash",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["adapter"], serde_json::Value::Null);
    assert_eq!(summary["frames"], 6);
    assert_eq!(summary["escaped_particles"], 0);
    let n = summary["fluid_particles"].as_u64().unwrap() as usize;
    // Frame 0 is the initial state, at rest.
    for frame in ["frame_00000.ply", "frame_00003.ply", "frame_00006.ply"] {
        check_ply(&out.join(frame), n, 500.0..1100.0);
    }
    assert!(!out.join("frame_00004.ply").exists());
}

/// `--*-every 0` is refused (leaving the flag out writes none), as are `--until` with
/// `--frames` and a non-positive `--until`.
#[test]
fn zero_every_and_bad_until_are_refused() {
    for args in [
        &["--ply-every", "0"][..],
        &["--vtk-every", "0"],
        &["--png-every", "0"],
        &["--checkpoint-every", "0"],
        &["--until", "0"],
        &["--until", "-1"],
        &["--until", "1", "--frames", "3"],
    ] {
        let o = iisph(&[&["run", "breaking_dam", "--out", "/tmp/never"], args].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(error_line(&o).len() < 200, "{args:?}: {}", stderr(&o));
    }
}

fn csv_column(out: &Path, name: &str) -> Vec<f64> {
    let csv = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let mut lines = csv.lines();
    let col = lines.next().unwrap().split(',').position(|c| c == name).unwrap();
    lines.map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect()
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `--until T` stops at exactly T simulated seconds with the adaptive step and with a
/// fixed one, and every frame ends at a multiple of the frame interval (5 steps of
/// 3.5 ms = 17.5 ms; the adaptive run shortens the steps that would cross one).
#[test]
fn until_stops_at_the_time_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    for adaptive in ["true", "false"] {
        let out = dir.path().join(adaptive);
        let o = iisph(
            &[
                &["run", "breaking_dam", "--backend", "rayon", "--until", "0.1", "--out", out.to_str().unwrap()][..],
                &["--set", &format!("simulation.adaptive_time_step={adaptive}"), "--set", "simulation.steps_per_frame=5"],
                &SMALL[..],
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let s = summary(&out);
        assert_eq!(s["sim_time_s"].as_f64().unwrap(), 0.1, "adaptive {adaptive}");
        let times = csv_column(&out, "sim_time_s");
        assert_eq!(times.len(), 6, "ceil(0.1 / 0.0175) frames");
        // stats.csv prints 9 decimals; a frame is 5 of the f32 step 0.0035 (0.0035000001 s).
        let interval = 5.0 * 0.0035f32 as f64;
        for (k, t) in times.iter().enumerate() {
            let expected = if k == 5 { 0.1 } else { (k + 1) as f64 * interval };
            assert!((t - expected).abs() < 1e-9, "adaptive {adaptive}: frame {} ends at {t}, not {expected}", k + 1);
        }
        if adaptive == "true" {
            // The adaptive step took steps other than 3.5 ms, or the frames were not cut.
            let steps = csv_column(&out, "steps");
            assert!(steps.iter().any(|&n| n != 5.0), "{steps:?}");
        }
    }
}

/// A checkpoint taken inside a frame (as `last_good.iisph` is when a step fails there,
/// with `steps_per_frame` > 1) resumes, finishes the frame, and ends in the state of the
/// uninterrupted run; a real mid-frame failure says where its last good state is.
#[test]
fn a_mid_frame_checkpoint_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let sets =
        ["--set", "simulation.steps_per_frame=4", "--set", "simulation.scale=0.55", "--set", "simulation.artificial_viscosity=0.001"];
    let whole = dir.path().join("whole");
    let o = iisph(&[&["run", "breaking_dam", "--backend", "rayon", "--frames", "5", "--out", whole.to_str().unwrap()][..], &sets].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let overrides: Vec<(String, String)> =
        sets.chunks(2).map(|kv| kv[1].split_once('=').map(|(k, v)| (k.to_string(), v.to_string())).unwrap()).collect();
    let mut sim =
        iisph_core::Simulation::new(iisph_core::Scene::load("breaking_dam", &overrides).unwrap(), iisph_core::Exec::Rayon).unwrap();
    for _ in 0..6 {
        sim.step().unwrap();
    }
    let ck = dir.path().join("mid.iisph");
    sim.checkpoint().write(&ck).unwrap();
    let part = dir.path().join("part");
    let o = iisph(&["run", "--resume", ck.to_str().unwrap(), "--frames", "5", "--backend", "seq", "--out", part.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&part)["state_hash"], summary(&whole)["state_hash"]);
    // Steps since t = 0, the checkpointed six included; this invocation resumed at step 6.
    assert_eq!(summary(&part)["steps"], 20);
    assert_eq!(summary(&part)["resumed_at_step"], 6);

    let failed = dir.path().join("failed");
    let o = Command::new(env!("CARGO_BIN_EXE_iisph"))
        .args([&["run", "breaking_dam", "--backend", "rayon", "--frames", "5", "--out", failed.to_str().unwrap()][..], &sets].concat())
        .env("IISPH_FAULT_NAN_VELOCITY", "7:100")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("last good state (step 6"), "{}", stderr(&o));
    // That state is the one before the NaN was injected (until the accepted state was
    // kept apart, it held the NaN and --resume refused it): resumed, it ends where the
    // uninterrupted run does, as the failure's advice says.
    let o = iisph(&[
        "run",
        "--resume",
        failed.join("last_good.iisph").to_str().unwrap(),
        "--backend",
        "seq",
        "--out",
        failed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&failed)["state_hash"], summary(&whole)["state_hash"]);
}

/// Failures are caught on every backend at the step they happen: a NaN injected into one
/// velocity before step 5 exits 3 naming step 5 and that particle (a NaN is not retaken),
/// and a time step far too large (0.2 s: 57 times the scene's) is retaken with half the
/// step five times each step and still fails within three steps, naming the step, the
/// particle and the retakes; both write last_good.iisph.
#[test]
fn failures_exit_3_on_every_backend() {
    let dir = tempfile::tempdir().unwrap();
    for backend in ["seq", "rayon", "gpu"] {
        let out = dir.path().join(format!("nan-{backend}"));
        let o = Command::new(env!("CARGO_BIN_EXE_iisph"))
            .args(
                [&["run", "breaking_dam", "--backend", backend, "--frames", "12", "--out", out.to_str().unwrap()][..], &SMALL[..]].concat(),
            )
            .env("IISPH_FAULT_NAN_VELOCITY", "5:100")
            .output()
            .unwrap();
        if backend == "gpu" && o.status.code() == Some(4) && std::env::var_os("IISPH_REQUIRE_GPU").is_none() {
            eprintln!("no GPU adapter here: {}", stderr(&o));
            continue;
        }
        assert_eq!(o.status.code(), Some(3), "{backend}: {}", stderr(&o));
        let line = error_line(&o);
        assert!(line.contains("step 5: particle 100 has a non-finite velocity"), "{backend}: {line}");
        assert!(out.join("last_good.iisph").exists() && out.join("last_good.ply").exists(), "{backend}");
        assert_eq!(summary(&out)["status"], "failed");

        let out = dir.path().join(format!("dt-{backend}"));
        let o = iisph(
            &[
                &[
                    "run",
                    "breaking_dam",
                    "--backend",
                    backend,
                    "--frames",
                    "3",
                    "--set",
                    "simulation.time_step=0.2",
                    "--out",
                    out.to_str().unwrap(),
                ][..],
                &SMALL[..],
            ]
            .concat(),
        );
        assert_eq!(o.status.code(), Some(3), "{backend}: {}", stderr(&o));
        let line = error_line(&o);
        let step = ["step 1:", "step 2:", "step 3:"].iter().any(|s| line.contains(s));
        assert!(step && line.contains("(particle ") && line.contains("after 5 retakes"), "{backend}: {line}");
        assert!(out.join("last_good.iisph").exists(), "{backend}");
    }
}

/// A binary little-endian PLY with the documented properties and `n` records whose ids
/// are 0..n in order, with densities in `density_range`.
fn check_ply(path: &Path, n: usize, density_range: std::ops::Range<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("a PLY header") + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(header.contains(&format!("element vertex {n}\n")));
    let props: Vec<&str> = header.lines().filter_map(|l| l.strip_prefix("property ")).collect();
    assert_eq!(props, ["uint id", "float x", "float y", "float z", "float vx", "float vy", "float vz", "float density", "float pressure"]);
    let body = &bytes[end..];
    assert_eq!(body.len(), n * 36);
    for (i, rec) in body.chunks(36).enumerate().step_by(97) {
        assert_eq!(u32::from_le_bytes(rec[..4].try_into().unwrap()) as usize, i);
        let density = f32::from_le_bytes(rec[28..32].try_into().unwrap());
        assert!(density_range.contains(&density), "density {density}");
    }
}

#[test]
fn seq_and_rayon_give_the_same_state_hash() {
    let dir = tempfile::tempdir().unwrap();
    let hash = |backend: &str| {
        let out = dir.path().join(backend);
        let o =
            iisph(&[&["run", "two_blocks", "--frames", "20", "--backend", backend, "--out", out.to_str().unwrap()], &SMALL[..]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        s["state_hash"].as_str().unwrap().to_string()
    };
    assert_eq!(hash("seq"), hash("rayon"));
}

/// Each bad input gives exit code 2 and one error line naming the problem.
#[test]
fn bad_scenes_exit_2_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/breaking_dam.toml")).unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown_key", good.replace("artificial_viscosity = 0.001", "artificial_viscosty = 0.001"), "unknown field `artificial_viscosty`"),
        ("negative_spacing", good.replace("spacing = 0.09", "spacing = -0.09"), "simulation.spacing must be a positive"),
        ("fluid_outside", good.replace("max = [2.25, 2.7, 3.0]", "max = [2.25, 2.7, 9.0]"), "outside the domain"),
        ("no_fluid", good.replace("[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [2.25, 2.7, 3.0]\n", ""), "no fluid"),
        ("malformed", good.replace("time_step = 0.0035", "time_step = = 0.0035"), "malformed.toml:"),
    ];
    for (name, text, expected) in cases {
        assert_ne!(text, good, "{name}: the replacement did not apply");
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let o = iisph(&["run", path.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        let line = error_line(&o);
        assert!(line.contains(expected), "{name}: {line}");
    }
    for (args, expected) in [
        (vec!["run", "no_such_scene"], "neither a file nor a bundled scene"),
        (vec!["run", "--set", "simulation.time_step"], "expected KEY=VALUE"),
        (vec!["run", "--set", "solver.method=pcisph"], "unknown variant `pcisph`"),
        (vec!["run", "--set", "simulation.spacing=0"], "simulation.spacing must be a positive"),
    ] {
        let o = iisph(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(error_line(&o).contains(expected), "{args:?}: {}", stderr(&o));
    }
    let o = iisph(&["run", "--backend", "cuda"]);
    assert_eq!(o.status.code(), Some(2));
}

/// A run whose steps cannot be made to hold (WCSPH at the IISPH step with a speed limit of
/// 3 m/s, which the collapsing dam passes however short the step) exits with code 3,
/// names the step and particle, and writes the last good state and a summary that says it
/// failed. (Until the steps were checked and retaken, WCSPH at this step blew up by
/// itself; retaken steps now carry it through.)
#[test]
fn blow_up_exits_3_and_keeps_the_last_good_state() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("wcsph");
    let o = iisph(
        &[
            &["run", "breaking_dam", "--frames", "300", "--set", "solver.method=wcsph", "--set", "simulation.speed_limit=3"][..],
            &["--out", out.to_str().unwrap()],
            &SMALL[..],
        ]
        .concat(),
    );
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let line = error_line(&o);
    assert!(line.contains("step") && line.contains("particle"), "{line}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    let n = summary["fluid_particles"].as_u64().unwrap() as usize;
    // A blowing-up WCSPH state is compressed, but its values are finite and positive.
    check_ply(&out.join("last_good.ply"), n, 1.0..1e5);
}

/// `--backend gpu` runs on the GPU adapter (lavapipe in CI), names it in summary.json and
/// ends near the CPU's state (the PLY densities are physical); without any adapter it
/// exits with code 4 and one line.
#[test]
fn gpu_backend_runs_or_exits_4() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gpu");
    let o = Command::new(env!("CARGO_BIN_EXE_iisph"))
        .args(
            [
                &["run", "breaking_dam", "--backend", "gpu", "--frames", "10", "--ply-every", "10", "--out", out.to_str().unwrap()],
                &SMALL[..],
            ]
            .concat(),
        )
        .output()
        .unwrap();
    if o.status.code() == Some(4) && std::env::var_os("IISPH_REQUIRE_GPU").is_none() {
        eprintln!("no GPU adapter here: {}", stderr(&o));
    } else {
        assert!(o.status.success(), "{}", stderr(&o));
        let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["backend"], "gpu");
        assert!(summary["adapter"].as_str().is_some_and(|a| !a.is_empty()));
        assert_eq!(summary["escaped_particles"], 0);
        assert!(summary["worst_avg_density_error"].as_f64().unwrap() <= 0.001);
        if let Some(passes) = summary["pass_ms"].as_object() {
            assert!(passes.get("pressure_solve").and_then(|v| v.as_f64()).is_some_and(|ms| ms > 0.0), "{passes:?}");
        }
        let n = summary["fluid_particles"].as_u64().unwrap() as usize;
        check_ply(&out.join("frame_00010.ply"), n, 500.0..1100.0);
    }
    let o = Command::new(env!("CARGO_BIN_EXE_iisph"))
        .args(["run", "--backend", "gpu", "--frames", "1", "--out", dir.path().join("none").to_str().unwrap()])
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .env("VK_DRIVER_FILES", "/nonexistent.json")
        .env("WGPU_BACKEND", "vulkan")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(error_line(&o).contains("no GPU adapter"), "{}", stderr(&o));
}

/// `--png-every` renders PNGs of the set size with any backend (rayon here, uploaded to
/// the GPU adapter), fills render_ms on rendered frames only, and refuses a bad size.
#[test]
fn png_every_renders_frames_with_a_cpu_backend() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("png");
    let args = ["run", "breaking_dam", "--backend", "rayon", "--frames", "4", "--png-every", "2", "--image-size", "160x90"];
    let o = iisph(&[&args[..], &["--out", out.to_str().unwrap()], &SMALL[..]].concat());
    if o.status.code() == Some(4) && std::env::var_os("IISPH_REQUIRE_GPU").is_none() {
        eprintln!("no GPU adapter here: {}", stderr(&o));
        return;
    }
    assert!(o.status.success(), "{}", stderr(&o));
    for frame in ["frame_00002.png", "frame_00004.png"] {
        let img = image::open(out.join(frame)).unwrap().to_rgba8();
        assert_eq!(img.dimensions(), (160, 90));
        assert!(img.pixels().any(|p| p.0 != iisph_gpu::BACKGROUND), "{frame} is blank");
    }
    assert!(!out.join("frame_00003.png").exists());
    let csv = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let col = rows[0].iter().position(|c| *c == "render_ms").expect("a render_ms column");
    let rendered: Vec<bool> = rows[1..].iter().map(|r| !r[col].is_empty()).collect();
    assert_eq!(rendered, [false, true, false, true]);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames_rendered"], 2);
    assert!(summary["mean_render_ms"].as_f64().is_some_and(|ms| ms > 0.0));
    for size in ["0x90", "160", "axb", "99999x10"] {
        let o = iisph(&["run", "--frames", "1", "--png-every", "1", "--image-size", size]);
        assert_eq!(o.status.code(), Some(2), "{size}: {}", stderr(&o));
        assert!(error_line(&o).contains("WIDTHxHEIGHT"), "{size}: {}", stderr(&o));
    }
}

/// `--checkpoint-every` then `--resume` (with `--frames` the whole run's length) ends in
/// the uninterrupted run's state (seq and rayon mixed), and stats.csv holds every frame
/// once; bad resumes exit 2 with one line.
#[test]
fn resume_continues_to_the_uninterrupted_state() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let hash = |out: &str| {
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(Path::new(out).join("summary.json")).unwrap()).unwrap();
        s["state_hash"].as_str().unwrap().to_string()
    };
    let whole = path("whole");
    let o = iisph(&[&["run", "breaking_dam", "--backend", "seq", "--frames", "30", "--out", &whole], &SMALL[..]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let part = path("part");
    let o = iisph(
        &[&["run", "breaking_dam", "--backend", "rayon", "--frames", "17", "--checkpoint-every", "5", "--out", &part], &SMALL[..]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let ck = Path::new(&part).join("checkpoint.iisph");
    let o = iisph(&["run", "--resume", ck.to_str().unwrap(), "--frames", "30", "--backend", "seq", "--out", &part]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(hash(&part), hash(&whole));
    let csv = std::fs::read_to_string(Path::new(&part).join("stats.csv")).unwrap();
    let frames: Vec<u32> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(frames, (1..=30).collect::<Vec<_>>());

    let garbage = path("garbage.iisph");
    std::fs::write(&garbage, b"not a checkpoint at all").unwrap();
    for (args, expected) in [
        (vec!["run", "--resume", garbage.as_str()], "not a usable iisph checkpoint"),
        (vec!["run", "breaking_dam", "--resume", ck.to_str().unwrap()], "drop the SCENE argument"),
        (vec!["run", "--resume", ck.to_str().unwrap(), "--frames", "10"], "past the run's 10 frames"),
        (vec!["run", "--resume", "/nonexistent/x.iisph"], "/nonexistent/x.iisph"),
    ] {
        let o = iisph(&[&args[..], &["--out", &path("bad")]].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(error_line(&o).contains(expected), "{args:?}: {}", stderr(&o));
    }
}

/// A GPU device lost mid-run (destroyed before step 25 by the fault-injection variable)
/// ends the run with exit 3 and one line naming the loss, and the last host copy of the
/// GPU state (frame 20) is written as last_good.iisph, which resumes on a CPU backend.
#[test]
fn lost_gpu_device_exits_3_and_keeps_the_last_good_state() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lost");
    let o = Command::new(env!("CARGO_BIN_EXE_iisph"))
        .args([&["run", "breaking_dam", "--backend", "gpu", "--frames", "40", "--out", out.to_str().unwrap()], &SMALL[..]].concat())
        .env("IISPH_FAULT_DEVICE_LOSS_AT_STEP", "25")
        .output()
        .unwrap();
    if o.status.code() == Some(4) && std::env::var_os("IISPH_REQUIRE_GPU").is_none() {
        eprintln!("no GPU adapter here: {}", stderr(&o));
        return;
    }
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(error_line(&o).contains("device lost"), "{}", stderr(&o));
    assert!(stderr(&o).contains("last good state (step 20"), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    assert_eq!(summary["frames"], 24);
    let n = summary["fluid_particles"].as_u64().unwrap() as usize;
    check_ply(&out.join("last_good.ply"), n, 500.0..1100.0);
    let resumed = dir.path().join("resumed");
    let o = iisph(&[
        "run",
        "--resume",
        out.join("last_good.iisph").to_str().unwrap(),
        "--backend",
        "rayon",
        "--out",
        resumed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(resumed.join("summary.json")).unwrap()).unwrap();
    // Frames since t = 0: the 20 before the loss and the 20 resumed.
    assert_eq!(summary["frames"], 40);
    assert!(summary["resumed_at_step"].as_u64().is_some());
}

/// `iisph bench` writes its CSV files and charts for a tiny sweep, with one row per
/// (scene, size, backend), and refuses bad sizes and `auto` with one line and exit 2.
#[test]
fn bench_writes_tables_and_charts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = iisph(&[
        "bench",
        "--scenes",
        "breaking_dam,simple",
        "--sizes",
        "300,900",
        "--backends",
        "seq,rayon",
        "--frames",
        "2",
        "--warmup-time",
        "0.02",
        "--no-render",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let frames = std::fs::read_to_string(out.join("frames.csv")).unwrap();
    let rows: Vec<Vec<&str>> = frames.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8, "{frames}");
    for r in &rows {
        let (fluid, physics_ms): (f64, f64) = (r[2].parse().unwrap(), r[4].parse().unwrap());
        assert!(fluid >= 150.0 && physics_ms > 0.0, "{r:?}");
        assert_eq!(r[5], "", "no render column with --no-render: {r:?}");
    }
    // seq and rayon are bitwise equal: the same iterations and density error per size.
    for pair in rows.chunks(2) {
        assert_eq!((pair[0][1], pair[1][1]), ("seq", "rayon"));
        assert_eq!((pair[0][7], pair[0][8]), (pair[1][7], pair[1][8]), "{pair:?}");
    }
    let passes = std::fs::read_to_string(out.join("passes.csv")).unwrap();
    for pass in ["predict_advection", "pressure_solve", "neighbour_sort", "neighbour_lists", "compute_density"] {
        assert!(passes.contains(pass), "{passes}");
    }
    let costs = std::fs::read_to_string(out.join("incompressibility.csv")).unwrap();
    assert_eq!(costs.lines().filter(|l| l.contains(",wcsph,")).count(), 4, "{costs}");
    for png in ["frame_ms_breaking_dam.png", "frame_ms_simple.png", "passes_seq.png", "memory.png", "incompressibility.png"] {
        assert!(std::fs::metadata(out.join(png)).unwrap().len() > 1000, "{png}");
    }
    for (args, needle) in [
        (vec!["bench", "--sizes", "5"], "not a particle count"),
        (vec!["bench", "--backends", "auto", "--sizes", "300"], "not auto"),
        (vec!["bench", "--scenes", "nope", "--sizes", "300"], "nope"),
    ] {
        let o = iisph(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(error_line(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}

/// A scene's probes go to probes.csv: `time` and one column per probe by name, a row for
/// the initial state and one per frame, an empty cell where a probe's interval has not
/// passed; on the GPU (lavapipe, where there is one) the same columns, as it samples the
/// same fields. A resumed run keeps the rows up to its checkpoint.
#[test]
fn probes_go_to_probes_csv() {
    let dir = tempfile::tempdir().unwrap();
    let probes = r#"probe=[{name = "level", kind = "level", position = [0.5, 0.0]},
        {name = "floor", kind = "pressure", position = [0.5, 0.0], size = 0.2, interval = 0.0095},
        {name = "front", kind = "front"}]"#;
    for backend in ["rayon", "gpu"] {
        let out = dir.path().join(backend);
        let o = iisph(&["run", "hydrostatic_2d", "--frames", "10", "--backend", backend, "--set", probes, "--out", out.to_str().unwrap()]);
        if backend == "gpu" && o.status.code() == Some(4) {
            eprintln!("no GPU adapter: {}", stderr(&o));
            continue;
        }
        assert!(o.status.success(), "{}", stderr(&o));
        let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
        let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
        assert_eq!(rows[0], ["time", "level", "floor", "front"]);
        assert_eq!(rows.len(), 1 + 11, "{csv}");
        // 3 ms frames, 9.5 ms interval: the floor due at 0, 12 and 24 ms, and empty at 0
        // (no pressure has been solved before the first step; it read 0 Pa there).
        let floor_rows: Vec<&str> = rows[1..].iter().filter(|r| !r[2].is_empty()).map(|r| r[0]).collect();
        assert_eq!(floor_rows, ["0.012000000", "0.024000000"], "{csv}");
        let level: f64 = rows[1][1].parse().unwrap();
        assert!((level - 1.0).abs() < 1e-3, "the tank is 1 m deep at the start: {csv}");
        let finite = |c: &&str| c.is_empty() || c.parse::<f64>().is_ok_and(f64::is_finite);
        assert!(rows[1..].iter().all(|r| r.len() == 4 && r.iter().all(&finite)), "{csv}");
    }
    // Resumed from frame 5 of 10 (to 12 frames): rows 0 to 5 kept, 6 to 12 written again.
    let out = dir.path().join("resumed");
    let base = ["run", "hydrostatic_2d", "--set", probes, "--out", out.to_str().unwrap()];
    let o = iisph(&[&base[..], &["--frames", "5", "--checkpoint-every", "5"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let ck = out.join("checkpoint.iisph");
    // The checkpoint holds the scene with its probes.
    let o = iisph(&["run", "--out", out.to_str().unwrap(), "--frames", "12", "--resume", ck.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let times: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(times.len(), 13, "{csv}");
    assert!(times.windows(2).all(|w| w[0].parse::<f64>().unwrap() < w[1].parse::<f64>().unwrap()), "{csv}");
}

/// --mesh-every writes frame_NNNNN.obj (the initial state and every K frames) with a
/// closed surface, and its time in stats.csv's mesh_ms, in the row of its frame (the
/// meshes run on a thread beside the steps, the rows are held until their mesh is done:
/// every frame's row, in order, the times where meshes were made); a 2D scene, a bad
/// setting and a setting without --mesh-every are refused with one line and exit code 2.
#[test]
fn mesh_every_writes_obj_meshes_and_their_time() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mesh");
    let o = iisph(&[
        "run",
        "hydrostatic",
        "--frames",
        "5",
        "--mesh-every",
        "2",
        "--set",
        "simulation.spacing=0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["frame_00000.obj", "frame_00002.obj", "frame_00004.obj"] {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        let faces = text.lines().filter(|l| l.starts_with("f ")).count();
        assert!(faces > 100 && text.lines().any(|l| l.starts_with("v ")), "{f}: {faces} faces");
    }
    assert!(!out.join("frame_00001.obj").exists() && !out.join("frame_00005.obj").exists());
    let csv = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let k = header.iter().position(|c| *c == "mesh_ms").expect("a mesh_ms column");
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let frames: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(frames, ["1", "2", "3", "4", "5"], "{csv}");
    for (row, meshed) in rows.iter().zip([false, true, false, true, false]) {
        assert_eq!(row[k].parse::<f64>().is_ok_and(|ms| ms > 0.0), meshed, "frame {}: mesh_ms `{}`", row[0], row[k]);
        assert!(meshed || row[k].is_empty(), "frame {}: mesh_ms `{}`", row[0], row[k]);
    }
    for (args, want) in [
        (vec!["run", "hydrostatic_2d", "--mesh-every", "1"], "is 2D"),
        (vec!["run", "hydrostatic", "--mesh-every", "1", "--mesh-iso", "1.5"], "iso value"),
        (vec!["run", "hydrostatic", "--mesh-cube", "0.01"], "need --mesh-every"),
        (vec!["run", "hydrostatic", "--mesh-smoothing", "3"], "need --mesh-every"),
        (vec!["run", "hydrostatic", "--mesh-every", "1", "--mesh-smoothing", "5000"], "more than 1000"),
    ] {
        let o = iisph(&[&args[..], &["--frames", "1", "--out", dir.path().join("bad").to_str().unwrap()]].concat());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(error_line(&o).contains(want), "{args:?}: {}", error_line(&o));
    }
}

/// `--print-scene` prints the scene a run would run (overrides, --frames and --until
/// applied), as TOML that loads back to that same scene, 2D and 3D; a refused override is
/// one line and exit 2, and nothing runs.
#[test]
fn print_scene_round_trips_and_runs_nothing() {
    for (name, sets) in [
        ("hydrostatic_2d", ["solver.eta=0.002", "simulation.time_step=0.004"]),
        ("breaking_dam", ["solver.eta=0.003", "simulation.scale=0.55"]),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let o =
            iisph(&["run", name, "--set", sets[0], "--set", sets[1], "--until", "0.25", "--print-scene", "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(!out.exists(), "--print-scene ran the scene");
        let text = String::from_utf8(o.stdout).unwrap();
        let printed = iisph_core::Scene::from_toml("printed", &text, &[]).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        let overrides: Vec<(String, String)> =
            sets.iter().chain(&["simulation.end_time=0.25"]).map(|s| iisph_core::scene::parse_override(s).unwrap()).collect();
        assert_eq!(printed, iisph_core::Scene::load(name, &overrides).unwrap(), "{name}");
    }
    let o = iisph(&["run", "hydrostatic_2d", "--set", "solver.eta=-1", "--print-scene"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(error_line(&o).contains("solver.eta"), "{}", stderr(&o));
}

/// A force probe's sample is the mean over the steps since its last one (`average`, on by
/// default for force probes). A fixed disc under water on adaptive steps as long as the
/// frame: the step controller splits some frames in two and the frame-end step alone reads
/// the disc's buoyancy 19 % low (0.81, measured; `average = false`), while the mean over
/// each frame's steps, sampled every frame over 1-2 s, is rho0 g pi r^2 within 3 %.
/// `average` on a level gauge is refused with one line.
#[test]
fn force_probes_average_over_their_steps() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("disc.toml");
    let probe = |name: &str, extra: &str| format!("[[probe]]\nname = \"{name}\"\nkind = \"force\"\ntarget = \"obstacle.0\"\n{extra}\n");
    let text = format!(
        "[simulation]\ndimensions = 2\nspacing = 0.01\ntime_step = 0.004\nadaptive_time_step = true\nend_time = 2.0\nartificial_viscosity = 0.001\n\
         [domain]\nmin = [0.0, 0.0]\nmax = [0.6, 0.8]\n[[fluid]]\nmin = [0.0, 0.0]\nmax = [0.6, 0.5]\n\
         [[obstacle]]\nshape = \"sphere\"\nmin = [0.2, 0.1]\nmax = [0.4, 0.3]\n{}{}",
        probe("mean", ""),
        probe("end", "average = false")
    );
    std::fs::write(&scene, text).unwrap();
    let out = dir.path().join("run");
    let o = iisph(&["run", scene.to_str().unwrap(), "--backend", "rayon", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (mean_p, mean_f, end_p, end_f) = (col("mean_pressure_y"), col("mean_friction_y"), col("end_pressure_y"), col("end_friction_y"));
    let (mut mean, mut end, mut n) = (0.0, 0.0, 0.0);
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        if v[0] > 1.0 {
            mean += v[mean_p] + v[mean_f];
            end += v[end_p] + v[end_f];
            n += 1.0;
        }
    }
    let buoyancy = 1000.0 * 9.81 * std::f64::consts::PI * 0.1f64.powi(2);
    let (mean, end) = (mean / n / buoyancy, end / n / buoyancy);
    println!("{n} samples: the mean over each frame's steps {mean:.4} of the buoyancy, the frame-end step alone {end:.4}");
    assert!((mean - 1.0).abs() < 0.03, "averaged force probe reads {mean:.4} of the buoyancy");
    let bad = dir.path().join("bad.toml");
    let level = "[[probe]]\nname = \"l\"\nkind = \"level\"\nposition = [0.3, 0.0]\naverage = true\n";
    std::fs::write(&bad, std::fs::read_to_string(&scene).unwrap() + level).unwrap();
    let o = iisph(&["run", bad.to_str().unwrap(), "--out", dir.path().join("bad").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(error_line(&o).contains("average does not apply to this kind of probe"), "{}", stderr(&o));
}

/// `--color vorticity` and `--color density-error` colour the spheres by fields computed
/// on the CPU (on the GPU backend too, which copies its fields down), and the PNG gets a
/// colour bar at its right edge: the ramp's red end above its blue end in one column,
/// where `--no-color-bar` leaves the background. A tank at rest at frame 0 has no
/// vorticity, so no red comes from the water. An unknown field is refused with one line.
#[test]
fn field_colours_come_with_a_colour_bar() {
    let dir = tempfile::tempdir().unwrap();
    let red = [230u8, 38, 25];
    let blue = [25u8, 64, 217];
    let near = |p: &image::Rgba<u8>, c: [u8; 3]| (0..3).all(|k| (p[k] as i32 - c[k] as i32).abs() <= 12);
    let bar_columns = |img: &image::RgbaImage| {
        (img.width() * 3 / 4..img.width())
            .filter(|&x| {
                let col: Vec<_> = (0..img.height()).map(|y| img.get_pixel(x, y)).collect();
                let top = col.iter().position(|p| near(p, red));
                let bottom = col.iter().rposition(|p| near(p, blue));
                matches!((top, bottom), (Some(t), Some(b)) if b > t + img.height() as usize / 4)
            })
            .count()
    };
    for (color, backend, bar) in [("vorticity", "rayon", true), ("density-error", "gpu", true), ("vorticity", "rayon", false)] {
        let out = dir.path().join(format!("{color}_{backend}_{bar}"));
        let mut args = vec!["run", "hydrostatic_2d", "--backend", backend, "--frames", "1", "--png-every", "1", "--color", color];
        args.extend(["--image-size", "320x180", "--out", out.to_str().unwrap()]);
        if !bar {
            args.push("--no-color-bar");
        }
        let o = iisph(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let img = image::open(out.join("frame_00000.png")).unwrap().to_rgba8();
        let columns = bar_columns(&img);
        println!("{color} on {backend}, bar {bar}: {columns} columns of the ramp");
        assert_eq!(columns > 3, bar, "{color} on {backend}: {columns} columns hold the ramp (colour bar asked: {bar})");
    }
    let o = iisph(&[
        "run",
        "hydrostatic_2d",
        "--frames",
        "1",
        "--png-every",
        "1",
        "--color",
        "curl",
        "--out",
        dir.path().join("bad").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("density-error or vorticity"), "{}", stderr(&o));
}

/// A force probe whose region holds none of its target's boundary particles would read 0:
/// `iisph run` refuses it with one line naming the probe.
#[test]
fn an_empty_force_region_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let probe = r#"probe=[{name = "air", kind = "force", target = "floor", min = [0.2, 0.5], max = [0.3, 0.6]}]"#;
    let o = iisph(&["run", "hydrostatic_2d", "--frames", "1", "--set", probe, "--out", dir.path().join("o").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(error_line(&o).contains("probe `air` (force): its min and max hold none"), "{}", stderr(&o));
}
