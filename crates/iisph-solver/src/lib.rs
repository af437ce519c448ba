//! # iisph-solver
//!
//! The facade the `iisph` command line and the Python package use: one [`Solver`] over the
//! CPU simulation (iisph-core, seq or rayon) and the GPU one (iisph-gpu), chosen by
//! [`Backend`]; stepping, fields in scene order, checkpoints and output files alike on
//! each; and [`FrameRenderer`], which draws any backend's frames. The GPU is behind the
//! `gpu` feature (on by default): without it nothing here links wgpu, `Backend::Gpu` is
//! refused with one line and `auto` takes rayon. Neither iisph-core nor iisph-gpu knows of
//! this crate.

use glam::Vec3;
use iisph_core::checkpoint::Checkpoint;
use iisph_core::io::{state_hash, write_ply, Fields, Particles as PlyParticles, Wanted};
use iisph_core::{Exec, Scene, Simulation, StepStats};
#[cfg(feature = "gpu")]
use iisph_gpu::{Error, GpuContext, GpuSimulation, Particles, Renderer};
use std::path::Path;

pub use iisph_core as core;
/// The GPU crate, for the GPU's own tools (the viewer, the GPU-CPU comparison).
#[cfg(feature = "gpu")]
pub use iisph_gpu as gpu;
#[cfg(feature = "gpu")]
pub use iisph_gpu::{ColorBy, RenderSettings, Style};

/// `each!(self, s => expr)`: `expr` on the backend's simulation, whichever it is (the
/// arms where both backends answer alike).
macro_rules! each {
    ($solver:expr, $s:ident => $e:expr) => {
        match $solver {
            Solver::Cpu($s) => $e,
            #[cfg(feature = "gpu")]
            Solver::Gpu($s) => $e,
        }
    };
}

/// Which solver implementation runs a scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Backend {
    /// A hardware GPU if there is one, otherwise rayon, saying so.
    #[default]
    Auto,
    /// One thread.
    Seq,
    /// All cores through rayon (bitwise equal to seq).
    Rayon,
    /// The GPU through wgpu (a software adapter such as lavapipe counts).
    Gpu,
}

impl std::str::FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "seq" => Ok(Self::Seq),
            "rayon" => Ok(Self::Rayon),
            "gpu" => Ok(Self::Gpu),
            _ => Err(format!("unknown backend `{s}` (expected auto, seq, rayon or gpu)")),
        }
    }
}

/// Why a solver could not be made or stepped; each displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    /// A bad scene or argument.
    #[error("{0}")]
    Core(#[from] iisph_core::Error),
    /// A GPU was demanded and there is none (or this build has no `gpu` feature).
    #[error("{0}")]
    NoGpu(String),
    /// The GPU cannot hold the scene (`Error::ResourceLimit`) or failed.
    #[cfg(feature = "gpu")]
    #[error("{0}")]
    Gpu(Error),
    /// An argument outside what the backend supports.
    #[error("{0}")]
    Unsupported(String),
}

/// A GPU error as the facade reports it: bad input and failed steps as the CPU backends
/// report them (so the CLI and Python treat every backend alike), the rest as GPU errors.
#[cfg(feature = "gpu")]
impl From<Error> for SolverError {
    fn from(e: Error) -> Self {
        match e {
            Error::Input(e) => SolverError::Core(e),
            Error::Simulation(e) => SolverError::Core(iisph_core::Error::Simulation(e)),
            e => SolverError::Gpu(e),
        }
    }
}

/// The device context a backend is chosen on: a GPU's, or nothing in a build without one.
#[cfg(feature = "gpu")]
pub type Context = GpuContext;
/// The device context a backend is chosen on: a GPU's, or nothing in a build without one.
#[cfg(not(feature = "gpu"))]
pub type Context = std::convert::Infallible;

enum Choice {
    /// The CPU, and the context given (or made for `auto`), unused.
    Cpu(Exec, Option<String>, Option<Context>),
    #[cfg(feature = "gpu")]
    Gpu(GpuContext),
}

