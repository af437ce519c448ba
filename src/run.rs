//! `iisph run`.

use crate::output::{FrameStats, ProbesCsv, StatsCsv, Summary};
use crate::CliError;
use clap::Args;
use iisph_core::checkpoint::Checkpoint;
use iisph_core::mesh::MeshSettings;
use iisph_core::probes::{Average, Probes, Schedule, State};
use iisph_core::scene::{parse_override, DEFAULT_SCENE};
use iisph_core::{Error, Scene};
use iisph_gpu::{ColorBy, RenderSettings, Style};
use iisph_solver::{Backend, FrameRenderer, Solver};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug, Default)]
pub struct RunArgs {
    /// A scene file, or the name of a bundled scene (simple, breaking_dam, two_blocks,
    /// gallery, hydrostatic, dam_break_mm; 2D: dam_break_mm_2d, hydrostatic_2d,
    /// dam_break_pressure_2d, wave_flume_2d)
    /// [default: breaking_dam].
    pub scene: Option<String>,
    /// auto (a hardware GPU if there is one, else rayon, saying so), seq (one thread),
    /// rayon (all cores, bitwise equal to seq) or gpu (wgpu; exit code 4 without an
    /// adapter; a software one such as lavapipe counts).
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<Backend>())]
    pub backend: Backend,
    /// Frames to simulate (overrides simulation.frames, and a scene's simulation.end_time).
    #[arg(long, conflicts_with = "until", value_parser = whole_frames, allow_negative_numbers = true)]
    pub frames: Option<u32>,
    /// Simulated seconds to run (sets simulation.end_time): the last frame ends at exactly
    /// this time, with fixed and adaptive time steps.
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds, allow_negative_numbers = true)]
    pub until: Option<f64>,
    /// Override a scene value, e.g. --set simulation.time_step=0.002 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Output folder [default: out/<scene name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write frame_NNNNN.ply every K frames, and frame_00000.ply for the initial state
    /// (none without the flag).
    #[arg(long, value_name = "K", value_parser = every)]
    pub ply_every: Option<u32>,
    /// Write frame_NNNNN.vtu (VTK XML, ParaView) every K frames and for the initial state,
    /// listed with their times in series.pvd so the run opens as one animation.
    #[arg(long, value_name = "K", value_parser = every)]
    pub vtk_every: Option<u32>,
    /// Render frame_NNNNN.png every K frames and the initial state, billboards from the
    /// solver's buffers (CPU backends upload theirs; a software GPU such as lavapipe will
    /// do).
    #[arg(long, value_name = "K", value_parser = every)]
    pub png_every: Option<u32>,
    /// How the PNG frames draw the fluid: spheres (billboards coloured by --color) or
    /// water (a smoothed, shaded free surface; --color does not apply).
    #[arg(long, default_value = "spheres", value_parser = |s: &str| s.parse::<Style>())]
    pub style: Style,
    /// Colour of the rendered fluid, blue to red: speed (0 to sqrt(2 g H), H the domain
    /// height), pressure (0 to rho0 g H), density-error (0 to 1 % compression) or
    /// vorticity (|curl v|, 0 to 10 sqrt(2 g / H)); the last two are computed on the CPU.
    /// A colour bar with the range is drawn at the right of the spheres style's PNGs.
    #[arg(long, default_value = "speed", value_parser = |s: &str| s.parse::<ColorBy>())]
    pub color: ColorBy,
    /// Leave the colour bar out of the spheres style's PNGs.
    #[arg(long)]
    pub no_color_bar: bool,
    /// Draw the boundary particles too (hidden by default).
    #[arg(long)]
    pub show_boundary: bool,
    /// Leave the container out of the PNG frames (drawn by default: the floor and
    /// obstacles solid, the walls of a 3D scene translucent).
    #[arg(long)]
    pub hide_container: bool,
    /// Rendered image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "960x540", value_parser = parse_size)]
    pub image_size: (u32, u32),
    /// Write frame_NNNNN.obj, the fluid's surface mesh (splashsurf_lib's marching cubes;
    /// Blender and ParaView open it), every K frames and for the initial state, each
    /// reconstructed on a thread beside the following steps; its time goes to stats.csv's
    /// mesh_ms. 3D scenes only.
    #[arg(long, value_name = "K", value_parser = every)]
    pub mesh_every: Option<u32>,
    /// Surface mesh: marching-cubes edge, m (default 0.75 particle radii = 0.375 spacings).
    #[arg(long, value_name = "METRES", allow_negative_numbers = true)]
    pub mesh_cube: Option<f32>,
    /// Surface mesh: the reconstruction kernel's support radius, m (default the solver's,
    /// 2 spacings).
    #[arg(long, value_name = "METRES", allow_negative_numbers = true)]
    pub mesh_support: Option<f32>,
    /// Surface mesh: the particle radius, m (default half a spacing).
    #[arg(long, value_name = "METRES", allow_negative_numbers = true)]
    pub mesh_radius: Option<f32>,
    /// Surface mesh: the iso value, a fraction of the rest density (default 0.6).
    #[arg(long, value_name = "FRACTION", allow_negative_numbers = true)]
    pub mesh_iso: Option<f32>,
    /// Surface mesh: iterations of the weighted Taubin smoothing of the vertices
    /// (default 25; 0 writes the raw marching-cubes surface without normals).
    #[arg(long, value_name = "N")]
    pub mesh_smoothing: Option<u32>,
    /// Surface mesh: iterations of the smoothing of the vertex normals (default 10).
    #[arg(long, value_name = "N")]
    pub mesh_normal_smoothing: Option<u32>,
    /// Write the whole state to DIR/checkpoint.iisph every K frames, atomically.
    #[arg(long, value_name = "K", value_parser = every)]
    pub checkpoint_every: Option<u32>,
    /// Continue the run saved in a checkpoint file (its scene and settings; --frames stays
    /// the total length of the run).
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
    /// Let a new run replace the results of an earlier run in the --out folder (its
    /// stats, summary, frames, meshes and checkpoints are removed first; other files are
    /// left). Without it such a folder is refused; the default folder (out/<scene>) is
    /// always reused this way.
    #[arg(long)]
    pub overwrite: bool,
    /// Rayon threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the scene as it would run (the file with every --set, --frames and --until
    /// applied, checked) as TOML on stdout, and run nothing. `iisph sweep` keys its runs
    /// by a hash of this text.
    #[arg(long, conflicts_with = "resume")]
    pub print_scene: bool,
}

