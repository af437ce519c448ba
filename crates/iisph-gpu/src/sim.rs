//! `GpuSimulation`: the IISPH step of iisph-core's `Simulation`, pass for pass, on the GPU.
//!
//! The pressure loop is GPU-resident: iterations are recorded in chunks with indirect
//! dispatches, and the residual reduction empties the dispatch arguments once the CPU's
//! stopping rule holds (shaders/solve.wgsl), so no iteration waits for the CPU; the CPU
//! reads the 64 bytes of statistics ([`SolveStats`]) between chunks and at the end of the step (see
//! [`GpuSimulation::step`]). A first version recorded all `max_iterations` iterations
//! every step: correct, but 100 steps of a 3 700-particle dam took 383 s on lavapipe,
//! nearly all in empty dispatches.
//!
//! Kept from the CPU: the scene set-up, the boundary (sorted and its Akinci volumes
//! computed once on the CPU, then uploaded), the particle order rule (stable sort by
//! cell key) and every formula. Different: the GPU walks the 27 cells in each pass
//! instead of neighbour lists (same neighbours, same order), and its reductions sum in
//! f32 in a fixed tree instead of f64 chunks, so iteration counts can differ by one where
//! an error sits on the threshold.

use crate::buffers::{declared_bytes, Buffers, Counts, Len, ARRAYS};
use crate::layout::{spread_table, GpuParams, SolveStats, FLAG_NON_FINITE, FLAG_SOURCE_POSITION, FLAG_SOURCE_VELOCITY, MOVING_HEADER};
use crate::pass::Pass;
use crate::passes::Passes;
use crate::sort::SortScratch;
use crate::{CellRangesGpu, Error, GpuContext, RadixSort, Timer};
use glam::Vec3;
use iisph_core::exec::Exec;
use iisph_core::io::{Fields, Wanted};
use iisph_core::scene::{Flow, Method};
use iisph_core::sim::next_solver_target;
use iisph_core::timestep::{self, Clock, Planned, Stepper};
use iisph_core::world::{Start, World};
use iisph_core::{Scene, SimulationFailure, StepStats};
use std::mem::{offset_of, size_of};
use std::time::Instant;

/// Byte offset in [`SolveStats`] of `max_speed`, the first word the particle passes write.
const EVENTS_OFFSET: u64 = offset_of!(SolveStats, max_speed) as u64;
/// Byte offset of the neighbour search's counts (`flying`, `lost`, `outside`).
const COUNTS_OFFSET: u64 = offset_of!(SolveStats, flying) as u64;

/// The buffers the renderer draws from (crate::render): vec4 positions, packed vec3
/// velocities, f32 pressures of `n` fluid particles, and the vec4 boundary (w = psi).
pub struct RenderBuffers<'a> {
    pub x: &'a wgpu::Buffer,
    pub v: &'a wgpu::Buffer,
    pub p: &'a wgpu::Buffer,
    pub rho: &'a wgpu::Buffer,
    pub n: u32,
    pub boundary: &'a wgpu::Buffer,
    pub n_boundary: u32,
}

/// An IISPH simulation of one scene on the GPU.
pub struct GpuSimulation {
    ctx: GpuContext,
    scene: Scene,
    n: u32,
    n_boundary: u32,
    /// The sizes the arrays were made for (and are read back at).
    counts: Counts,
    max_iterations: u32,
    buffers: Buffers,
    sorter: RadixSort,
    ranges: CellRangesGpu,
    passes: Passes,
    timer: Option<Timer>,
    pass_ms: Vec<(&'static str, f64)>,
    loop_chunk: LoopChunk,
    /// The uniform's contents (dt, relax and the solver target are the step's being taken).
    params: GpuParams,
    /// Steps, time, the wanted step, the pressure loop's stopping target for the next step
    /// (written into the uniform before it: the CPU's rule, `next_solver_target`) and the
    /// last step's statistics.
    clock: Clock,
    /// The state was accepted and the `*_good` arrays are not yet its copy: the next step
    /// copies it there first (in its own submission, so a kept state costs no extra one).
    keep_due: bool,
    /// The moving obstacles' particles, placed on the CPU each step and uploaded (none
    /// where nothing moves).
    moving: Option<Moving>,
    /// The emitters and drains, the particles born so far (those past it are unborn:
    /// `iisph_core::scene::Flow`), the running emitters' speed of the step being taken,
    /// and the staging buffer of a step's new layers (made at the first emission).
    flow: Flow,
    born: usize,
    inflow_speed: f32,
    emit_stage: Option<wgpu::Buffer>,
}

/// The CPU's copy of a boundary with moving obstacles ([`iisph_core::passes::Boundary`]):
/// each step places them at the step's end on the CPU and stages the result, which the
/// step copies into `boundary` and `moving` after integrate (the step itself runs against
/// the placement at its start, whose velocities it uploads first).
struct Moving {
    boundary: iisph_core::passes::Boundary,
    grid: iisph_core::grid::GridGeometry,
    /// The running step's end, until its placement is staged.
    next_placement: Option<f64>,
    /// The largest speed of a moving particle over the running step, m/s (read before
    /// the placement at its end zeroes the velocities).
    speed: f32,
}

impl Moving {
    /// The moving particles' positions (with psi in w), frictions and the `moving` words:
    /// header and keys (buffers.rs).
    fn upload(&self) -> (Vec<[f32; 4]>, &[f32], Vec<u32>) {
        let b = &self.boundary;
        let mv = b.moving.as_ref().expect("a moving boundary");
        let x4 = b.x[mv.start..].iter().zip(&b.psi[mv.start..]).map(|(p, &w)| [p.x, p.y, p.z, w]).collect();
        let (lo, hi) = mv.reach;
        let mut words = vec![mv.keys.len() as u32, mv.start as u32];
        words.extend([lo.x, lo.y, lo.z, hi.x, hi.y, hi.z].map(f32::to_bits));
        words.extend(&mv.keys);
        (x4, &b.friction[mv.start..], words)
    }
}

/// How many pressure iterations are recorded between the CPU's looks at the residual.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LoopChunk {
    /// Twice the last step's iterations (at least 4), doubling while not done: usually one
    /// look per step (the default).
    #[default]
    Adaptive,
    /// A fixed number per look: 1 is the thesis's loop (a read-back every iteration);
    /// `max_iterations` records the whole loop blind and looks once.
    Fixed(u32),
    /// Profiling: one iteration per look, each of its four dispatches in a compute pass of
    /// its own with timestamps, so [`GpuSimulation::pass_ms`] splits the loop into
    /// `compute_sum_dij_pj`, `compute_pressure`, `accept_pressure` and `reduce_residual`
    /// (slower than the default: a round trip and four pass boundaries per iteration).
    Profile,
}