/// A simulation on one backend.
pub enum Solver {
    Cpu(Box<Simulation>),
    #[cfg(feature = "gpu")]
    Gpu(Box<GpuSimulation>),
}

/// Why `scene` cannot run on the GPU, if it cannot.
fn cpu_only(scene: &Scene) -> Option<String> {
    #[cfg(feature = "gpu")]
    return iisph_gpu::cpu_only(scene);
    #[cfg(not(feature = "gpu"))]
    return Some(format!("scene `{}`: this build of iisph has no GPU backend (the `gpu` feature is off)", scene.name));
}

impl Solver {
    /// The solver for `backend`, and a note for the user when `auto` had to fall back.
    /// `auto` takes a hardware GPU and otherwise rayon; `gpu` insists.
    pub fn new(backend: Backend, scene: Scene) -> Result<(Self, Option<String>), SolverError> {
        let (solver, _, note) = Self::on_context(backend, scene, None)?;
        Ok((solver, note))
    }

    /// As [`Solver::new`], on the device `ctx` where the backend is the GPU (the viewer's,
    /// which presents to its window); the context comes back when a CPU backend was
    /// chosen, for rendering.
    pub fn on_context(
        backend: Backend,
        scene: Scene,
        ctx: Option<Context>,
    ) -> Result<(Self, Option<Context>, Option<String>), SolverError> {
        match Self::choose(backend, ctx, cpu_only(&scene))? {
            Choice::Cpu(exec, note, ctx) => Ok((Solver::Cpu(Box::new(Simulation::new(scene, exec)?)), ctx, note)),
            #[cfg(feature = "gpu")]
            Choice::Gpu(ctx) => Ok((Solver::Gpu(Box::new(GpuSimulation::new(ctx, scene)?)), None, None)),
        }
    }

    /// Where a scene runs on `backend`, on `ctx` if given; `cpu_only` says why the scene
    /// cannot run on the GPU, if it cannot (`auto` then takes rayon, `gpu` fails in
    /// `GpuSimulation::new` with that reason).
    #[cfg(feature = "gpu")]
    fn choose(backend: Backend, ctx: Option<GpuContext>, cpu_only: Option<String>) -> Result<Choice, SolverError> {
        let context = |ctx: Option<GpuContext>| ctx.map_or_else(GpuContext::new, Ok);
        match backend {
            Backend::Seq => Ok(Choice::Cpu(Exec::Seq, None, ctx)),
            Backend::Rayon => Ok(Choice::Cpu(Exec::Rayon, None, ctx)),
            Backend::Gpu => Ok(Choice::Gpu(context(ctx).map_err(|e| SolverError::NoGpu(e.to_string()))?)),
            Backend::Auto if cpu_only.is_some() => Ok(Choice::Cpu(Exec::Rayon, cpu_only.map(|why| format!("{why}; using rayon")), ctx)),
            Backend::Auto => Ok(match context(ctx) {
                Ok(ctx) if !ctx.is_software() => Choice::Gpu(ctx),
                Ok(ctx) => Choice::Cpu(Exec::Rayon, Some(format!("only a software GPU ({}), using rayon", ctx.adapter_name())), Some(ctx)),
                Err(e) => Choice::Cpu(Exec::Rayon, Some(format!("{e}; using rayon")), None),
            }),
        }
    }

    /// Without the `gpu` feature: the CPU backends as asked, `auto` on rayon, `gpu` refused.
    #[cfg(not(feature = "gpu"))]
    fn choose(backend: Backend, _: Option<Context>, cpu_only: Option<String>) -> Result<Choice, SolverError> {
        match backend {
            Backend::Seq => Ok(Choice::Cpu(Exec::Seq, None, None)),
            Backend::Rayon => Ok(Choice::Cpu(Exec::Rayon, None, None)),
            Backend::Auto => Ok(Choice::Cpu(Exec::Rayon, cpu_only.map(|why| format!("{why}; using rayon")), None)),
            Backend::Gpu => Err(SolverError::NoGpu(cpu_only.unwrap_or_default())),
        }
    }