/// A `--*-every K`: a whole number of frames, at least 1.
fn every(s: &str) -> Result<u32, String> {
    match s.parse::<u32>() {
        Ok(0) => Err("K must be at least 1 (leave the flag out to write none)".into()),
        Ok(k) => Ok(k),
        Err(_) => Err(format!("`{s}` is not a whole number of frames")),
    }
}

/// `--frames`: a whole number of frames, at least 1.
fn whole_frames(s: &str) -> Result<u32, String> {
    match s.parse::<u32>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("`{s}` is not a whole number of frames of at least 1")),
    }
}

/// `--until`: a positive, finite number of seconds.
fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        _ => Err(format!("`{s}` is not a positive number of seconds")),
    }
}

/// Frames of `sim`'s run already complete (possibly more than the run has), by simulated
/// time: frame f ends at `Scene::frame_end_time(f)`, with fixed and adaptive steps alike;
/// a checkpoint written inside a frame (a `last_good.iisph`) continues that frame.
fn frames_done(sim: &Solver) -> u64 {
    let scene = sim.scene();
    let total = scene.frame_count() as u64;
    if scene.simulation.end_time.is_some_and(|end| sim.time() >= end) {
        return total;
    }
    let now = sim.time() + frame_slack(scene, sim.time());
    let mut f = (sim.time() / scene.frame_interval()).floor() as u64;
    while f > 0 && scene.frame_end_time(f as u32) > now {
        f -= 1;
    }
    while f < total && scene.frame_end_time(f as u32 + 1) <= now {
        f += 1;
    }
    f
}

/// How far short of a frame's end the clock may stop and the frame still count as done: a
/// millionth of the time (the rounding of `frame * frame_interval`), at least a millionth
/// and at most a thousandth of a frame, and under a quarter of the smallest step (a frame's
/// last step leaves at least half of one: none is skipped). A run cut at `--until` ends its last frame at exactly that time,
/// which the same frame of a longer run (resumed from its checkpoint) ends a float
/// rounding later: without the slack the resumed run took that sliver as a step of 1e-8 s,
/// whose pressure, kept as the next step's warm start, blew that step up.
fn frame_slack(scene: &iisph_core::Scene, time: f64) -> f64 {
    let frame = scene.frame_interval();
    (1e-6 * time).clamp(1e-6 * frame, 1e-3 * frame).min(0.25 * scene.simulation.min_time_step as f64)
}

/// The time the next step of `frame` must not pass (`Solver::step_until`), or None once
/// the frame is complete (within [`frame_slack`]): every frame ends at exactly its
/// `Scene::frame_end_time`, with fixed and adaptive steps alike (a fixed step's frame is
/// `steps_per_frame` steps unless a step was retaken or the last frame is longer or
/// shorter; no step is shorter than half the wanted one,
/// `iisph_core::timestep::plan_step`).
fn frame_step(sim: &Solver, frame: u32) -> Option<f64> {
    let t_end = sim.scene().frame_end_time(frame);
    (sim.time() < t_end - frame_slack(sim.scene(), t_end)).then_some(t_end)
}

