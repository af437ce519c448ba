//! `iisph bench`: the thesis's performance tables redone (ms per frame by particle count
//! for every scene and backend, the per-pass breakdown, memory per particle, and the cost
//! of incompressibility: IISPH against WCSPH per simulated second), as CSV and PNG charts.
//!
//! Each (scene, size) is warmed up once on rayon to `--warmup-time` (the collapse under
//! way) and every backend then starts from that same state with zero pressures, so the
//! backends time the same work. A frame is one time step and one render of the result
//! (`--image-size`, the viewer's billboards; CPU backends upload to whatever adapter there
//! is). A run that fails is written to the CSV with its error and the bench goes on.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use iisph_core::{Exec, Scene, Simulation};
use iisph_gpu::RenderSettings;
use iisph_solver::{Backend, FrameRenderer, Solver};

use crate::chart::{self, Chart, Series};
use crate::output::write_file;
use crate::CliError;

/// The thesis's Table 8.3 runs from about 4 000 to 175 000 fluid particles.
const DEFAULT_SIZES: &str = "4000,16000,64000,200000";
/// IISPH's and WCSPH's largest steps that passed the stability study (VALIDATION.md,
/// breaking_dam at scale 0.55): IISPH holds eta to 5 ms, WCSPH (c = 10 sqrt(2 g H)) is
/// stable to 2 ms. Speeds grow as sqrt(H), so both are scaled by sqrt(0.55 / scale).
const STABLE_DT: [(&str, f32); 2] = [("iisph", 0.005), ("wcsph", 0.002)];
const STABILITY_SCALE: f32 = 0.55;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Scenes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "breaking_dam,simple,two_blocks,gallery")]
    pub scenes: Vec<String>,
    /// Backends, comma-separated (seq, rayon, gpu).
    #[arg(long, value_delimiter = ',', default_value = "seq,rayon,gpu", value_parser = |s: &str| s.parse::<Backend>())]
    pub backends: Vec<Backend>,
    /// Target fluid particle counts, comma-separated (the scale is chosen to come close).
    #[arg(long, value_delimiter = ',', default_value = DEFAULT_SIZES, value_parser = parse_count)]
    pub sizes: Vec<u64>,
    /// Timed frames per run.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..))]
    pub frames: u32,
    /// Simulated seconds of the shared warm-up (rayon) before timing.
    #[arg(long, default_value_t = 0.1)]
    pub warmup_time: f64,
    /// Rendered image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = crate::run::parse_size)]
    pub image_size: (u32, u32),
    /// Time physics only (no render, no adapter needed for CPU backends).
    #[arg(long)]
    pub no_render: bool,
    /// Skip the IISPH-against-WCSPH runs.
    #[arg(long)]
    pub no_wcsph: bool,
    /// On the GPU, time the pressure loop's passes one by one (one submission per
    /// iteration: slower, for the per-pass chart and the roofline).
    #[arg(long)]
    pub profile_loop: bool,
    /// Output folder for CSV and PNG files.
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
}

fn parse_count(s: &str) -> Result<u64, String> {
    let bad = || format!("`{s}` is not a particle count from 100 to 100000000 (e.g. 4000 or 2e6)");
    let v: f64 = s.trim().parse().map_err(|_| bad())?;
    if !(100.0..=1e8).contains(&v) {
        return Err(bad());
    }
    Ok(v as u64)
}