    /// Resumes a checkpoint on `backend` (its scene decides `auto` as `new` would).
    pub fn from_checkpoint(backend: Backend, ck: Checkpoint) -> Result<(Self, Option<String>), SolverError> {
        match Self::choose(backend, None, cpu_only(&ck.scene))? {
            Choice::Cpu(exec, note, _) => Ok((Solver::Cpu(Box::new(Simulation::from_checkpoint(ck, exec)?)), note)),
            #[cfg(feature = "gpu")]
            Choice::Gpu(ctx) => Ok((Solver::Gpu(Box::new(GpuSimulation::from_checkpoint(ctx, ck)?)), None)),
        }
    }

    /// The state for a checkpoint.
    pub fn checkpoint(&self) -> Result<Checkpoint, SolverError> {
        match self {
            Solver::Cpu(s) => Ok(s.checkpoint()),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.checkpoint().map_err(SolverError::from),
        }
    }

    /// "seq", "rayon" or "gpu".
    pub fn backend_name(&self) -> &'static str {
        match self {
            Solver::Cpu(s) if s.exec() == Exec::Seq => "seq",
            Solver::Cpu(_) => "rayon",
            #[cfg(feature = "gpu")]
            Solver::Gpu(_) => "gpu",
        }
    }

    /// One checked time step (`iisph_core::timestep::take_step`, the same rules on every
    /// backend); a step that cannot be made to hold fails with
    /// `SolverError::Core(Error::Simulation)`, the state then the last accepted one.
    pub fn step(&mut self) -> Result<StepStats, SolverError> {
        self.step_until(f64::INFINITY)
    }

    /// One time step, shortened so as not to pass simulated time `t_end`.
    pub fn step_until(&mut self, t_end: f64) -> Result<StepStats, SolverError> {
        match self {
            Solver::Cpu(s) => s.step_until(t_end).map_err(|e| SolverError::Core(iisph_core::Error::Simulation(e))),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.step_until(t_end).map_err(SolverError::from),
        }
    }

    /// Fault injection for the tests: the velocity of particle `id` (scene order) becomes
    /// NaN.
    #[doc(hidden)]
    pub fn inject_nan_velocity(&mut self, id: u32) -> Result<(), SolverError> {
        match self {
            Solver::Cpu(s) => {
                s.inject_nan_velocity(id);
                Ok(())
            }
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.inject_nan_velocity(id).map_err(SolverError::from),
        }
    }

    /// The time step the next step takes unless it is shortened.
    pub fn time_step(&self) -> f32 {
        each!(self, s => s.time_step())
    }

    pub fn scene(&self) -> &Scene {
        each!(self, s => s.scene())
    }

    pub fn fluid_count(&self) -> usize {
        each!(self, s => s.fluid_count())
    }

    /// The particles born so far (the initial fluid and those emitted; the removed
    /// included): the ids below it are or were in the fluid, those from it on are the
    /// emitters' unborn.
    pub fn born_count(&self) -> usize {
        each!(self, s => s.born_count())
    }

    /// Which particles (scene order) are in the simulation now: born, and neither lost
    /// (below the grid) nor drained (in a drain).
    pub fn live(&self, x: &[Vec3]) -> Result<Vec<bool>, SolverError> {
        let bottom = self.scene().grid_geometry()?.origin.y;
        Ok(self.flow().live(self.born_count(), bottom, x))
    }

    /// The emitters and drains (`iisph_core::scene::Flow`).
    pub fn flow(&self) -> &iisph_core::scene::Flow {
        each!(self, s => s.flow())
    }

    /// The fields of the particles in the simulation now ([`Self::live`]), and their ids:
    /// what the files, the probes and the surface mesh read (not the unborn, parked under
    /// the grid, nor the drained and lost, which stay where they were removed).
    pub fn live_fields(&self) -> Result<(Fields, Vec<u32>), SolverError> {
        let mut f = self.fields()?;
        let live = self.live(&f.x)?;
        let id = f.keep(&live);
        Ok((f, id))
    }

    pub fn boundary_count(&self) -> usize {
        each!(self, s => s.boundary_count())
    }

    pub fn steps(&self) -> u64 {
        each!(self, s => s.steps())
    }

    pub fn time(&self) -> f64 {
        each!(self, s => s.time())
    }

    /// The rigid bodies now, in obstacle order (`iisph_core::bodies`).
    pub fn bodies(&self) -> Vec<iisph_core::bodies::BodyState> {
        each!(self, s => s.bodies())
    }

    /// Starts the bodies' mean force over again (`iisph_core::bodies::BodyState::mean`).
    pub fn mark_bodies(&mut self) {
        each!(self, s => s.mark_bodies())
    }

    /// Each body's pose now: where its obstacle as built is (obstacle index, pose).
    pub fn body_poses(&self) -> Vec<(usize, iisph_core::scene::Pose)> {
        each!(self, s => s.body_poses())
    }

    /// The statistics of the last step (of the initial state before the first).
    pub fn last_stats(&self) -> StepStats {
        each!(self, s => s.last_stats())
    }

    /// Time per pass of the last step, ms: wall clock on the CPU, GPU timestamps on the
    /// GPU (empty where the adapter has no timestamp queries).
    pub fn pass_ms(&self) -> Vec<(&'static str, f64)> {
        each!(self, s => s.pass_ms().to_vec())
    }

    /// The GPU adapter, or None on the CPU.
    pub fn adapter(&self) -> Option<String> {
        match self {
            Solver::Cpu(_) => None,
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => Some(s.adapter_name()),
        }
    }

    pub fn memory_bytes(&self) -> usize {
        match self {
            Solver::Cpu(s) => s.memory_bytes(),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.memory_bytes() as usize,
        }
    }

    /// The CPU solver's bytes array by array ([`Simulation::memory_by_array`]); None on
    /// the GPU, whose arrays `buffers.rs` lists.
    pub fn memory_by_array(&self) -> Option<Vec<(&'static str, usize)>> {
        match self {
            Solver::Cpu(s) => Some(s.memory_by_array()),
            #[cfg(feature = "gpu")]
            Solver::Gpu(_) => None,
        }
    }

    /// Positions, velocities, densities, pressures in scene order.
    pub fn fields(&self) -> Result<Fields, SolverError> {
        self.fields_of(Wanted::ALL)
    }

    /// The `wanted` fields in scene order, the others empty (the GPU copies only those).
    pub fn fields_of(&self, wanted: Wanted) -> Result<Fields, SolverError> {
        match self {
            Solver::Cpu(s) => Ok(s.fields_of(wanted)),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.fields_of(wanted).map_err(SolverError::from),
        }
    }

    /// Where the force and pressure probes read the fluid (`Simulation::integrated`):
    /// kept on the CPU; the GPU keeps none, and its probes read the state after the step
    /// (its boundary models, mirrored and extrapolated, read the same there within 1e-4
    /// of the weight on the 2D tank at rest; the solved one, 1.1 % off, is CPU-only).
    pub fn integrated(&self) -> Option<iisph_core::probes::Integrated<'_>> {
        match self {
            Solver::Cpu(s) => s.integrated(),
            #[cfg(feature = "gpu")]
            Solver::Gpu(_) => None,
        }
    }

    /// Each boundary particle's solved pressure, Pa, in the boundary's key-sorted order
    /// (`passes::Boundary`); empty for a mirrored boundary.
    pub fn boundary_pressures(&self) -> Result<Vec<f32>, SolverError> {
        match self {
            Solver::Cpu(s) => Ok(s.boundary_pressures().to_vec()),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => s.boundary_pressures().map_err(SolverError::from),
        }
    }

    /// Replaces positions and velocities (scene order; see `Simulation::set_state`).
    pub fn set_state(&mut self, x: &[Vec3], v: &[Vec3]) -> Result<(), SolverError> {
        match self {
            Solver::Cpu(s) => Ok(s.set_state(x, v)?),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => {
                let grid = s.scene().grid_geometry()?;
                iisph_core::sim::check_state(&grid, s.fluid_count(), s.born_count(), x, v)?;
                s.set_state(x, v).map_err(SolverError::from)
            }
        }
    }

    /// Replaces the positions alone, keeping the velocities (scene order; checked as
    /// [`Self::set_state`] checks them).
    pub fn set_positions(&mut self, x: &[Vec3]) -> Result<(), SolverError> {
        match self {
            Solver::Cpu(s) => {
                let v = s.velocities();
                Ok(s.set_state(x, &v)?)
            }
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => {
                let grid = s.scene().grid_geometry()?;
                iisph_core::sim::check_positions(&grid, s.fluid_count(), s.born_count(), x)?;
                s.set_positions(x).map_err(SolverError::from)
            }
        }
    }

    /// Replaces the velocities alone (scene order; a length mismatch or a non-finite
    /// value is refused): nothing moves, so nothing is sorted or recomputed.
    pub fn set_velocities(&mut self, v: &[Vec3]) -> Result<(), SolverError> {
        match self {
            Solver::Cpu(s) => Ok(s.set_velocities(v)?),
            #[cfg(feature = "gpu")]
            Solver::Gpu(s) => {
                iisph_core::sim::check_velocities(s.fluid_count(), v)?;
                s.set_velocities(v).map_err(SolverError::from)
            }
        }
    }

    pub fn state_hash(&self) -> Result<String, SolverError> {
        let f = self.fields_of(Wanted::X.and(Wanted::V))?;
        Ok(state_hash(&f.x, &f.v))
    }

    pub fn write_ply(&self, path: &Path) -> Result<(), SolverError> {
        self.write_with(path, write_ply)
    }

    /// Writes the fluid as VTK XML (`.vtu`, see `iisph_core::io::write_vtu`).
    pub fn write_vtu(&self, path: &Path) -> Result<(), SolverError> {
        self.write_with(path, iisph_core::io::write_vtu)
    }

    fn write_with(&self, path: &Path, write: fn(&Path, &PlyParticles) -> Result<(), iisph_core::Error>) -> Result<(), SolverError> {
        // The live particles alone, by their ids.
        let (f, id) = self.live_fields()?;
        let all = id.len() == self.fluid_count();
        let p = PlyParticles {
            scene: &self.scene().name,
            step: self.steps(),
            time: self.time(),
            id: (!all).then_some(&id[..]),
            x: &f.x,
            v: &f.v,
            density: &f.rho,
            pressure: &f.p,
        };
        Ok(write(path, &p)?)
    }
}