/// Fault injection for the tests: `IISPH_FAULT_NAN_VELOCITY=STEP:ID` sets the velocity of
/// particle ID to NaN before step STEP, on every backend. Read once per run.
fn nan_fault() -> Option<(u64, u32)> {
    let v = std::env::var("IISPH_FAULT_NAN_VELOCITY").ok()?;
    let (step, id) = v.split_once(':')?;
    Some((step.parse().ok()?, id.parse().ok()?))
}

pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}` is not WIDTHxHEIGHT with both from 1 to 16384 (e.g. 960x540)");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// How often (frames) a GPU run copies its state to the host, to be written as the last
/// good state if the run fails (a readback of 40 bytes per particle).
const GPU_SNAPSHOT_EVERY: u32 = 10;

/// Fault injection for the tests: `IISPH_FAULT_DEVICE_LOSS_AT_STEP=N` destroys the GPU
/// device before step N of a GPU run (no effect on the CPU). Read once per run.
fn device_loss_step() -> Option<u64> {
    std::env::var("IISPH_FAULT_DEVICE_LOSS_AT_STEP").ok()?.parse().ok()
}

pub fn run(args: RunArgs) -> Result<(), CliError> {
    if let Some(t) = args.threads {
        if t == 0 {
            return Err(CliError::Input("--threads must be at least 1".into()));
        }
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().map_err(|e| CliError::Input(format!("--threads {t}: {e}")))?;
    }
    if args.print_scene {
        print!("{}", scene_of(&args)?.to_toml());
        return Ok(());
    }
    let (mut sim, note) = if let Some(file) = &args.resume { resume(&args, file)? } else { start(&args)? };
    if let Some(note) = note {
        eprintln!("iisph: --backend auto: {note}");
    }
    if sim.steps() == 0 {
        warn_geometry(sim.scene());
    }
    let mut outputs = Outputs::new(&args, &sim)?;
    let backend = sim.backend_name();
    let threads = if backend == "rayon" { rayon::current_num_threads() } else { 1 };
    eprintln!(
        "iisph: {} ({}, {}) with {} fluid + {} boundary particles, {} frames, backend {backend} ({}) -> {}",
        sim.scene().name,
        sim.scene().solver.method.name(),
        sim.scene().description,
        sim.fluid_count(),
        sim.boundary_count(),
        sim.scene().frame_count(),
        sim.adapter().unwrap_or_else(|| format!("{threads} threads")),
        outputs.dir.display()
    );
    if !sim.scene().emitters.is_empty() {
        let flow = sim.flow();
        let rates: Vec<String> = flow.emitters.iter().map(|e| format!("{:.4} kg/s", e.mass_rate(sim.scene()))).collect();
        eprintln!(
            "iisph: capacity {} fluid particles: {} at the start, {} from {} emitter(s) ({}{})",
            sim.fluid_count(),
            flow.initial,
            flow.capacity() - flow.initial,
            flow.emitters.len(),
            rates.join(", "),
            if sim.scene().is_planar() { " per metre of depth" } else { "" }
        );
    }
    let started = Instant::now();
    let mut summary = Summary::new(&sim, backend, threads);
    // The GPU's state is only known good after a step has been checked, and a lost device
    // cannot be read at all: keep a host copy every GPU_SNAPSHOT_EVERY frames.
    let mut snapshot = if matches!(sim, Solver::Gpu(_)) { Some(sim.checkpoint()?) } else { None };
    if sim.steps() == 0 {
        outputs.write_frame(&sim, 0)?;
    }
    sim.mark_bodies();
    if let Err(e) = run_frames(&mut sim, &mut outputs, &mut summary, &mut snapshot) {
        // The rows and the mesh still running are kept (a second failure of the mesh
        // would repeat what the first error says).
        let _ = outputs.flush_meshes();
        return Err(recover(&sim, snapshot, &outputs.dir, summary, started, e));
    }
    summary.finish(&sim, started.elapsed().as_secs_f64(), sim.state_hash()?, frames_done(&sim) as u32);
    summary.write(&outputs.dir.join("summary.json"))?;
    eprintln!(
        "iisph: {} frames ({:.4} s simulated) in {:.1} s, {:.2} ms/frame, {:.1} iterations/step, worst density error {:.3} % avg / {:.2} % max, {} outside the box at the end, {} lost{}, state {}",
        summary.frames,
        summary.sim_time_s,
        summary.wall_time_s,
        summary.mean_physics_ms,
        summary.iterations_per_step,
        100.0 * summary.worst_avg_density_error,
        100.0 * summary.worst_max_density_error,
        summary.escaped_particles,
        summary.lost_particles,
        if sim.scene().emitters.is_empty() && sim.scene().drains.is_empty() {
            String::new()
        } else {
            format!(", {} emitted, {} drained", summary.emitted_particles, summary.drained_particles)
        },
        summary.state_hash
    );
    Ok(())
}

/// A new run: the scene with the overrides, --frames and --until.
fn start(args: &RunArgs) -> Result<(Solver, Option<String>), CliError> {
    Ok(Solver::new(args.backend, scene_of(args)?)?)
}

/// The scene a new run runs: the file with the overrides, --frames and --until, checked.
fn scene_of(args: &RunArgs) -> Result<Scene, CliError> {
    let mut overrides = args.overrides.iter().map(|s| parse_override(s)).collect::<Result<Vec<_>, _>>()?;
    if let Some(t) = args.until {
        overrides.push(("simulation.end_time".into(), format!("{t:e}")));
    }
    let mut scene = Scene::load(args.scene.as_deref().unwrap_or(DEFAULT_SCENE), &overrides)?;
    // --frames wins over a scene's end_time (the run is that many frames).
    if let Some(frames) = args.frames {
        scene.simulation.frames = frames;
        scene.simulation.end_time = None;
        scene.validate()?;
    }
    Ok(scene)
}

/// Settings a resumed run may change with `--set`: none that builds the particles (their
/// number and places are the checkpoint's).
const RESUMABLE_KEYS: &[&str] = &[
    "simulation.time_step",
    "simulation.adaptive_time_step",
    "simulation.cfl",
    "simulation.min_time_step",
    "simulation.max_time_step",
    "simulation.speed_limit",
    "simulation.artificial_viscosity",
    "simulation.laminar_viscosity",
    "solver.",
];

/// A resumed run: the checkpoint's scene, with --frames or --until as the new length and
/// the --set overrides that do not change the particles (a smaller time step, say, as a
/// failure's advice has it). A new time step keeps the frames' times: `steps_per_frame`
/// is scaled with it, and must come out whole.
fn resume(args: &RunArgs, file: &Path) -> Result<(Solver, Option<String>), CliError> {
    if args.scene.is_some() {
        return Err(CliError::Input("--resume takes the scene from the checkpoint: drop the SCENE argument".into()));
    }
    let overrides = args.overrides.iter().map(|s| parse_override(s)).collect::<Result<Vec<_>, _>>()?;
    if let Some((k, _)) = overrides.iter().find(|(k, _)| !RESUMABLE_KEYS.iter().any(|r| k == r || (r.ends_with('.') && k.starts_with(r)))) {
        return Err(CliError::Input(format!(
            "--resume --set {k}: a resumed run keeps the checkpoint's particles; it may change only the time step and solver settings ({})",
            RESUMABLE_KEYS.join(", ").replace("solver.", "solver.*")
        )));
    }
    let mut ck = Checkpoint::read(file)?;
    if !overrides.is_empty() {
        let interval = ck.scene.frame_interval();
        let mut scene = Scene::from_toml(&ck.scene.name, &ck.scene.to_toml(), &overrides)?;
        let steps = interval / scene.simulation.time_step as f64;
        if (steps - steps.round()).abs() > 1e-6 * steps || steps.round() < 1.0 {
            return Err(CliError::Input(format!(
                "--resume: simulation.time_step = {} s does not divide the run's frame interval {interval} s into whole steps \
                 (the frames keep their times)",
                scene.simulation.time_step
            )));
        }
        scene.simulation.steps_per_frame = steps.round() as u32;
        // The run goes on with the new step from here (the checkpoint's wanted step was the old one's).
        if scene.simulation.time_step != ck.scene.simulation.time_step
            || scene.simulation.adaptive_time_step != ck.scene.simulation.adaptive_time_step
        {
            ck.dt = scene.simulation.time_step;
        }
        ck.scene = scene;
    }
    if let Some(frames) = args.frames {
        ck.scene.simulation.frames = frames;
        ck.scene.simulation.end_time = None;
    }
    if let Some(t) = args.until {
        ck.scene.simulation.end_time = Some(t);
    }
    ck.scene.validate()?;
    let resumed = Solver::from_checkpoint(args.backend, ck)?;
    let (done, total) = (frames_done(&resumed.0), resumed.0.scene().frame_count());
    if done > total as u64 {
        return Err(CliError::Input(format!(
            "the checkpoint is at frame {done} (t = {:.6} s), past the run's {total} frames: give a larger --frames or --until",
            resumed.0.time()
        )));
    }
    Ok(resumed)
}

/// Whether `name` is a file `iisph run` writes.
fn is_run_output(name: &str) -> bool {
    const FILES: &[&str] =
        &["stats.csv", "summary.json", "probes.csv", "bodies.csv", "series.pvd", "checkpoint.iisph", "last_good.iisph", "last_good.ply"];
    let frame = name.strip_prefix("frame_").and_then(|r| r.split_once('.')).is_some_and(|(digits, ext)| {
        digits.len() >= 5 && digits.bytes().all(|b| b.is_ascii_digit()) && ["ply", "vtu", "png", "obj"].contains(&ext)
    });
    frame || FILES.contains(&name)
}

/// An earlier run's files in `dir`: removed when `replace`, else refused (a shorter run
/// would leave the earlier one's later frames beside its own).
fn clear_earlier_run(dir: &Path, replace: bool) -> Result<(), CliError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    let earlier: Vec<PathBuf> =
        entries.filter_map(|e| e.ok()).filter(|e| e.file_name().to_str().is_some_and(is_run_output)).map(|e| e.path()).collect();
    if earlier.is_empty() {
        return Ok(());
    }
    if !replace {
        return Err(CliError::Input(format!(
            "{} holds another run's results ({} files, e.g. {}): give --overwrite to replace them, or another --out",
            dir.display(),
            earlier.len(),
            earlier[0].file_name().and_then(|n| n.to_str()).unwrap_or("?")
        )));
    }
    for path in &earlier {
        std::fs::remove_file(path).map_err(|e| Error::io(path, e))?;
    }
    Ok(())
}

/// One line for the parts of the scene built smaller or larger than given: each part as
/// built, then the one fix they share.
fn warn_geometry(scene: &Scene) {
    let warnings = scene.geometry_warnings();
    if !warnings.is_empty() {
        let fix = format!(": make its size a multiple of simulation.spacing = {} m", scene.simulation.spacing);
        let parts: Vec<&str> = warnings.iter().map(|w| w.strip_suffix(fix.as_str()).unwrap_or(w)).collect();
        eprintln!("iisph: warning: {}; sizes that are multiples of simulation.spacing are built as given", parts.join("; "));
    }
}

/// What a run writes: the folder, stats.csv, and the per-frame files (PLY, VTK with its
/// series.pvd, PNG) with their --*-every settings.
struct Outputs {
    dir: PathBuf,
    csv: StatsCsv,
    ply_every: Option<u32>,
    vtk_every: Option<u32>,
    png_every: Option<u32>,
    checkpoint_every: Option<u32>,
    vtk_series: Vec<(f64, String)>,
    /// The PNG frames' renderer, and whether they get a colour bar.
    renderer: Option<(FrameRenderer, bool)>,
    /// The scene's probes and probes.csv (None: the scene has none), with the running
    /// means of the averaged columns.
    probes: Option<(Probes, Schedule, ProbesCsv, Average)>,
    /// bodies.csv (None: the scene has no rigid bodies).
    bodies: Option<ProbesCsv>,
    /// --mesh-every and the reconstruction's settings.
    mesh: Option<(u32, MeshSettings)>,
    meshes: MeshJobs,
}

/// Surface meshes reconstructed on a thread of their own while the simulation steps on
/// (one at a time: a frame due for the next mesh first waits for the last), and the
/// stats.csv rows held back from the running mesh's frame on, until its mesh_ms is known.
#[derive(Default)]
struct MeshJobs {
    /// The frame of the running reconstruction, and the thread (its result: ms).
    running: Option<(u32, std::thread::JoinHandle<Result<f64, iisph_core::Error>>)>,
    held: Vec<FrameStats>,
}

impl MeshJobs {
    fn start(&mut self, frame: u32, x: Vec<glam::Vec3>, settings: MeshSettings, path: PathBuf) {
        let job = std::thread::spawn(move || {
            let started = Instant::now();
            iisph_core::mesh::reconstruct(&x, &settings)?.write_obj(&path)?;
            Ok(started.elapsed().as_secs_f64() * 1e3)
        });
        self.running = Some((frame, job));
    }

    /// Waits for the running reconstruction, if any; returns the rows it held (its
    /// frame's with its time) and whether it succeeded.
    fn wait(&mut self) -> (Vec<FrameStats>, Result<(), CliError>) {
        let mut rows = std::mem::take(&mut self.held);
        let Some((frame, job)) = self.running.take() else { return (rows, Ok(())) };
        let result = match job.join() {
            Ok(Ok(ms)) => {
                if let Some(row) = rows.iter_mut().find(|r| r.frame == frame) {
                    row.mesh_ms = Some(ms);
                }
                Ok(())
            }
            Ok(Err(e)) => Err(e.into()),
            Err(_) => Err(CliError::Input(format!("the surface mesh of frame {frame} failed (its thread panicked)"))),
        };
        (rows, result)
    }
}

/// Is `frame` one of every `every`?
fn due(every: Option<u32>, frame: u32) -> bool {
    every.is_some_and(|k| frame.is_multiple_of(k))
}

impl Outputs {
    /// The output folder and stats.csv (a resumed run appends to the stats of the run it
    /// continues), and the renderer when PNGs are asked for.
    fn new(args: &RunArgs, sim: &Solver) -> Result<Self, CliError> {
        let renderer = match args.png_every {
            Some(_) => {
                let (width, height) = args.image_size;
                let settings = RenderSettings {
                    width,
                    height,
                    style: args.style,
                    color_by: args.color,
                    range: None,
                    show_boundary: args.show_boundary,
                    show_container: !args.hide_container,
                    ..Default::default()
                };
                Some((FrameRenderer::new(sim, settings)?, args.style == Style::Spheres && !args.no_color_bar))
            }
            None => None,
        };
        // Everything is checked before the output folder is touched: a refused run leaves
        // an earlier run's results as they were.
        let mesh = match args.mesh_every {
            Some(k) => {
                let s = MeshSettings::for_scene(sim.scene())?.overridden(
                    [args.mesh_radius, args.mesh_support, args.mesh_cube],
                    args.mesh_iso,
                    [args.mesh_smoothing, args.mesh_normal_smoothing],
                )?;
                s.check_memory(sim.fluid_count())?;
                Some((k, s))
            }
            None if args.mesh_cube.or(args.mesh_support).or(args.mesh_radius).or(args.mesh_iso).is_some()
                || args.mesh_smoothing.or(args.mesh_normal_smoothing).is_some() =>
            {
                return Err(CliError::Input(
                    "--mesh-cube, --mesh-support, --mesh-radius, --mesh-iso, --mesh-smoothing and --mesh-normal-smoothing need --mesh-every".into(),
                ));
            }
            None => None,
        };
        let dir = args.out.clone().unwrap_or_else(|| Path::new("out").join(&sim.scene().name));
        if args.resume.is_none() {
            clear_earlier_run(&dir, args.out.is_none() || args.overwrite)?;
        }
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let csv_path = dir.join("stats.csv");
        let csv = if args.resume.is_some() && csv_path.exists() {
            StatsCsv::resume(&csv_path, frames_done(sim) as u32)?
        } else {
            StatsCsv::create(&csv_path)?
        };
        let probes = Probes::new(sim.scene());
        if let Some(name) = probes.empty_regions().first() {
            return Err(CliError::Input(format!("probe `{name}` (force): its min and max hold none of its target's boundary particles")));
        }
        let probes = if probes.is_empty() {
            None
        } else {
            let path = dir.join("probes.csv");
            let out = if args.resume.is_some() && path.exists() {
                ProbesCsv::resume(&path, sim.time())?
            } else {
                ProbesCsv::create(&path, probes.names())?
            };
            let schedule = Schedule::new(&probes);
            if matches!(sim, Solver::Gpu(_)) && probes.averaged().iter().any(|&a| a) {
                eprintln!(
                    "iisph: the force probes (and pressure probes with average = true) are means over every step: the GPU copies its fields down after each one (average = false samples the frame ends alone)"
                );
            }
            let average = Average::new(&probes);
            Some((probes, schedule, out, average))
        };
        let bodies = if sim.scene().has_bodies() {
            let path = dir.join("bodies.csv");
            Some(if args.resume.is_some() && path.exists() {
                ProbesCsv::resume(&path, sim.time())?
            } else {
                ProbesCsv::create(&path, &iisph_core::bodies::columns(sim.scene()))?
            })
        } else {
            None
        };
        Ok(Self {
            dir,
            csv,
            probes,
            bodies,
            mesh,
            meshes: MeshJobs::default(),
            ply_every: args.ply_every,
            vtk_every: args.vtk_every,
            png_every: args.png_every,
            checkpoint_every: args.checkpoint_every,
            vtk_series: Vec::new(),
            renderer,
        })
    }

    /// The files of `frame` (frame 0: the initial state), and the PNG's render time, ms,
    /// if one was rendered; a surface mesh is started on its thread ([`MeshJobs`]).
    fn write_frame(&mut self, sim: &Solver, frame: u32) -> Result<Option<f64>, CliError> {
        let mut render_ms = None;
        let mesh = self.mesh.filter(|(k, _)| due(Some(*k), frame));
        let probes_due = self.probes.as_mut().map(|(probes, schedule, _, _)| schedule.due(probes, sim.time()));
        let sample = probes_due.as_ref().is_some_and(|d| d.iter().any(|&d| d));
        // Read once for the mesh and the probes (a GPU run copies its fields down): the
        // particles in the simulation, not the emitters' unborn nor the drained or lost.
        let fields = if mesh.is_some() || sample { Some(sim.live_fields()?.0) } else { None };
        if let (Some((probes, _, csv, average)), Some(due), Some(f)) = (self.probes.as_mut(), probes_due, &fields) {
            if sample {
                let boundary_p = sim.boundary_pressures()?;
                let state = State {
                    time: sim.time(),
                    x: &f.x,
                    v: &f.v,
                    rho: &f.rho,
                    p: &f.p,
                    boundary_p: &boundary_p,
                    integrated: sim.integrated(),
                };
                let values = probes.sample_instant(&state);
                // Before the first step no pressure is solved: a pressure probe's cell is empty.
                let solved = sim.steps() > 0;
                // An averaged column due now is its mean since its last sample.
                let averaged = probes.averaged();
                let cells: Vec<Option<f64>> = values
                    .iter()
                    .zip(&due)
                    .zip(probes.reads_pressure())
                    .enumerate()
                    .map(|(c, ((v, &d), pressure))| match (d, averaged[c]) {
                        (false, _) => None,
                        (true, true) => average.take(c),
                        (true, false) => (solved || !pressure).then_some(*v),
                    })
                    .collect();
                csv.row(sim.time(), &cells)?;
            }
        }
        if let Some(csv) = self.bodies.as_mut() {
            let planar = sim.scene().is_planar();
            let values: Vec<Option<f64>> = sim.bodies().iter().flat_map(|b| b.values(planar)).map(Some).collect();
            csv.row(sim.time(), &values)?;
        }
        // The mesh thread takes the positions, read last.
        if let (Some((_, settings)), Some(iisph_core::io::Fields { x, .. })) = (mesh, fields) {
            self.flush_meshes()?;
            self.meshes.start(frame, x, settings, self.dir.join(format!("frame_{frame:05}.obj")));
        }
        if due(self.ply_every, frame) {
            sim.write_ply(&self.dir.join(format!("frame_{frame:05}.ply")))?;
        }
        if due(self.vtk_every, frame) {
            let name = format!("frame_{frame:05}.vtu");
            sim.write_vtu(&self.dir.join(&name))?;
            self.vtk_series.push((sim.time(), name));
            iisph_core::io::write_pvd(&self.dir.join("series.pvd"), &self.vtk_series)?;
        }
        if let Some((r, bar)) = self.renderer.as_mut().filter(|_| due(self.png_every, frame)) {
            let path = self.dir.join(format!("frame_{frame:05}.png"));
            render_ms = Some(r.render(sim)?);
            let mut image = r.image(sim)?;
            if *bar {
                let settings = r.renderer().settings();
                crate::chart::colour_bar(&mut image, settings.color_by.label(), r.renderer().color_range(sim.scene()))?;
            }
            iisph_solver::save_png(&image, &path)?;
        }
        Ok(render_ms)
    }

    /// After every step: the averaged probe columns read the new state into their means
    /// ([`Average`]), weighted by the step's `dt`. Nothing where no column averages.
    fn add_step(&mut self, sim: &Solver, dt: f64) -> Result<(), CliError> {
        let Some((probes, _, _, average)) = self.probes.as_mut().filter(|(p, ..)| p.averaged().iter().any(|&a| a)) else {
            return Ok(());
        };
        let f = sim.live_fields()?.0;
        let boundary_p = sim.boundary_pressures()?;
        let state =
            State { time: sim.time(), x: &f.x, v: &f.v, rho: &f.rho, p: &f.p, boundary_p: &boundary_p, integrated: sim.integrated() };
        let values = probes.sample_averaged(&state);
        average.add(&values, dt);
        Ok(())
    }

    /// The stats.csv row of a frame: written now, or held while a mesh is running (after
    /// the rows that a finished one held).
    fn row(&mut self, fs: FrameStats) -> Result<(), CliError> {
        if self.meshes.running.as_ref().is_some_and(|(_, job)| job.is_finished()) {
            self.flush_meshes()?;
        }
        if self.meshes.running.is_some() {
            self.meshes.held.push(fs);
            return Ok(());
        }
        Ok(self.csv.row(&fs)?)
    }

    /// Waits for the running mesh and writes the rows it held (also when it failed).
    fn flush_meshes(&mut self) -> Result<(), CliError> {
        let (rows, result) = self.meshes.wait();
        for row in rows {
            self.csv.row(&row)?;
        }
        result
    }
}

/// The faults the tests inject (`IISPH_FAULT_*`), read once per run.
struct Faults {
    lose_device_at: Option<u64>,
    nan_at: Option<(u64, u32)>,
}

impl Faults {
    fn from_env() -> Self {
        Self { lose_device_at: device_loss_step(), nan_at: nan_fault() }
    }

    /// Injects what is due before the next step.
    fn before_step(&self, sim: &mut Solver) -> Result<(), CliError> {
        if let (Solver::Gpu(g), Some(at)) = (&*sim, self.lose_device_at) {
            if at == g.steps() + 1 {
                g.context().inject_device_loss();
            }
        }
        if let Some((_, id)) = self.nan_at.filter(|&(at, _)| at == sim.steps() + 1) {
            sim.inject_nan_velocity(id)?;
        }
        Ok(())
    }
}

/// The run's frames from the first not yet done: steps, statistics, the frame's files,
/// checkpoints and the GPU's host snapshots, and the progress bar.
fn run_frames(sim: &mut Solver, outputs: &mut Outputs, summary: &mut Summary, snapshot: &mut Option<Checkpoint>) -> Result<(), CliError> {
    let frames = sim.scene().frame_count();
    let first_frame = frames_done(sim) as u32 + 1;
    let bar = ProgressBar::new(frames as u64);
    bar.set_position(first_frame as u64 - 1);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} frames  {per_sec}  eta {eta}  {msg}").expect("a valid template"));
    let faults = Faults::from_env();
    let mut frames_loop = || -> Result<(), CliError> {
        for frame in first_frame..=frames {
            let mut fs = FrameStats { frame, ..Default::default() };
            while let Some(t_end) = frame_step(sim, frame) {
                faults.before_step(sim)?;
                let t0 = sim.time();
                let s = sim.step_until(t_end)?;
                outputs.add_step(sim, sim.time() - t0)?;
                if s.lost > summary.lost_particles {
                    bar.println(format!(
                        "iisph: step {}: {} fluid particle(s) fell past the floor outside the walls and were removed ({} in all)",
                        s.step,
                        s.lost - summary.lost_particles,
                        s.lost
                    ));
                }
                summary.add_step(&s, &sim.pass_ms());
                fs.add(&s);
            }
            fs.sim_time_s = sim.time();
            fs.fluid_particles = sim.born_count() - (fs.lost + fs.drained) as usize;
            let checkpoint_now = due(outputs.checkpoint_every, frame);
            if checkpoint_now || (snapshot.is_some() && frame % GPU_SNAPSHOT_EVERY == 0) {
                let ck = sim.checkpoint()?;
                if checkpoint_now {
                    ck.write(&outputs.dir.join("checkpoint.iisph"))?;
                }
                if let Some(s) = snapshot.as_mut() {
                    *s = ck;
                }
            }
            fs.render_ms = outputs.write_frame(sim, frame)?;
            // bodies.csv's forces are each frame's mean.
            sim.mark_bodies();
            summary.add_frame(&fs);
            bar.set_message(format!(
                "t = {:.3} s, density error {:.3} % (max {:.1} %), {:.1} it/step",
                fs.sim_time_s,
                100.0 * fs.avg_density_error,
                100.0 * fs.max_density_error,
                fs.iterations_per_step()
            ));
            outputs.row(fs)?;
            bar.inc(1);
        }
        outputs.flush_meshes()
    };
    let result = frames_loop();
    bar.finish_and_clear();
    result
}

/// After a failure: the last good state to last_good.iisph and last_good.ply (the CPU
/// solver's own, or the GPU's last host snapshot), and a summary that says what failed.
/// Returns the failure (or the first error of writing those files).
fn recover(sim: &Solver, snapshot: Option<Checkpoint>, dir: &Path, mut summary: Summary, started: Instant, e: CliError) -> CliError {
    let write = || -> Result<(), CliError> {
        summary.status = "failed".into();
        summary.failure = Some(e.to_string());
        let last = dir.join("last_good.ply");
        let failed_at = sim.steps() + 1;
        // A failed step leaves the last accepted state in place on every backend (the GPU
        // restores its copy in device memory); a GPU that cannot be read any more falls
        // back to its last host copy.
        let (good, from) = match (sim.checkpoint(), snapshot) {
            (Ok(ck), _) => (ck, "the last accepted step"),
            (Err(_), Some(ck)) => (ck, "the last host copy of the GPU state"),
            (Err(e), None) => return Err(e.into()),
        };
        let step = good.step;
        good.write(&dir.join("last_good.iisph"))?;
        // The PLY comes from the checkpoint on the CPU, so it is written even when the
        // GPU cannot be read any more.
        let good = Solver::Cpu(Box::new(iisph_core::Simulation::from_checkpoint(good, iisph_core::Exec::Rayon)?));
        good.write_ply(&last)?;
        summary.finish(sim, started.elapsed().as_secs_f64(), good.state_hash()?, frames_done(sim) as u32);
        eprintln!(
            "iisph: failed in step {failed_at}; last good state (step {step}, {from}) written to {} and last_good.iisph (resume it with --resume)",
            last.display()
        );
        summary.write(&dir.join("summary.json"))?;
        Ok(())
    };
    match write() {
        Ok(()) => e,
        Err(write_error) => {
            eprintln!("iisph: {e}");
            write_error
        }
    }
}