/// An upper estimate of [`GpuSimulation::memory_bytes`] for `scene`, from its particle
/// counts without building them: the declared arrays ([`crate::buffers::ARRAYS`]) and
/// the sort's scan sums for the estimated counts, and 1 MiB for the small buffers.
pub fn estimated_memory(scene: &Scene, key_count: u64) -> u64 {
    let walls = scene.wall_estimate();
    let own = if scene.solver.boundary_pressure.is_mirrored() { 0 } else { walls };
    let counts = Counts {
        fluid: scene.capacity_estimate(),
        boundary: walls,
        moving: 0,
        body_forces: 0,
        own_boundary: own,
        keys: key_count,
        spread: 0,
    };
    let fluid = u32::try_from(counts.fluid).unwrap_or(u32::MAX);
    declared_bytes(&counts).saturating_add(RadixSort::scan_bytes(fluid)).saturating_add(1 << 20)
}

/// GPU bytes per fluid particle the declared arrays allocate, with the sort's scan sums
/// (the arrays of one element per fluid particle or workgroup; aliases count once).
pub fn bytes_per_fluid_particle() -> f64 {
    let n = 1 << 20;
    let counts = Counts { fluid: n, boundary: 0, moving: 0, body_forces: 0, own_boundary: 0, keys: 0, spread: 0 };
    let per_fluid = |a: &&crate::buffers::Array| matches!(a.len, Len::Fluid | Len::FluidWorkgroups | Len::PerWorkgroup);
    let fluid: u64 = ARRAYS.iter().filter(per_fluid).map(|a| a.allocated(&counts)).sum();
    (fluid + RadixSort::scan_bytes(n as u32)) as f64 / n as f64
}