/// The device a solver's frames are drawn on: the GPU solver's own, or for a CPU solver
/// `own`, the context it renders with (which it must have).
#[cfg(feature = "gpu")]
pub fn render_device<'a>(own: Option<&'a GpuContext>, sim: &'a Solver) -> &'a GpuContext {
    match (own, sim) {
        (Some(c), _) => c,
        (None, Solver::Gpu(s)) => s.context(),
        (None, Solver::Cpu(_)) => unreachable!("a CPU solver renders with a context of its own"),
    }
}

/// Draws `sim`'s state with `renderer` on `ctx` into `target` (None: the renderer's
/// offscreen frame); returns the render time in ms (for a derived colouring, with the
/// read-back and the field's computation). The GPU solver's buffers are drawn in
/// place and a CPU solver's arrays uploaded; a colouring derived on the CPU
/// ([`ColorBy::derived`]: density error, vorticity) reads the live particles back on
/// either backend, computes its field (`iisph_core::derived`) and uploads them with it
/// (the GPU solver's boundary particles are then not drawn).
#[cfg(feature = "gpu")]
pub fn draw(
    renderer: &mut Renderer,
    ctx: &GpuContext,
    sim: &Solver,
    target: Option<&iisph_gpu::wgpu::TextureView>,
) -> Result<f64, SolverError> {
    let scene = sim.scene();
    let color = renderer.settings().color_by;
    if color.derived() && renderer.settings().style == Style::Spheres {
        let started = std::time::Instant::now();
        let (f, _) = sim.live_fields()?;
        let field = match color {
            ColorBy::DensityError => iisph_core::derived::density_error(scene, &f.rho),
            _ => iisph_core::derived::vorticity(scene, &f.x, &f.v)?,
        };
        let boundary = match sim {
            Solver::Cpu(s) => s.boundary().0,
            Solver::Gpu(_) => &[],
        };
        renderer.render_into(ctx, scene, Particles::Cpu { x: &f.x, v: &f.v, p: &field, boundary }, target)?;
        return Ok(started.elapsed().as_secs_f64() * 1e3);
    }
    match sim {
        Solver::Gpu(s) => renderer.render_into(ctx, scene, Particles::Gpu(s), target),
        Solver::Cpu(s) => {
            // The water style reads the densities in the pressure's slot (its spray).
            let field = if renderer.draws_densities() { s.densities() } else { s.pressures() };
            let (x, v) = (s.positions(), s.velocities());
            renderer.render_into(ctx, scene, Particles::Cpu { x: &x, v: &v, p: &field, boundary: s.boundary().0 }, target)
        }
    }
    .map_err(SolverError::from)
}

