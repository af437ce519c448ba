//! What `iisph run` writes: `stats.csv` (one row per frame, flushed as it goes, so an
//! interrupted run keeps every finished frame), `summary.json` and PLY files.

use iisph_core::{Error, StepStats};
use iisph_solver::Solver;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The per-frame statistics file.
pub struct StatsCsv {
    path: PathBuf,
    w: BufWriter<File>,
}

/// One frame: the sums and worst values over its steps.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameStats {
    pub frame: u32,
    pub sim_time_s: f64,
    pub fluid_particles: usize,
    /// Steps in the frame.
    pub steps: u32,
    /// Pressure iterations summed over the frame's steps (the CSV gives them per step).
    pub iterations: u32,
    pub solver_error: f32,
    pub avg_density_error: f32,
    pub max_density_error: f32,
    pub max_speed: f32,
    /// Particles outside the box at the frame's end, and removed so far.
    pub escaped: u32,
    pub lost: u32,
    /// Particles the drains removed so far.
    pub drained: u32,
    pub physics_ms: f64,
    /// The last step's time step, s.
    pub dt: f32,
    /// Render time of the frame's PNG (None: not rendered).
    pub render_ms: Option<f64>,
    /// Reconstruction and writing of the frame's surface mesh (None: no mesh).
    pub mesh_ms: Option<f64>,
    /// Step attempts rejected by the step checks and retaken with half the step
    /// (iisph_core::timestep), summed over the frame.
    pub rejected: u32,
}

impl FrameStats {
    /// Folds one step into the frame: iterations and time add up, errors take the worst.
    pub fn add(&mut self, s: &StepStats) {
        self.steps += 1;
        self.iterations += s.iterations;
        self.solver_error = self.solver_error.max(s.solver_error);
        self.avg_density_error = self.avg_density_error.max(s.avg_density_error);
        self.max_density_error = self.max_density_error.max(s.max_density_error);
        self.max_speed = self.max_speed.max(s.max_speed);
        self.escaped = s.escaped;
        self.lost = s.lost;
        self.drained = s.drained;
        self.physics_ms += s.physics_ms;
        self.dt = s.dt;
        self.rejected += s.rejected;
    }

    /// Mean pressure iterations per step.
    pub fn iterations_per_step(&self) -> f64 {
        self.iterations as f64 / self.steps.max(1) as f64
    }
}

/// The columns (README "Output" gives their units): `steps` per frame (accepted),
/// `iterations_per_step` the mean over the frame's steps, `escaped` outside the box at the
/// frame's end, `lost` removed so far, `rejected` the step attempts rejected and retaken,
/// `drained` removed by the drains so far; `fluid_particles` those in the simulation at
/// the frame's end (born, less the lost and drained).
const HEADER: &str = "frame,sim_time_s,fluid_particles,steps,iterations_per_step,solver_error,avg_density_error,\
max_density_error,max_speed,escaped,lost,physics_ms,render_ms,time_step,mesh_ms,rejected,drained";

/// A new CSV file at `path` with its header line.
fn create_csv(path: &Path, header: &str) -> Result<BufWriter<File>, Error> {
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = BufWriter::new(file);
    writeln!(w, "{header}").map_err(|e| Error::io(path, e))?;
    Ok(w)
}

/// The CSV file at `path` cut to its header and the rows whose first cell `keep`
/// accepts, open for appending (a resumed run's files).
fn resume_csv(path: &Path, keep: impl Fn(&str) -> bool) -> Result<BufWriter<File>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let kept: Vec<&str> =
        text.lines().enumerate().filter(|(k, l)| *k == 0 || keep(l.split(',').next().unwrap_or(""))).map(|(_, l)| l).collect();
    std::fs::write(path, kept.join("\n") + "\n").map_err(|e| Error::io(path, e))?;
    let file = std::fs::OpenOptions::new().append(true).open(path).map_err(|e| Error::io(path, e))?;
    Ok(BufWriter::new(file))
}

impl StatsCsv {
    pub fn create(path: &Path) -> Result<Self, Error> {
        Ok(Self { path: path.to_path_buf(), w: create_csv(path, HEADER)? })
    }

    /// Continues the stats file of a resumed run: keeps its rows up to `last_frame` (the
    /// checkpoint's; rows after it were simulated past the checkpoint and will be again)
    /// and appends from there.
    pub fn resume(path: &Path, last_frame: u32) -> Result<Self, Error> {
        let w = resume_csv(path, |f| f.parse::<u32>().is_ok_and(|f| f <= last_frame))?;
        Ok(Self { path: path.to_path_buf(), w })
    }

