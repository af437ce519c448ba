//! What `iisph run` writes: `stats.csv` (one row per frame, flushed as it goes, so an
//! interrupted run keeps every finished frame), `summary.json` and PLY files.

use iisph_core::{Error, StepStats};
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
    pub physics_ms: f64,
    /// The last step's time step, s.
    pub dt: f32,
    /// Render time of the frame's PNG (None: not rendered).
    pub render_ms: Option<f64>,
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
        self.physics_ms += s.physics_ms;
        self.dt = s.dt;
    }

    /// Mean pressure iterations per step.
    pub fn iterations_per_step(&self) -> f64 {
        self.iterations as f64 / self.steps.max(1) as f64
    }
}

/// The columns (README "Output" gives their units): `steps` per frame,
/// `iterations_per_step` the mean over the frame's steps, `escaped` outside the box at the
/// frame's end, `lost` removed so far.
const HEADER: &str = "frame,sim_time_s,fluid_particles,steps,iterations_per_step,solver_error,avg_density_error,\
max_density_error,max_speed,escaped,lost,physics_ms,render_ms,time_step";

impl StatsCsv {
    pub fn create(path: &Path) -> Result<Self, Error> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let mut s = Self { path: path.to_path_buf(), w: BufWriter::new(file) };
        writeln!(s.w, "{HEADER}").map_err(|e| Error::io(path, e))?;
        Ok(s)
    }

    /// Continues the stats file of a resumed run: keeps its rows up to `last_frame` (the
    /// checkpoint's; rows after it were simulated past the checkpoint and will be again)
    /// and appends from there.
    pub fn resume(path: &Path, last_frame: u32) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let kept: Vec<&str> = text
            .lines()
            .enumerate()
            .filter(|(k, l)| *k == 0 || l.split(',').next().and_then(|f| f.parse::<u32>().ok()).is_some_and(|f| f <= last_frame))
            .map(|(_, l)| l)
            .collect();
        std::fs::write(path, kept.join("\n") + "\n").map_err(|e| Error::io(path, e))?;
        let file = std::fs::OpenOptions::new().append(true).open(path).map_err(|e| Error::io(path, e))?;
        Ok(Self { path: path.to_path_buf(), w: BufWriter::new(file) })
    }

    /// Appends a row and flushes it.
    pub fn row(&mut self, f: &FrameStats) -> Result<(), Error> {
        writeln!(
            self.w,
            "{},{:.9},{},{},{:.3},{:.6e},{:.6e},{:.6e},{:.5},{},{},{:.3},{},{:.6e}",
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
            f.dt
        )
        .and_then(|_| self.w.flush())
        .map_err(|e| Error::io(&self.path, e))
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
    pub frames: u32,
    pub steps: u64,
    pub sim_time_s: f64,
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
    pub memory_bytes: usize,
    /// memory_bytes / fluid_particles.
    pub bytes_per_particle: f64,
    /// Hash of final positions and velocities in scene order.
    pub state_hash: String,
    /// GPU backend with timestamp queries: mean GPU time per step of each pass, ms
    /// (`pressure_solve` is the whole pressure loop; null on the CPU backends).
    pub pass_ms: Option<std::collections::BTreeMap<String, f64>>,
    /// Frames rendered to PNG, and their mean render time, ms (null when none).
    pub frames_rendered: u32,
    pub mean_render_ms: Option<f64>,
    pub wall_time_s: f64,
}

impl Summary {
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let text = serde_json::to_string_pretty(self).expect("a summary serialises");
        std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
    }
}