/// Renders a [`Solver`]'s frames: in place from the GPU solver's buffers on its own
/// device, or from the CPU arrays uploaded to a GPU adapter of its own (lavapipe will do).
#[cfg(feature = "gpu")]
pub struct FrameRenderer {
    /// The device for CPU backends (None: the GPU solver's).
    ctx: Option<GpuContext>,
    renderer: Renderer,
}

#[cfg(feature = "gpu")]
impl FrameRenderer {
    pub fn new(sim: &Solver, settings: RenderSettings) -> Result<Self, SolverError> {
        let ctx = match sim {
            // The adapter's reason once, with the hint that NoAdapter's message adds.
            Solver::Cpu(_) => Some(GpuContext::new().map_err(|e| {
                SolverError::NoGpu(
                    match e {
                        Error::NoAdapter(why) => Error::NoAdapter(format!("rendering needs a GPU adapter even for CPU backends: {why}")),
                        other => other,
                    }
                    .to_string(),
                )
            })?),
            Solver::Gpu(_) => None,
        };
        let renderer = Renderer::new(render_device(ctx.as_ref(), sim), settings).map_err(SolverError::from)?;
        Ok(Self { ctx, renderer })
    }

    /// Draws the current state; returns the render time in ms.
    pub fn render(&mut self, sim: &Solver) -> Result<f64, SolverError> {
        let ctx = render_device(self.ctx.as_ref(), sim);
        self.renderer.set_time(sim.time());
        self.renderer.set_bodies(sim.body_poses());
        draw(&mut self.renderer, ctx, sim, None)
    }

    /// The renderer (its settings and colour range, for a colour bar).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// The last frame as an image.
    pub fn image(&self, sim: &Solver) -> Result<image::RgbaImage, SolverError> {
        self.renderer.read_image(render_device(self.ctx.as_ref(), sim)).map_err(SolverError::from)
    }

    /// Renders and saves a PNG; returns the render time in ms (not counting the PNG).
    pub fn save_png(&mut self, sim: &Solver, path: &Path) -> Result<f64, SolverError> {
        let ms = self.render(sim)?;
        save_png(&self.image(sim)?, path)?;
        Ok(ms)
    }
}

/// Writes a frame (from [`FrameRenderer::image`], drawn on or not) as a PNG file.
#[cfg(feature = "gpu")]
pub fn save_png(image: &image::RgbaImage, path: &Path) -> Result<(), SolverError> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| SolverError::Core(iisph_core::Error::io(path, std::io::Error::other(e))))
}