/// One timed run.
struct Frames {
    scene: String,
    backend: &'static str,
    fluid: usize,
    boundary: usize,
    physics_ms: f64,
    render_ms: Option<f64>,
    iterations: f64,
    density_error: f32,
    memory_bytes: usize,
    passes: Vec<(&'static str, f64)>,
}

/// One IISPH or WCSPH cost run.
struct Cost {
    backend: &'static str,
    method: &'static str,
    fluid: usize,
    dt: f32,
    ms_per_step: f64,
    iterations: f64,
    density_error: f32,
}

fn overrides(pairs: &[(&str, String)]) -> Vec<(String, String)> {
    pairs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

/// The scale that gives about `target` fluid particles (fluid count grows as scale^3).
fn scale_for(scene: &str, target: u64) -> Result<f32, CliError> {
    let count = |scale: f32| -> Result<u64, CliError> {
        Ok(Scene::load(scene, &overrides(&[("simulation.scale", scale.to_string())]))?.fluid_estimate())
    };
    let mut scale = 1.0f32;
    for _ in 0..3 {
        let n = count(scale)?;
        if n == 0 {
            return Err(CliError::Input(format!("scene `{scene}` has no fluid")));
        }
        scale *= (target as f32 / n as f32).cbrt();
    }
    Ok((scale * 1000.0).round() / 1000.0)
}

/// The shared starting state of one (scene, scale).
fn warm_state(scene: &Scene, warmup_time: f64) -> Result<(Vec<Vec3>, Vec<Vec3>), CliError> {
    let mut sim = Simulation::new(scene.clone(), Exec::Rayon)?;
    while sim.time() < warmup_time - 1e-9 {
        sim.step()?;
    }
    Ok((sim.positions(), sim.velocities()))
}

fn start(backend: Backend, scene: Scene, x: &[Vec3], v: &[Vec3]) -> Result<Solver, CliError> {
    let (mut sim, _) = Solver::new(backend, scene)?;
    sim.set_state(x, v)?;
    Ok(sim)
}

fn time_frames(args: &BenchArgs, backend: Backend, scene: &Scene, x: &[Vec3], v: &[Vec3]) -> Result<Frames, CliError> {
    let mut sim = start(backend, scene.clone(), x, v)?;
    if let (true, Solver::Gpu(g)) = (args.profile_loop, &mut sim) {
        g.set_loop_chunk(iisph_gpu::LoopChunk::Profile);
    }
    let mut renderer = if args.no_render {
        None
    } else {
        let (width, height) = args.image_size;
        Some(FrameRenderer::new(&sim, RenderSettings { width, height, ..Default::default() })?)
    };
    let (mut physics, mut render, mut iterations) = (0.0, 0.0, 0u64);
    let mut passes: Vec<(&'static str, f64)> = Vec::new();
    for _ in 0..args.frames {
        let t = Instant::now();
        let stats = sim.step()?;
        physics += t.elapsed().as_secs_f64() * 1e3;
        iterations += stats.iterations as u64;
        for (name, ms) in sim.pass_ms() {
            match passes.iter_mut().find(|(n, _)| *n == name) {
                Some(p) => p.1 += ms,
                None => passes.push((name, ms)),
            }
        }
        if let Some(r) = renderer.as_mut() {
            render += r.render(&sim)?;
        }
    }
    let n = args.frames as f64;
    passes.iter_mut().for_each(|p| p.1 /= n);
    Ok(Frames {
        scene: scene.name.clone(),
        backend: sim.backend_name(),
        fluid: sim.fluid_count(),
        boundary: sim.boundary_count(),
        physics_ms: physics / n,
        render_ms: renderer.map(|_| render / n),
        iterations: iterations as f64 / n,
        density_error: sim.last_stats().avg_density_error,
        memory_bytes: sim.memory_bytes(),
        passes,
    })
}

#[allow(clippy::too_many_arguments)]
fn time_cost(
    args: &BenchArgs,
    backend: Backend,
    name: &str,
    scale: f32,
    method: &'static str,
    stable: f32,
    x: &[Vec3],
    v: &[Vec3],
) -> Result<Cost, CliError> {
    let dt = stable * (STABILITY_SCALE / scale).sqrt();
    let scene = Scene::load(
        name,
        &overrides(&[("simulation.scale", scale.to_string()), ("solver.method", method.into()), ("simulation.time_step", dt.to_string())]),
    )?;
    let mut sim = start(backend, scene, x, v)?;
    // WCSPH takes 2.5 times as many steps for the same simulated time.
    let steps = if method == "wcsph" { args.frames * 5 / 2 } else { args.frames };
    let (mut ms, mut iterations) = (0.0, 0u64);
    for _ in 0..steps {
        let t = Instant::now();
        iterations += sim.step()?.iterations as u64;
        ms += t.elapsed().as_secs_f64() * 1e3;
    }
    Ok(Cost {
        backend: sim.backend_name(),
        method,
        fluid: sim.fluid_count(),
        dt,
        ms_per_step: ms / steps as f64,
        iterations: iterations as f64 / steps as f64,
        density_error: sim.last_stats().avg_density_error,
    })
}

pub fn bench(args: BenchArgs) -> Result<(), CliError> {
    if args.backends.contains(&Backend::Auto) {
        return Err(CliError::Input("--backends takes seq, rayon and gpu, not auto (name each one to bench)".into()));
    }
    if !(args.warmup_time.is_finite() && args.warmup_time >= 0.0) {
        return Err(CliError::Input(format!("--warmup-time must be a finite number of seconds >= 0, got {}", args.warmup_time)));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::Core(iisph_core::Error::io(&args.out, e)))?;
    // Every scene name is checked before the first (long) run.
    for scene in &args.scenes {
        Scene::load(scene, &[])?;
    }
    let mut frames = Vec::new();
    let mut costs = Vec::new();
    let mut failures = String::new();
    let mut note_failure = |what: String, e: CliError| {
        eprintln!("  {what}: failed: {e}");
        let _ = writeln!(failures, "{what}: {e}");
    };
    for name in &args.scenes {
        for &target in &args.sizes {
            let scale = scale_for(name, target)?;
            let scene = Scene::load(name, &overrides(&[("simulation.scale", scale.to_string())]))?;
            let (x, v) = warm_state(&scene, args.warmup_time)?;
            eprintln!("{name} at scale {scale}: {} fluid particles", x.len());
            for &backend in &args.backends {
                match time_frames(&args, backend, &scene, &x, &v) {
                    Ok(f) => {
                        eprintln!(
                            "  {:<6} {:>9.2} ms physics {:>9} render, {:.1} iterations",
                            f.backend,
                            f.physics_ms,
                            f.render_ms.map_or("-".into(), |r| format!("{r:.2} ms")),
                            f.iterations
                        );
                        frames.push(f);
                    }
                    Err(e) => note_failure(format!("{name} {} particles {backend:?}", x.len()), e),
                }
                if name == "breaking_dam" && !args.no_wcsph {
                    for (method, stable) in STABLE_DT {
                        match time_cost(&args, backend, name, scale, method, stable, &x, &v) {
                            Ok(c) => costs.push(c),
                            Err(e) => note_failure(format!("{name} {} particles {backend:?} {method}", x.len()), e),
                        }
                    }
                }
            }
        }
    }
    write_outputs(&args.out, &frames, &costs)?;
    if !failures.is_empty() {
        write_file(&args.out.join("failures.txt"), &failures)?;
        eprintln!("some runs failed; see {}", args.out.join("failures.txt").display());
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

fn write_outputs(out: &Path, frames: &[Frames], costs: &[Cost]) -> Result<(), CliError> {
    let mut csv = String::from(
        "scene,backend,fluid_particles,boundary_particles,physics_ms,render_ms,frame_ms,iterations,avg_density_error,memory_bytes,bytes_per_fluid_particle\n",
    );
    let mut passes = String::from("scene,backend,fluid_particles,pass,ms\n");
    for f in frames {
        let render = f.render_ms.map_or(String::new(), |r| format!("{r:.3}"));
        let frame = f.physics_ms + f.render_ms.unwrap_or(0.0);
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.3},{render},{frame:.3},{:.2},{:.6},{},{:.1}",
            f.scene,
            f.backend,
            f.fluid,
            f.boundary,
            f.physics_ms,
            f.iterations,
            f.density_error,
            f.memory_bytes,
            f.memory_bytes as f64 / f.fluid as f64
        );
        for (name, ms) in &f.passes {
            let _ = writeln!(passes, "{},{},{},{name},{ms:.4}", f.scene, f.backend, f.fluid);
        }
    }
    write_file(&out.join("frames.csv"), &csv)?;
    write_file(&out.join("passes.csv"), &passes)?;
    let mut cost_csv =
        String::from("backend,method,fluid_particles,time_step,ms_per_step,iterations,avg_density_error,s_per_simulated_s\n");
    for c in costs {
        let _ = writeln!(
            cost_csv,
            "{},{},{},{},{:.3},{:.2},{:.6},{:.3}",
            c.backend,
            c.method,
            c.fluid,
            c.dt,
            c.ms_per_step,
            c.iterations,
            c.density_error,
            c.ms_per_step / 1e3 / c.dt as f64
        );
    }
    write_file(&out.join("incompressibility.csv"), &cost_csv)?;
    charts(out, frames, costs)
}

/// Distinct values in first-seen order.
fn distinct<T: PartialEq + Copy>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out = Vec::new();
    for i in items {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// The frame-time chart of every scene (physics, and physics + render where rendered)
/// and the per-pass charts of breaking_dam (or the first scene), one per backend.
fn frame_charts(out: &Path, frames: &[Frames], backends: &[&'static str]) -> Result<(), CliError> {
    for scene in distinct(frames.iter().map(|f| f.scene.as_str())) {
        let mut series = Vec::new();
        for &b in backends {
            let runs: Vec<&Frames> = frames.iter().filter(|f| f.scene == scene && f.backend == b).collect();
            series.push(Series::line(format!("{b} physics"), runs.iter().map(|f| (f.fluid as f64, f.physics_ms)).collect()));
            if runs.iter().any(|f| f.render_ms.is_some()) {
                let frame = runs.iter().map(|f| (f.fluid as f64, f.physics_ms + f.render_ms.unwrap_or(0.0))).collect();
                series.push(Series::points(format!("{b} physics + render"), frame));
            }
        }
        let title = format!("{scene}: ms per frame");
        let c = Chart {
            title: &title,
            x_label: "fluid particles",
            y_label: "ms per frame",
            log_x: true,
            log_y: true,
            hline: Some((1000.0 / 30.0, "30 FPS")),
        };
        chart::save(&out.join(format!("frame_ms_{scene}.png")), &c, &series)?;
    }
    // Per-pass breakdown: breaking_dam (or the first scene), one chart per backend.
    if let Some(scene) = frames.iter().map(|f| f.scene.as_str()).find(|&s| s == "breaking_dam").or(frames.first().map(|f| f.scene.as_str()))
    {
        for &b in backends {
            let runs: Vec<&Frames> = frames.iter().filter(|f| f.scene == scene && f.backend == b && !f.passes.is_empty()).collect();
            let names = distinct(runs.iter().flat_map(|f| f.passes.iter().map(|p| p.0)));
            if names.is_empty() {
                continue;
            }
            let series: Vec<Series> = names
                .iter()
                .map(|&n| {
                    let pts = runs.iter().filter_map(|f| f.passes.iter().find(|p| p.0 == n).map(|p| (f.fluid as f64, p.1))).collect();
                    Series::line(n, pts)
                })
                .collect();
            let title = format!("{scene} on {b}: ms per pass per step");
            let c = Chart { title: &title, x_label: "fluid particles", y_label: "ms", log_x: true, log_y: true, hline: None };
            chart::save(&out.join(format!("passes_{b}.png")), &c, &series)?;
        }
    }
    Ok(())
}

fn charts(out: &Path, frames: &[Frames], costs: &[Cost]) -> Result<(), CliError> {
    let backends = distinct(frames.iter().map(|f| f.backend));
    frame_charts(out, frames, &backends)?;
    let memory: Vec<Series> = backends
        .iter()
        .map(|&b| {
            let pts = frames.iter().filter(|f| f.backend == b).map(|f| (f.fluid as f64, f.memory_bytes as f64 / f.fluid as f64)).collect();
            Series::points(b, pts)
        })
        .collect();
    let c = Chart {
        title: "Memory per fluid particle (boundary and grid included)",
        x_label: "fluid particles",
        y_label: "bytes per fluid particle",
        log_x: true,
        log_y: false,
        hline: None,
    };
    chart::save(&out.join("memory.png"), &c, &memory)?;
    if !costs.is_empty() {
        let mut series = Vec::new();
        for b in distinct(costs.iter().map(|c| c.backend)) {
            for m in ["iisph", "wcsph"] {
                let pts: Vec<(f64, f64)> = costs
                    .iter()
                    .filter(|c| c.backend == b && c.method == m)
                    .map(|c| (c.fluid as f64, c.ms_per_step / 1e3 / c.dt as f64))
                    .collect();
                if !pts.is_empty() {
                    series.push(Series::line(format!("{b} {m}"), pts));
                }
            }
        }
        let c = Chart {
            title: "breaking_dam: cost of a simulated second at each method's stable step",
            x_label: "fluid particles",
            y_label: "wall s per simulated s",
            log_x: true,
            log_y: true,
            hline: Some((1.0, "real time")),
        };
        chart::save(&out.join("incompressibility.png"), &c, &series)?;
    }
    Ok(())
}