    /// Appends a row and flushes it.
    pub fn row(&mut self, f: &FrameStats) -> Result<(), Error> {
        writeln!(
            self.w,
            "{},{:.9},{},{},{:.3},{:.6e},{:.6e},{:.6e},{:.5},{},{},{:.3},{},{:.6e},{},{},{}",
            f.frame,
            f.sim_time_s,
            f.fluid_particles,
            f.steps,
            f.iterations_per_step(),
            f.solver_error,
            f.avg_density_error,
            f.max_density_error,
            f.max_speed,
            f.escaped,
            f.lost,
            f.physics_ms,
            f.render_ms.map(|ms| format!("{ms:.3}")).unwrap_or_default(),
            f.dt,
            f.mesh_ms.map(|ms| format!("{ms:.3}")).unwrap_or_default(),
            f.rejected,
            f.drained
        )
        .and_then(|_| self.w.flush())
        .map_err(|e| Error::io(&self.path, e))
    }
}

/// `probes.csv`: `time` (s) and one column per probe of the scene, named by the probe
/// (metres for level and front, Pa for pressure), one row per sampled frame end; a probe
/// whose `interval` has not passed leaves its cell empty.
pub struct ProbesCsv {
    path: PathBuf,
    w: BufWriter<File>,
}

impl ProbesCsv {
    pub fn create(path: &Path, names: &[String]) -> Result<Self, Error> {
        Ok(Self { path: path.to_path_buf(), w: create_csv(path, &format!("time,{}", names.join(",")))? })
    }

    /// Continues the probes of a resumed run: keeps the rows up to `time` (the
    /// checkpoint's) and appends from there.
    pub fn resume(path: &Path, time: f64) -> Result<Self, Error> {
        let w = resume_csv(path, |t| t.parse::<f64>().is_ok_and(|t| t <= time + 1e-12))?;
        Ok(Self { path: path.to_path_buf(), w })
    }

    /// Appends a row (None: not due) and flushes it.
    pub fn row(&mut self, time: f64, values: &[Option<f64>]) -> Result<(), Error> {
        let cells: Vec<String> = values.iter().map(|v| v.map(|x| format!("{x:.6}")).unwrap_or_default()).collect();
        writeln!(self.w, "{time:.9},{}", cells.join(",")).and_then(|_| self.w.flush()).map_err(|e| Error::io(&self.path, e))
    }
}

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// "ok" or "failed".
    pub status: String,
    /// The failure, when status is "failed".
    pub failure: Option<String>,
    pub backend: String,
    /// GPU adapter name; null on the CPU backends.
    pub adapter: Option<String>,
    pub threads: usize,
    pub scene: String,
    pub solver: String,
    pub eta: f32,
    pub time_step: f32,
    pub spacing: f32,
    pub fluid_particles: usize,
    pub boundary_particles: usize,
    /// Frames, steps and simulated time since the run's start at t = 0, a resumed run's
    /// checkpointed part included; the means, worsts and counts below are over the steps
    /// this invocation took (from `resumed_at_step` on).
    pub frames: u32,
    pub steps: u64,
    pub sim_time_s: f64,
    /// The step and time a resumed run continued from (null for a new run).
    pub resumed_at_step: Option<u64>,
    pub resumed_at_time_s: Option<f64>,
    /// Step attempts rejected by the step checks and retaken with half the step.
    pub rejected_steps: u64,
    /// Mean physics time per frame, ms.
    pub mean_physics_ms: f64,
    /// Mean physics time per step, ms.
    pub mean_step_ms: f64,
    /// Mean pressure iterations per step.
    pub iterations_per_step: f64,
    /// Steps whose pressure solve stopped at max_iterations.
    pub max_iteration_hits: u64,
    /// Worst per-step measured average compression.
    pub worst_avg_density_error: f32,
    pub worst_max_density_error: f32,
    /// Particles outside the box at the end of the run, and removed during it.
    pub escaped_particles: u32,
    pub lost_particles: u32,
    /// Particles the emitters delivered since t = 0, and the drains removed (the arrays
    /// hold `fluid_particles`, the capacity: the initial fluid and every emitted one).
    pub emitted_particles: u64,
    pub drained_particles: u32,
    pub memory_bytes: usize,
    /// memory_bytes / fluid_particles.
    pub bytes_per_particle: f64,
    /// The CPU backends' memory_bytes array by array (null on the GPU).
    pub memory_by_array: Option<std::collections::BTreeMap<String, usize>>,
    /// Hash of final positions and velocities in scene order.
    pub state_hash: String,
    /// Mean time per step of each pass, ms: wall clock on the CPU backends, timestamp
    /// queries on the GPU (`pressure_solve` is the whole pressure loop; null on a GPU
    /// without timestamp queries).
    pub pass_ms: Option<std::collections::BTreeMap<String, f64>>,
    /// Frames rendered to PNG, and their mean render time, ms (null when none).
    pub frames_rendered: u32,
    pub mean_render_ms: Option<f64>,
    pub wall_time_s: f64,
}