/// Vectors as a packed vec3 array's words (buffers.rs `Elem::Vec3`).
pub(crate) fn packed(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

/// Refuses a scene the device cannot hold, before anything is built or allocated: its
/// estimated memory (from its estimated counts) against the device-local heaps.
fn check_memory(ctx: &GpuContext, scene: &Scene, key_count: u64) -> Result<(), Error> {
    if let Some(total) = ctx.device_memory() {
        let need = estimated_memory(scene, key_count);
        if need > total / 10 * 9 {
            return Err(Error::ResourceLimit(format!(
                "scene `{}` needs about {} MiB of GPU memory ({} fluid, {} wall particles, {} cell keys) but {} has {} MiB \
                 (90 % usable): raise simulation.spacing or lower simulation.scale",
                scene.name,
                need >> 20,
                scene.fluid_estimate(),
                scene.wall_estimate(),
                key_count,
                ctx.info.name,
                total >> 20
            )));
        }
    }
    Ok(())
}

/// Refuses a scene whose largest array, for its built particle counts, is past the
/// adapter's binding limit.
fn check_bindings(ctx: &GpuContext, scene: &Scene, counts: &Counts) -> Result<(), Error> {
    let limit = ctx.limits.max_storage_buffer_binding_size.min(ctx.limits.max_buffer_size);
    if let Some(a) = ARRAYS.iter().find(|a| a.bytes(counts) > limit) {
        return Err(Error::ResourceLimit(format!(
            "scene `{}` needs a {}-byte GPU buffer ({}: {} fluid, {} boundary particles, {} cell keys), \
             more than the adapter's {limit}-byte binding limit: raise simulation.spacing or lower simulation.scale",
            scene.name,
            a.bytes(counts),
            a.name,
            counts.fluid,
            counts.boundary,
            counts.keys
        )));
    }
    Ok(())
}

/// Why `scene` runs on the CPU solvers only, if it does: a solved boundary pressure (Band
/// et al. 2018's boundary rows are not ported to the GPU; the mirrored and extrapolated
/// ones are).
pub fn cpu_only(scene: &Scene) -> Option<String> {
    let b = scene.solver.boundary_pressure;
    (b == iisph_core::BoundaryPressure::Solved).then(|| {
        format!("solver.boundary_pressure = \"{}\" runs on the CPU solvers (--backend seq or rayon) so far, not on the GPU", b.name())
    })
}

impl GpuSimulation {
    /// Sets a scene up on the GPU (IISPH or WCSPH): the declared arrays ([`crate::ARRAYS`]), the passes
    /// of the pass table ([`crate::passes`]), the static boundary (iisph-core's
    /// [`iisph_core::passes::Boundary`], uploaded once; both from [`Start`]), then the initial
    /// neighbour search and density.
    pub fn new(ctx: GpuContext, mut scene: Scene) -> Result<Self, Error> {
        // As Simulation::new: the emitters' default end kept in the scene.
        scene.fix_emitter_ends();
        scene.validate()?;
        if let Some(why) = cpu_only(&scene) {
            return Err(Error::Input(iisph_core::Error::Scene(format!("scene `{}`: {why}", scene.name))));
        }
        let grid = scene.grid_geometry()?;
        // Said before anything is built or allocated.
        check_memory(&ctx, &scene, grid.key_count as u64)?;
        let Start { world, params: k, mut fluid_x, mut fluid_v, clock } = Start::new(&scene, Exec::Rayon)?;
        let flow = Flow::of(&scene, fluid_x.len());
        // The layers due at time 0, as Simulation::new emits them.
        flow.emit(flow.initial as usize, 0.0, |slot, x, v| (fluid_x[slot], fluid_v[slot]) = (x, v));
        let World { grid, boundary, .. } = &world;
        let own_pressure = k.own_boundary_pressure();
        let mut counts = Counts::new(fluid_x.len(), boundary.x.len(), own_pressure, grid);
        counts.moving = boundary.moving.as_ref().map_or(0, |m| (boundary.x.len() - m.start) as u64);
        counts.body_forces = if boundary.has_bodies() { 2 * counts.moving } else { 0 };
        check_bindings(&ctx, &scene, &counts)?;
        let groups_x = ctx.limits.max_compute_workgroups_per_dimension.min(65_535);
        let params = GpuParams::new(&k, grid, &scene, fluid_x.len(), boundary.x.len(), groups_x);
        let buffers = Buffers::new(&ctx, &counts);
        let q = &ctx.queue;
        q.write_buffer(&buffers.params, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&buffers.spread, 0, bytemuck::cast_slice(&spread_table(grid)));
        let b4: Vec<[f32; 4]> = boundary.x.iter().zip(&boundary.psi).map(|(p, &w)| [p.x, p.y, p.z, w]).collect();
        q.write_buffer(&buffers.boundary, 0, bytemuck::cast_slice(&b4));
        q.write_buffer(&buffers.boundary_friction, 0, bytemuck::cast_slice(&boundary.friction));
        let (start, end) = boundary.ranges.start_end();
        q.write_buffer(&buffers.boundary_start, 0, bytemuck::cast_slice(&start));
        q.write_buffer(&buffers.boundary_end, 0, bytemuck::cast_slice(&end));
        let max_iterations = scene.solver.max_iterations;
        q.write_buffer(&buffers.stats, 0, bytemuck::bytes_of(&SolveStats::default()));

        let n = params.n_fluid;
        // The sort's scratch lives in arrays that are dead while it runs (buffers.rs).
        let scratch =
            SortScratch { keys: buffers.sort_keys.clone(), values: buffers.sort_values.clone(), counts: buffers.sort_counts.clone() };
        let sorter = RadixSort::with_buffers(&ctx, buffers.keys.clone(), buffers.values.clone(), scratch, n, groups_x);
        let (start, end) = (buffers.fluid_start.clone(), buffers.fluid_end.clone());
        let ranges = CellRangesGpu::with_buffers(&ctx, &buffers.keys, start, end, n, grid.key_count as u32, groups_x);
        let passes = Passes::new(&ctx, &params, &buffers);
        let mut sim = Self {
            ctx,
            max_iterations,
            scene,
            n,
            n_boundary: params.n_boundary,
            counts,
            buffers,
            sorter,
            ranges,
            passes,
            timer: None,
            pass_ms: Vec::new(),
            loop_chunk: LoopChunk::Adaptive,
            clock,
            params,
            keep_due: true,
            moving: None,
            born: flow.initial as usize,
            flow,
            inflow_speed: 0.0,
            emit_stage: None,
        };
        if world.boundary.moving.is_some() {
            sim.moving = Some(Moving { boundary: world.boundary, grid: world.grid, next_placement: None, speed: 0.0 });
            sim.write_moving(false);
        }
        // The initial neighbour search and density, as Simulation::new does.
        sim.upload_state(&fluid_x, &fluid_v, &vec![0.0; n as usize])?;
        sim.clock.last = sim.step_stats(&sim.read_stats()?, 0.0);
        sim.timer = Timer::new(&sim.ctx);
        Ok(sim)
    }

    /// GPU time of each pass in the last step, ms, by pass name in step order (empty
    /// where the adapter has no timestamp queries). The pressure loop is one entry,
    /// `pressure_solve`, summed over its chunks; `radix_sort` sums its four passes.
    pub fn pass_ms(&self) -> &[(&'static str, f64)] {
        &self.pass_ms
    }

    /// The statistics of the last step (of the initial state before the first).
    pub fn last_stats(&self) -> StepStats {
        self.clock.last
    }

    /// Sets the pressure loop's chunking (for measuring the alternatives; the default,
    /// [`LoopChunk::Adaptive`], measured fastest). Iterations and results do not depend
    /// on it: the stopping rule is evaluated on the GPU after every iteration.
    pub fn set_loop_chunk(&mut self, chunk: LoopChunk) {
        self.loop_chunk = match chunk {
            LoopChunk::Fixed(0) => LoopChunk::Fixed(1),
            c => c,
        };
    }

    /// Wall-clock time of the last step, ms.
    pub fn last_physics_ms(&self) -> f64 {
        self.clock.last.physics_ms
    }

    /// The adapter's name and backend.
    pub fn adapter_name(&self) -> String {
        self.ctx.adapter_name()
    }

    /// The particles born so far (`iisph_core::Simulation::born_count`).
    pub fn born_count(&self) -> usize {
        self.born
    }

    /// The emitters and drains.
    pub fn flow(&self) -> &Flow {
        &self.flow
    }

    pub fn fluid_count(&self) -> usize {
        self.n as usize
    }

    /// The rigid bodies now, in obstacle order (`iisph_core::bodies`; none without any).
    pub fn bodies(&self) -> Vec<iisph_core::bodies::BodyState> {
        self.moving.as_ref().map_or_else(Vec::new, |m| m.boundary.body_states())
    }

    /// Starts the bodies' mean force (`iisph_core::bodies::BodyState::mean`) over again.
    pub fn mark_bodies(&mut self) {
        if let Some(m) = &mut self.moving {
            m.boundary.mark_bodies();
        }
    }

    /// Each rigid body's pose now (obstacle index, pose).
    pub fn body_poses(&self) -> Vec<(usize, iisph_core::scene::Pose)> {
        self.moving.as_ref().map_or_else(Vec::new, |m| m.boundary.body_poses())
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Steps completed.
    pub fn steps(&self) -> u64 {
        self.clock.step
    }

    /// Integration result (x_new, v_new) -> sort -> reorder into (x, v, p, id) -> ranges
    /// -> density -> measured error.
    /// Before the first search (and after `set_state`) the state was uploaded into x_new,
    /// v_new, p_next and id_unsorted in scene order, so the copies of p and id are skipped
    /// (`initial`).
    /// `fresh`: the slots of the particles emitted this step, whose pressure starts at 0.
    fn encode_search_and_density(&self, encoder: &mut wgpu::CommandEncoder, initial: bool, fresh: std::ops::Range<u64>) {
        let b = &self.buffers;
        let t = self.timer.as_ref();
        encoder.clear_buffer(&b.stats, COUNTS_OFFSET, Some(size_of::<SolveStats>() as u64 - COUNTS_OFFSET));
        if !initial {
            let words = self.n as u64 * 4;
            encoder.copy_buffer_to_buffer(&b.p, 0, &b.p_next, 0, words);
            encoder.copy_buffer_to_buffer(&b.id, 0, &b.id_unsorted, 0, words);
        }
        if !fresh.is_empty() {
            encoder.clear_buffer(&b.p_next, 4 * fresh.start, Some(4 * (fresh.end - fresh.start)));
        }
        self.passes.compute_keys.encode(encoder, t);
        self.sorter.encode(encoder, t);
        self.passes.reorder.encode(encoder, t);
        self.ranges.encode(encoder, t);
        self.passes.compute_density.encode(encoder, t);
        self.passes.reduce_density.encode(encoder, t);
    }

    fn read_stats(&self) -> Result<SolveStats, Error> {
        let bytes = self.ctx.read_buffer(&self.buffers.stats, size_of::<SolveStats>() as u64)?;
        Ok(*bytemuck::from_bytes(&bytes))
    }

    /// The step's statistics from the GPU's (before the first step: those of the
    /// initial state, as `Simulation::new` reports them).
    fn step_stats(&self, st: &SolveStats, physics_ms: f64) -> StepStats {
        StepStats {
            step: self.clock.step,
            iterations: st.iterations,
            solver_error: st.solver_error,
            avg_density_error: st.avg_density_error,
            max_density_error: st.max_density_error,
            max_speed: st.max_speed.max(self.moving.as_ref().map_or(0.0, |m| m.speed)).max(self.inflow_speed),
            escaped: st.outside,
            breached: st.breached,
            lost: st.lost,
            drained: st.drained,
            hit_max_iterations: st.done == 2,
            physics_ms,
            dt: self.params.dt,
            rejected: 0,
            relax: self.params.relax,
        }
    }

    /// The failure a step's statistics report, as the CPU's `commit` would name it: a
    /// non-finite state (by the particle it was already in, if any; indices are the
    /// step's sorted order, whose ids the search left in `id_unsorted`), then a blow-up by
    /// the core's rule on the step's largest speed (its particle read back).
    fn failure(&self, st: &SolveStats) -> Result<Option<iisph_core::SimulationFailure>, Error> {
        let step = self.clock.step;
        if st.flags & FLAG_NON_FINITE != 0 {
            let (index, field) = match st.flags {
                f if f & FLAG_SOURCE_POSITION != 0 => (st.source, "position"),
                f if f & FLAG_SOURCE_VELOCITY != 0 => (st.source, "velocity"),
                _ => (st.non_finite, "velocity or position"),
            };
            let offset = (!index as u64).min(self.n as u64 - 1) * 4;
            let bytes = self.ctx.read_buffer_range(&self.buffers.id_unsorted, offset, 4)?;
            let particle = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
            return Ok(Some(iisph_core::SimulationFailure::NonFinite { step, particle, field, max_speed: self.clock.last.max_speed }));
        }
        let h = self.scene.support_radius();
        iisph_core::SimulationFailure::check_motion(step, st.max_speed, self.params.dt, h, || self.fastest())
    }

    /// Array `name` read back whole, as the declaration sizes it (buffers.rs).
    fn read(&self, name: &str) -> Result<Vec<u32>, Error> {
        self.buffers.read(&self.ctx, name, &self.counts)
    }

    /// Array `name` read back as f32.
    fn read_f32(&self, name: &str) -> Result<Vec<f32>, Error> {
        Ok(self.read(name)?.into_iter().map(f32::from_bits).collect())
    }

    /// The particle (scene order) of the sorted state whose `words`-word element of
    /// array `name` is largest by `size`.
    fn largest(&self, name: &str, size: impl Fn(&[f32]) -> f32) -> Result<u32, Error> {
        let words = (crate::buffers::array(name).elem.bytes() / 4) as usize;
        let (a, id) = (self.read_f32(name)?, self.read("id")?);
        let at = |k: usize| size(&a[words * k..words * (k + 1)]);
        let k = (0..id.len()).fold(0, |best, k| if at(k) > at(best) { k } else { best });
        Ok(id[k])
    }

    /// The particle with the largest speed (scene order), from the sorted state.
    fn fastest(&self) -> Result<u32, Error> {
        self.largest("v", |v| Vec3::new(v[0], v[1], v[2]).length())
    }

    /// Advances one checked time step ([`iisph_core::timestep::take_step`]) and returns its
    /// statistics.
    ///
    /// The pressure loop is recorded in chunks of iterations whose dispatches are indirect:
    /// once the residual reduction finds the stopping rule met it empties the dispatch
    /// arguments, and the rest of the chunk costs empty dispatches. The CPU looks at the
    /// loop only between chunks (one 64-byte read); a chunk is twice the last step's
    /// iterations (at least 4), so a step usually needs one look, and never one per
    /// iteration. The stopping rule is evaluated on the GPU after every iteration, so the
    /// loop stops at exactly the iteration the CPU solver would.
    pub fn step(&mut self) -> Result<StepStats, Error> {
        self.step_until(f64::INFINITY)
    }

    /// One checked step, not past simulated time `t_end`
    /// (`iisph_core::Simulation::step_until`). A step that fails its checks however often
    /// it is retaken returns [`Error::Simulation`], the GPU's state then the last accepted
    /// one (restored from its copy in device memory).
    pub fn step_until(&mut self, t_end: f64) -> Result<StepStats, Error> {
        timestep::take_step(self, t_end)?.map_err(Error::Simulation)
    }

    /// One attempt at a step of `dt` ([`Stepper::attempt`]).
    fn attempt_step(&mut self, step: Planned) -> Result<Result<StepStats, SimulationFailure>, Error> {
        self.ctx.check()?;
        let start = Instant::now();
        let ends_at = step.ends_at;
        let step_end = ends_at.unwrap_or(self.clock.time + step.dt as f64);
        self.inflow_speed = self.flow.speed_at(self.clock.time);
        self.set_step(step.dt, step.relax, self.clock.solver_target, self.flow.born(step_end) as u32, step.warm);
        if let Some(m) = &mut self.moving {
            // This step's velocities of the placement it runs against, then the next
            // placement, staged.
            m.boundary.set_velocities(step.dt);
            m.speed = m.boundary.moving_speed();
            let mv = m.boundary.moving.as_ref().expect("a moving boundary");
            let v4: Vec<[f32; 4]> = m.boundary.v[mv.start..].iter().map(|v| [v.x, v.y, v.z, 0.0]).collect();
            self.ctx.queue.write_buffer(&self.buffers.boundary_v, 0, bytemuck::cast_slice(&v4));
            // The next placement is staged once the GPU has the step's first work
            // (`stage_moving`), so the host places while the GPU runs; with rigid bodies
            // once they have moved, after the pressure loop (`push_bodies`).
            if !m.boundary.has_bodies() {
                m.next_placement = Some(step_end);
            }
        }
        let mut encoder = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("step") });
        if self.keep_due {
            self.encode_keep(&mut encoder);
        }
        let ps = &self.passes;
        let events = size_of::<SolveStats>() as u64 - EVENTS_OFFSET;
        encoder.clear_buffer(&self.buffers.stats, EVENTS_OFFSET, Some(events));
        let t = self.timer.as_ref();
        ps.predict_advection.encode(&mut encoder, t);
        if self.scene.solver.method == Method::Wcsph {
            // WCSPH: integrate_wcsph is predict_advection's v_adv = v + dt (g + a_visc)
            // followed by integrate's v' = v_adv + dt a_p (the CPU adds the three
            // accelerations first: the same terms, rounded in another order).
            ps.compute_pressure_tait.encode(&mut encoder, t);
            ps.integrate.encode(&mut encoder, t);
            return self.finish_step(encoder, start, ends_at);
        }
        ps.compute_aii.encode(&mut encoder, t);
        let mut encoder = self.encode_pressure_loop(encoder)?;
        let (ps, t) = (&self.passes, self.timer.as_ref());
        if !self.scene.solver.boundary_pressure.is_mirrored() {
            // The boundary pressures of the final iterate, which integrate reads.
            ps.extrapolate_boundary.encode(&mut encoder, t);
        }
        let mut encoder = self.push_bodies(encoder, step_end)?;
        let (ps, t) = (&self.passes, self.timer.as_ref());
        ps.integrate.encode(&mut encoder, t);
        self.finish_step(encoder, start, ends_at)
    }

    /// Rigid bodies (none: `encoder` back as it is): the fluid's force on the moving
    /// particles (`moving_forces`), submitted with what `encoder` holds and read back,
    /// advances the bodies on the host, and their placement at `step_end` is staged for
    /// the step's copy after integrate. Returns the encoder for the rest of the step.
    fn push_bodies(&mut self, mut encoder: wgpu::CommandEncoder, step_end: f64) -> Result<wgpu::CommandEncoder, Error> {
        if !self.moving.as_ref().is_some_and(|m| m.boundary.has_bodies()) {
            return Ok(encoder);
        }
        self.passes.moving_forces.encode(&mut encoder, self.timer.as_ref());
        self.ctx.queue.submit([encoder.finish()]);
        let bytes = self.ctx.read_buffer(&self.buffers.moving_force, 16 * self.counts.body_forces)?;
        let words: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes);
        let forces: Vec<[Vec3; 2]> = words.chunks_exact(8).map(|q| [Vec3::new(q[0], q[1], q[2]), Vec3::new(q[4], q[5], q[6])]).collect();
        let m = self.moving.as_mut().expect("bodies are moving parts");
        m.boundary.advance_bodies(self.params.dt, &forces);
        m.next_placement = Some(step_end);
        self.stage_moving();
        Ok(self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("step") }))
    }

    /// The pressure loop, recorded in chunks of iterations (see [`Self::step`]); returns
    /// the encoder to record the rest of the step in.
    fn encode_pressure_loop(&mut self, mut encoder: wgpu::CommandEncoder) -> Result<wgpu::CommandEncoder, Error> {
        let mut recorded = 0u32;
        let mut chunk = match self.loop_chunk {
            LoopChunk::Adaptive => (2 * self.clock.last.iterations).max(4),
            LoopChunk::Fixed(k) => k,
            LoopChunk::Profile => 1,
        };
        loop {
            let k = chunk.min(self.max_iterations - recorded);
            self.encode_iterations(&mut encoder, k, recorded == 0);
            recorded += k;
            if recorded >= self.max_iterations {
                break;
            }
            self.ctx.queue.submit([encoder.finish()]);
            encoder = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("step") });
            self.stage_moving();
            if self.read_stats()?.done != 0 {
                break;
            }
            if self.loop_chunk == LoopChunk::Adaptive {
                chunk *= 2;
            }
        }
        Ok(encoder)
    }

    /// The passes of one pressure iteration in order, each with whether it is dispatched
    /// from the loop's indirect arguments (all but the residual reduction): an
    /// extrapolated boundary's pressures first, from the iterate they are read with.
    fn iteration(&self) -> impl Iterator<Item = (&Pass, bool)> {
        let ps = &self.passes;
        let walls = (!self.scene.solver.boundary_pressure.is_mirrored()).then_some((&ps.extrapolate_boundary, true));
        let body =
            [(&ps.compute_sum_dij_pj, true), (&ps.compute_pressure, true), (&ps.accept_pressure, true), (&ps.reduce_residual, false)];
        walls.into_iter().chain(body)
    }

    /// Records `k` pressure iterations, after `begin_solve` where `first`: in one compute
    /// pass timed as `pressure_solve`, or when profiling each pass in a compute pass of its
    /// own with its timestamps.
    fn encode_iterations(&self, encoder: &mut wgpu::CommandEncoder, k: u32, first: bool) {
        let (ps, t, args) = (&self.passes, self.timer.as_ref(), &self.buffers.args);
        let dispatch = |cp: &mut wgpu::ComputePass<'_>, pass: &Pass, indirect: bool| {
            if indirect {
                pass.dispatch_indirect(cp, args);
            } else {
                pass.dispatch(cp);
            }
        };
        if self.loop_chunk == LoopChunk::Profile {
            if first {
                let mut cp =
                    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("begin_solve"), timestamp_writes: None });
                ps.begin_solve.dispatch(&mut cp);
            }
            for (pass, indirect) in (0..k).flat_map(|_| self.iteration()) {
                let timestamp_writes = t.and_then(|t| t.writes(pass.name));
                let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(pass.name), timestamp_writes });
                dispatch(&mut cp, pass, indirect);
            }
        } else {
            let timestamp_writes = t.and_then(|t| t.writes("pressure_solve"));
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("pressure_solve"), timestamp_writes });
            if first {
                ps.begin_solve.dispatch(&mut cp);
            }
            for (pass, indirect) in (0..k).flat_map(|_| self.iteration()) {
                dispatch(&mut cp, pass, indirect);
            }
        }
    }

    /// Neighbour search and density after the integration, timestamps, statistics.
    /// `ends_at`: the time the step ends at when it was shortened to end there.
    fn finish_step(
        &mut self,
        mut encoder: wgpu::CommandEncoder,
        start: Instant,
        ends_at: Option<f64>,
    ) -> Result<Result<StepStats, SimulationFailure>, Error> {
        self.clock.step += 1;
        self.stage_moving();
        if let Some(m) = &self.moving {
            // The obstacles at the step's end, for the search and the density.
            let still = m.boundary.moving.as_ref().expect("a moving boundary").start as u64;
            let count = self.counts.moving;
            let b = &self.buffers;
            encoder.copy_buffer_to_buffer(&b.moving_stage, 0, &b.boundary, 16 * still, 16 * count);
            encoder.copy_buffer_to_buffer(&b.moving_stage, 16 * count, &b.boundary_friction, 4 * still, 4 * count);
            encoder.copy_buffer_to_buffer(&b.moving_stage, 20 * count, &b.moving, 0, 4 * (MOVING_HEADER as u64 + count));
        }
        let fresh = self.stage_layers(&mut encoder, ends_at.unwrap_or(self.clock.time + self.params.dt as f64));
        self.encode_search_and_density(&mut encoder, false, fresh);
        if let Some(timer) = &self.timer {
            timer.resolve(&mut encoder);
        }
        self.ctx.queue.submit([encoder.finish()]);
        if let Some(timer) = &self.timer {
            self.pass_ms = timer.read(&self.ctx)?;
        }
        let st = self.read_stats()?;
        if let Some(failure) = self.failure(&st)? {
            return Ok(Err(failure));
        }
        let c = &mut self.clock;
        c.time = ends_at.unwrap_or(c.time + self.params.dt as f64);
        c.solver_target = next_solver_target(self.scene.solver.eta, c.solver_target, st.solver_error, st.avg_density_error);
        self.clock.last = self.step_stats(&st, start.elapsed().as_secs_f64() * 1e3);
        Ok(Ok(self.clock.last))
    }

    /// The layers due by `step_end` that are not out yet, written on the host into the
    /// staging buffer and copied over the integrated state of their (unborn) slots, so the
    /// step's search sorts them in. Returns those slots.
    fn stage_layers(&mut self, encoder: &mut wgpu::CommandEncoder, step_end: f64) -> std::ops::Range<u64> {
        let (from, to) = (self.born, self.flow.born(step_end));
        self.born = to.max(from);
        if to <= from {
            return 0..0;
        }
        let mut xv = vec![Vec3::ZERO; 2 * (to - from)];
        let (xs, vs) = xv.split_at_mut(to - from);
        self.flow.emit(from, step_end, |slot, x, v| (xs[slot - from], vs[slot - from]) = (x, v));
        let bytes = 24 * (to - from) as u64;
        if self.emit_stage.as_ref().is_none_or(|b| b.size() < bytes) {
            // Sized for the most the longest step can emit; made again only if a step emits more.
            let longest = self.scene.max_time_step().max(self.params.dt) as f64;
            let most = self.flow.born(self.clock.time + 2.0 * longest).saturating_sub(from).max(to - from);
            self.emit_stage = Some(self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("emit_stage"),
                size: 24 * most as u64,
                usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let stage = self.emit_stage.as_ref().expect("just made");
        self.ctx.queue.write_buffer(stage, 0, bytemuck::cast_slice(&packed(&xv)));
        let (b, half) = (&self.buffers, bytes / 2);
        encoder.copy_buffer_to_buffer(stage, 0, &b.x_new, 12 * from as u64, half);
        encoder.copy_buffer_to_buffer(stage, half, &b.v_new, 12 * from as u64, half);
        from as u64..to as u64
    }

    /// Copies the state into the `*_good` arrays (see `keep_due`).
    fn encode_keep(&mut self, encoder: &mut wgpu::CommandEncoder) {
        let b = &self.buffers;
        let n = self.n as u64;
        for (from, to, bytes) in [(&b.x, &b.x_good, 16), (&b.v, &b.v_good, 12), (&b.p, &b.p_good, 4), (&b.id, &b.id_good, 4)] {
            encoder.copy_buffer_to_buffer(from, 0, to, 0, bytes * n);
        }
        self.keep_due = false;
    }

    /// Makes the `*_good` arrays the current state's copy now (before the state is changed
    /// outside a step).
    fn keep_now(&mut self) {
        if self.keep_due {
            let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
            self.encode_keep(&mut encoder);
            self.ctx.queue.submit([encoder.finish()]);
        }
    }

    /// Positions and velocities in scene order.
    pub fn state(&self) -> Result<(Vec<Vec3>, Vec<Vec3>), Error> {
        let f = self.fields_of(Wanted::X.and(Wanted::V))?;
        Ok((f.x, f.v))
    }

    /// Each boundary particle's own pressure, Pa, in the boundary's (key-sorted) order:
    /// the extrapolated ones of the last step; none for a mirrored boundary.
    pub fn boundary_pressures(&self) -> Result<Vec<f32>, Error> {
        if self.scene.solver.boundary_pressure.is_mirrored() {
            return Ok(Vec::new());
        }
        self.read_f32("boundary_p")
    }

    /// Positions, velocities, densities and pressures in scene order.
    pub fn fields(&self) -> Result<Fields, Error> {
        self.fields_of(Wanted::ALL)
    }

    /// The `wanted` fields in scene order (the others empty): each a copy of its buffer,
    /// with the particles' ids to put them in scene order.
    pub fn fields_of(&self, wanted: Wanted) -> Result<Fields, Error> {
        let n = self.n as usize;
        let read = |name: &str, want: bool| if want { self.read(name) } else { Ok(Vec::new()) };
        let id = self.read("id")?;
        let (x, v) = (read("x", wanted.x)?, read("v", wanted.v)?);
        let (rho, p) = (read("rho", wanted.rho)?, read("p", wanted.p)?);
        // x is vec4, v a packed vec3.
        let vec3s = |a: &[u32], stride: usize| -> Vec<Vec3> {
            let mut out = vec![Vec3::ZERO; if a.is_empty() { 0 } else { n }];
            for (k, &i) in id.iter().enumerate().take(out.len()) {
                let w = stride * k;
                out[i as usize] = Vec3::new(f32::from_bits(a[w]), f32::from_bits(a[w + 1]), f32::from_bits(a[w + 2]));
            }
            out
        };
        let floats = |a: &[u32]| -> Vec<f32> {
            let mut out = vec![0.0; if a.is_empty() { 0 } else { n }];
            for (k, &i) in id.iter().enumerate().take(out.len()) {
                out[i as usize] = f32::from_bits(a[k]);
            }
            out
        };
        Ok(Fields { x: vec3s(&x, 4), v: vec3s(&v, 3), rho: floats(&rho), p: floats(&p) })
    }

    /// Replaces the fluid positions and velocities (scene order), then sorts and
    /// recomputes the density on the GPU as [`GpuSimulation::new`] does; the pressures
    /// stay as the warm start. The caller checks lengths and finiteness
    /// (`iisph_solver::Solver::set_state` does).
    pub fn set_state(&mut self, x: &[Vec3], v: &[Vec3]) -> Result<(), Error> {
        let p = self.fields_of(Wanted::P)?.p;
        let x = self.parked(x);
        self.upload_state(&x, v, &p)?;
        self.keep_due = true;
        Ok(())
    }

    /// `x` with the emitters' unborn rows (ids from `born` on) back at their parking place,
    /// as the CPU's `set_state` leaves them.
    fn parked(&self, x: &[Vec3]) -> Vec<Vec3> {
        let mut x = x.to_vec();
        let at = iisph_core::scene::parking(&self.scene, self.params.origin[1]);
        x.iter_mut().skip(self.born).for_each(|p| *p = at);
        x
    }

    /// Replaces the fluid positions alone (scene order), keeping the velocities: as
    /// [`Self::set_state`], with one read-back of v and p.
    pub fn set_positions(&mut self, x: &[Vec3]) -> Result<(), Error> {
        let f = self.fields_of(Wanted::V.and(Wanted::P))?;
        let x = self.parked(x);
        self.upload_state(&x, &f.v, &f.p)?;
        self.keep_due = true;
        Ok(())
    }

    /// Replaces the fluid velocities alone (scene order): written into the sorted order
    /// (one read-back of the ids), nothing sorted or recomputed. The caller checks them
    /// (`iisph_solver::Solver::set_velocities` does).
    pub fn set_velocities(&mut self, v: &[Vec3]) -> Result<(), Error> {
        let sorted: Vec<Vec3> = self.read("id")?.iter().map(|&i| v[i as usize]).collect();
        self.ctx.queue.write_buffer(&self.buffers.v, 0, bytemuck::cast_slice(&packed(&sorted)));
        self.keep_due = true;
        Ok(())
    }

    /// The state for a checkpoint (scene order: the GPU's internal order is not kept, so a
    /// resumed GPU run matches the uninterrupted one within the GPU-CPU tolerance, not
    /// bitwise).
    pub fn checkpoint(&self) -> Result<iisph_core::checkpoint::Checkpoint, Error> {
        let Fields { x, v, p, .. } = self.fields_of(Wanted::X.and(Wanted::V).and(Wanted::P))?;
        Ok(iisph_core::checkpoint::Checkpoint {
            scene: self.scene.clone(),
            step: self.clock.step,
            time: self.clock.time,
            dt: self.clock.dt_next,
            solver_target: self.clock.solver_target,
            id: (0..self.n).collect(),
            x,
            v,
            p,
            bodies: self.moving.as_ref().map_or_else(Vec::new, |m| m.boundary.save_bodies()),
            last_dt: self.clock.last.dt,
            last_relax: self.clock.last.relax,
        })
    }

    /// Continues a run from a checkpoint.
    pub fn from_checkpoint(ctx: GpuContext, ck: iisph_core::checkpoint::Checkpoint) -> Result<Self, Error> {
        let (x, v, p) = ck.in_scene_order();
        let mut sim = Self::new(ctx, ck.scene)?;
        if x.len() != sim.n as usize {
            let e = format!("the checkpoint holds {} particles but its scene makes {}", x.len(), sim.n);
            return Err(Error::Input(iisph_core::Error::Scene(e)));
        }
        sim.clock.solver_target = ck.solver_target;
        sim.clock.step = ck.step;
        sim.clock.time = ck.time;
        sim.clock.dt_next = ck.dt;
        if let Some(m) = &mut sim.moving {
            m.boundary.load_bodies(&ck.bodies);
            m.boundary.place(Exec::Rayon, &m.grid, ck.time);
            sim.write_moving(false);
        }
        sim.upload_state(&x, &v, &p)?;
        sim.clock.last.step = ck.step;
        (sim.clock.last.dt, sim.clock.last.relax) = (ck.last_dt, ck.last_relax);
        sim.keep_due = true;
        Ok(sim)
    }

    fn upload_state(&mut self, x: &[Vec3], v: &[Vec3], p: &[f32]) -> Result<(), Error> {
        let b = &self.buffers;
        let q = &self.ctx.queue;
        q.write_buffer(&b.x_new, 0, bytemuck::cast_slice(&packed(x)));
        q.write_buffer(&b.v_new, 0, bytemuck::cast_slice(&packed(v)));
        q.write_buffer(&b.p_next, 0, bytemuck::cast_slice(p));
        let ids: Vec<u32> = (0..self.n).collect();
        q.write_buffer(&b.id_unsorted, 0, bytemuck::cast_slice(&ids));
        // In scene order the unborn are the ids past those born by now.
        self.born = self.flow.born(self.clock.time);
        if self.params.n_born != self.born as u32 {
            self.params.n_born = self.born as u32;
            q.write_buffer(&b.params, 0, bytemuck::bytes_of(&self.params));
        }
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        self.encode_search_and_density(&mut encoder, true, 0..0);
        self.ctx.queue.submit([encoder.finish()]);
        let st = self.read_stats()?;
        let last = &mut self.clock.last;
        last.avg_density_error = st.avg_density_error;
        last.max_density_error = st.max_density_error;
        last.escaped = st.outside;
        last.lost = st.lost;
        last.drained = st.drained;
        last.breached = st.breached;
        Ok(())
    }

    /// Fault injection, for testing that failures are caught: sets the velocity of the
    /// particle with scene-order index `id` to NaN (no-op for an unknown id).
    #[doc(hidden)]
    pub fn inject_nan_velocity(&mut self, id: u32) -> Result<(), Error> {
        self.keep_now();
        if let Some(k) = self.read("id")?.iter().position(|&i| i == id) {
            self.ctx.queue.write_buffer(&self.buffers.v, k as u64 * 12, bytemuck::cast_slice(&[f32::NAN; 3]));
        }
        Ok(())
    }

    /// The device the simulation runs on (the renderer must draw on the same one).
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Gives the device back (the viewer's reset makes a new simulation on it).
    pub fn context_owned(self) -> GpuContext {
        self.ctx
    }

    /// The particle buffers, for drawing in place.
    pub fn render_buffers(&self) -> RenderBuffers<'_> {
        let b = &self.buffers;
        RenderBuffers { x: &b.x, v: &b.v, p: &b.p, rho: &b.rho, n: self.n, boundary: &b.boundary, n_boundary: self.n_boundary }
    }

    /// The boundary particles' positions as the GPU holds them (the still ones key-sorted,
    /// then the moving ones where the last step left them).
    pub fn read_boundary(&self) -> Result<Vec<Vec3>, Error> {
        Ok(self.read_f32("boundary")?.chunks_exact(4).map(|p| Vec3::new(p[0], p[1], p[2])).collect())
    }

    /// Boundary particles.
    pub fn boundary_count(&self) -> usize {
        self.n_boundary as usize
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.clock.time
    }

    /// The time step the controller wants next (see `Simulation::time_step`).
    pub fn time_step(&self) -> f32 {
        self.clock.dt_next
    }

    /// Places the moving obstacles at the running step's end and stages them, if not yet
    /// done (after the step's first submission, or before its copy at the latest).
    fn stage_moving(&mut self) {
        let Some(m) = &mut self.moving else { return };
        let Some(t) = m.next_placement.take() else { return };
        m.boundary.place(Exec::Rayon, &m.grid, t);
        self.write_moving(true);
    }

    /// Uploads the moving obstacles' placement on the CPU: into `moving_stage` (`staged`,
    /// for the running step to copy after integrate), or straight into `boundary` and
    /// `moving`.
    fn write_moving(&self, staged: bool) {
        let Some(m) = &self.moving else { return };
        let (x4, friction, words) = m.upload();
        let (q, b) = (&self.ctx.queue, &self.buffers);
        let count = x4.len() as u64;
        if staged {
            q.write_buffer(&b.moving_stage, 0, bytemuck::cast_slice(&x4));
            q.write_buffer(&b.moving_stage, 16 * count, bytemuck::cast_slice(friction));
            q.write_buffer(&b.moving_stage, 20 * count, bytemuck::cast_slice(&words));
        } else {
            let still = m.boundary.moving.as_ref().expect("a moving boundary").start as u64;
            q.write_buffer(&b.boundary, 16 * still, bytemuck::cast_slice(&x4));
            q.write_buffer(&b.boundary_friction, 4 * still, bytemuck::cast_slice(friction));
            q.write_buffer(&b.moving, 0, bytemuck::cast_slice(&words));
        }
    }

    /// Rewrites the uniform's time step, relaxation, target and born count (when they
    /// changed).
    fn set_step(&mut self, dt: f32, relax: f32, solver_target: f32, n_born: u32, warm_start: f32) {
        let p = &self.params;
        if (dt, relax, solver_target, n_born, warm_start) != (p.dt, p.relax, p.solver_target, p.n_born, p.warm_start) {
            self.params.warm_start = warm_start;
            self.params.dt = dt;
            self.params.relax = relax;
            self.params.solver_target = solver_target;
            self.params.n_born = n_born;
            self.ctx.queue.write_buffer(&self.buffers.params, 0, bytemuck::bytes_of(&self.params));
        }
    }

    /// Bytes of GPU memory the simulation allocated.
    pub fn memory_bytes(&self) -> u64 {
        self.buffers.bytes() + self.sorter.scratch_memory()
    }
}

impl Stepper for GpuSimulation {
    type Error = Error;

    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn clock(&mut self) -> &mut Clock {
        &mut self.clock
    }

    fn attempt(&mut self, step: Planned) -> Result<Result<StepStats, SimulationFailure>, Error> {
        self.attempt_step(step)
    }

    fn accept(&mut self) -> Result<(), Error> {
        self.keep_due = true;
        if let Some(m) = &mut self.moving {
            m.boundary.keep_bodies();
        }
        Ok(())
    }

    /// The kept copy back through the host (rare: only after a rejected step), uploaded as
    /// a new state is: the particles' order may differ from the one they had, so the GPU's
    /// retaken step matches the CPU's within the usual GPU-CPU tolerance, not bitwise.
    fn rewind(&mut self) -> Result<(), Error> {
        if self.keep_due {
            return Ok(());
        }
        // The obstacles back to where the kept state had them (the clock is its:
        // take_step).
        if let Some(m) = &mut self.moving {
            m.boundary.restore_bodies();
            m.boundary.place(Exec::Rayon, &m.grid, self.clock.time);
            self.write_moving(false);
        }
        let n = self.n as usize;
        let (x, v, p) = (self.read_f32("x_good")?, self.read_f32("v_good")?, self.read_f32("p_good")?);
        let id = self.read("id_good")?;
        let (mut xs, mut vs, mut ps) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n], vec![0.0; n]);
        for (k, &i) in id.iter().enumerate() {
            xs[i as usize] = Vec3::new(x[4 * k], x[4 * k + 1], x[4 * k + 2]);
            vs[i as usize] = Vec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
            ps[i as usize] = p[k];
        }
        self.upload_state(&xs, &vs, &ps)?;
        // The copy holds the same state (in the old order): it stays the one to go back to.
        Ok(())
    }

    fn fastest_particle(&self) -> Result<u32, Error> {
        self.fastest()
    }

    fn densest_particle(&self) -> Result<u32, Error> {
        self.largest("rho", |r| r[0])
    }

    fn breached_particle(&self) -> Result<u32, Error> {
        let zone = self.scene.breach_zone();
        self.largest("x", |x| zone.holds(Vec3::new(x[0], x[1], x[2])) as u32 as f32)
    }

    fn first_emitted(&self) -> Option<u32> {
        (!self.flow.emitters.is_empty()).then_some(self.flow.initial as u32)
    }
}