impl Summary {
    pub fn new(sim: &Solver, backend: &str, threads: usize) -> Self {
        let s = sim.scene();
        Summary {
            status: "ok".into(),
            failure: None,
            backend: backend.into(),
            adapter: sim.adapter(),
            threads,
            scene: s.name.clone(),
            solver: s.solver.method.name().into(),
            eta: s.solver.eta,
            time_step: s.simulation.time_step,
            spacing: s.simulation.spacing,
            fluid_particles: sim.fluid_count(),
            boundary_particles: sim.boundary_count(),
            frames: 0,
            steps: 0,
            sim_time_s: 0.0,
            resumed_at_step: (sim.steps() > 0).then(|| sim.steps()),
            resumed_at_time_s: (sim.steps() > 0).then(|| sim.time()),
            rejected_steps: 0,
            mean_physics_ms: 0.0,
            mean_step_ms: 0.0,
            iterations_per_step: 0.0,
            max_iteration_hits: 0,
            worst_avg_density_error: 0.0,
            worst_max_density_error: 0.0,
            escaped_particles: 0,
            lost_particles: 0,
            emitted_particles: 0,
            drained_particles: 0,
            memory_bytes: 0,
            bytes_per_particle: 0.0,
            memory_by_array: None,
            state_hash: String::new(),
            pass_ms: None,
            frames_rendered: 0,
            mean_render_ms: None,
            wall_time_s: 0.0,
        }
    }

    /// Accumulates (sums now, means in `finish`).
    /// One step's statistics and its pass times.
    pub fn add_step(&mut self, s: &iisph_core::StepStats, pass_ms: &[(&'static str, f64)]) {
        self.steps += 1;
        self.rejected_steps += s.rejected as u64;
        self.iterations_per_step += s.iterations as f64;
        self.mean_step_ms += s.physics_ms;
        self.max_iteration_hits += s.hit_max_iterations as u64;
        self.worst_avg_density_error = self.worst_avg_density_error.max(s.avg_density_error);
        self.worst_max_density_error = self.worst_max_density_error.max(s.max_density_error);
        self.escaped_particles = s.escaped;
        self.lost_particles = s.lost;
        self.drained_particles = s.drained;
        for (name, ms) in pass_ms {
            *self.pass_ms.get_or_insert_with(Default::default).entry(name.to_string()).or_default() += ms;
        }
    }

    pub fn add_frame(&mut self, f: &FrameStats) {
        self.frames += 1;
        self.mean_physics_ms += f.physics_ms;
        if let Some(ms) = f.render_ms {
            self.frames_rendered += 1;
            *self.mean_render_ms.get_or_insert(0.0) += ms;
        }
    }

    /// Turns the sums into means; `state_hash` is the final state's (the last good one's
    /// after a failure), `frames` the frames complete since t = 0.
    pub fn finish(&mut self, sim: &Solver, wall: f64, state_hash: String, frames: u32) {
        let steps = self.steps.max(1) as f64;
        self.iterations_per_step /= steps;
        self.mean_step_ms /= steps;
        self.mean_physics_ms /= self.frames.max(1) as f64;
        if let Some(ms) = &mut self.mean_render_ms {
            *ms /= self.frames_rendered as f64;
        }
        if let Some(passes) = &mut self.pass_ms {
            passes.values_mut().for_each(|ms| *ms /= steps);
        }
        self.sim_time_s = sim.time();
        self.steps = sim.steps();
        self.emitted_particles = (sim.born_count() as u64).saturating_sub(sim.flow().initial);
        self.frames = frames;

        self.memory_bytes = sim.memory_bytes();
        self.bytes_per_particle = self.memory_bytes as f64 / sim.fluid_count() as f64;
        self.memory_by_array = sim.memory_by_array().map(|a| a.into_iter().map(|(name, b)| (name.to_string(), b)).collect());
        self.state_hash = state_hash;
        self.wall_time_s = wall;
    }

    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let text = serde_json::to_string_pretty(self).expect("a summary serialises");
        write_file(path, &(text + "\n"))
    }
}

/// Writes a whole text file (the CLI's one way to write a report: bench, validate, the
/// summary), naming the path when it fails.
pub fn write_file(path: &Path, text: &str) -> Result<(), Error> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
