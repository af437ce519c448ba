//! The simulation: particle state in structure-of-arrays form, the step loop, per-step
//! statistics, memory accounting and the state hash.
//!
//! Step order (IISPH; ARCHITECTURE.md shows it with the GPU twin):
//!
//! 1. `predict_advection`   v_adv, d_ii          (uses rho from the end of the last step)
//! 2. `compute_aii`         rho_adv, a_ii; p <- warm_start p (0.5)
//! 3. pressure loop         `compute_sum_dij_pj`, `compute_pressure`, until the predicted
//!    average compression is under eta (min..max iterations)
//! 4. `integrate`           v, x (into spare arrays; committed only if finite)
//! 5. `neighbour_search`    cell keys, sort by key, reorder, cell ranges
//! 6. `compute_density`     rho at the new positions: the *measured* density error of
//!    this step, and the density the next step starts from
//!
//! Putting the density pass at the end of a step instead of the start costs nothing (the
//! next step needs it anyway) and makes the measured error part of the step's own stats.
//!
//! WCSPH runs 1 `compute_pressure_tait`, 4 `integrate_wcsph`, 5 and 6.
//!
//! Particles that leave the neighbour grid (it covers the box and headroom above the
//! walls, `Scene::grid_geometry`) are *flying*: they have no neighbours, so they move
//! ballistically (`v' = v + dt g`, `x' = x + dt v'`) in step 4, until the neighbour search
//! finds them inside the grid again and they rejoin the fluid. A particle that falls below
//! the bottom of the grid (past the floor, outside the walls) is *lost*: removed from the
//! simulation for good, it stays where it was removed, with zero velocity, density and no
//! work, so particle counts and ids never change. [`StepStats::escaped`] counts the
//! particles outside the box right now (flying or above the wall tops), `lost` the removed.

use crate::exec::{Exec, Reduce, SumMax};
use crate::grid::{CellRanges, GridGeometry, NeighbourList};
use crate::passes::{self, BoundaryRows, Motion, Neighbourhood, Params};
use crate::scene::{BoundaryPressure, Flow, Method, Scene};
use crate::timestep::{self, Clock, Planned, Stepper};
pub use crate::timestep::{next_solver_target, StepStats, ETA_SAFETY};
use crate::world::{Start, World};
use crate::{Error, SimulationFailure};
use glam::Vec3;
use std::time::Instant;

/// Sort key of a flying particle (outside the grid): after every cell.
pub const FLYING_KEY: u32 = u32::MAX - 3;
/// Sort key of a drained particle (inside a `[[drain]]`): after the flying ones.
pub const DRAINED_KEY: u32 = u32::MAX - 2;
/// Sort key of a lost particle (below the grid): after the drained ones.
pub const LOST_KEY: u32 = u32::MAX - 1;
/// Sort key of a particle not yet emitted (`scene/flow.rs`): last of all, so the unborn
/// stay at the arrays' end in id order.
pub const UNBORN_KEY: u32 = u32::MAX;

/// The sort key of a born particle at `p`: its cell, [`FLYING_KEY`] outside the grid,
/// [`LOST_KEY`] below its bottom or [`DRAINED_KEY`] in a drain (the removed stop where
/// they are, so they stay removed). The GPU's `compute_keys` is the twin.
pub fn sort_key(grid: &GridGeometry, flow: &Flow, p: Vec3) -> u32 {
    if p.y < grid.origin.y {
        return LOST_KEY;
    }
    if flow.drains(p) {
        return DRAINED_KEY;
    }
    match grid.key_of(p) {
        crate::grid::INVALID_KEY => FLYING_KEY,
        k => k,
    }
}

/// Checks a state set from outside (`set_state` on every backend): `n` positions and
/// velocities, all finite, the position of each of the first `born` (the rest are the
/// emitters' unborn, whose rows are not read) inside the neighbour grid (the box, its
/// walls and the headroom above them; a particle placed outside it would fly or be lost
/// at once).
pub fn check_state(grid: &GridGeometry, n: usize, born: usize, x: &[Vec3], v: &[Vec3]) -> Result<(), Error> {
    check_positions(grid, n, born, x)?;
    check_velocities(n, v)
}

/// What [`check_state`] checks of the velocities alone: `n` of them, all finite.
pub fn check_velocities(n: usize, v: &[Vec3]) -> Result<(), Error> {
    check_vectors("velocities", n, v)
}

fn check_vectors(what: &str, n: usize, a: &[Vec3]) -> Result<(), Error> {
    if a.len() != n {
        return Err(Error::Scene(format!("expected {n} {what}, got {}", a.len())));
    }
    if let Some(i) = a.iter().position(|p| !p.is_finite()) {
        return Err(Error::Scene(format!("{what}[{i}] is not finite: {}", a[i])));
    }
    Ok(())
}

/// What [`check_state`] checks of the positions alone: `n` of them, finite, the first
/// `born` in the grid.
pub fn check_positions(grid: &GridGeometry, n: usize, born: usize, x: &[Vec3]) -> Result<(), Error> {
    check_vectors("positions", n, x)?;
    if let Some(i) = x[..born.min(n)].iter().position(|&p| grid.key_of(p) == crate::grid::INVALID_KEY) {
        let hi = grid.origin + grid.cell_size * Vec3::new(grid.dims[0] as f32, grid.dims[1] as f32, grid.dims[2] as f32);
        return Err(Error::Scene(format!(
            "positions[{i}] = {} is outside the simulation's grid ({} to {}: the box, its walls and the headroom above)",
            x[i], grid.origin, hi
        )));
    }
    Ok(())
}

/// `to` made a copy of `from`, in its own allocation once that is large enough.
fn refill<T: Copy>(to: &mut Vec<T>, from: &[T]) {
    to.clear();
    to.extend_from_slice(from);
}

/// `to[index[a]] = from[a]` (the active samples' values into the whole boundary's).
fn scatter(index: &[u32], from: &[f32], to: &mut [f32]) {
    for (&j, &v) in index.iter().zip(from) {
        to[j as usize] = v;
    }
}

/// Fluid particle arrays, all in the current key-sorted order. Fields a step recomputes
/// double as scratch space for the reordering, so the solver holds no spare copies.
#[derive(Clone, Debug, Default)]
struct Fluid {
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    /// Pressure, Pa; kept between steps for the warm start.
    p: Vec<f32>,
    /// Index of each particle in the scene's initial order.
    id: Vec<u32>,
    rho: Vec<f32>,
    d_ii: Vec<Vec3>,
    /// sum_j d_ij p_j; also scratch.
    s: Vec<Vec3>,
    a_ii: Vec<f32>,
    rho_adv: Vec<f32>,
    /// Velocity under non-pressure forces; kept apart from `v` so a failed step leaves
    /// the last good state intact.
    v_adv: Vec<Vec3>,
    p_next: Vec<f32>,
}

/// The neighbour lists of the current step.
#[derive(Clone, Debug, Default)]
struct Lists {
    fluid: NeighbourList,
    boundary: NeighbourList,
}

/// The boundary samples' own pressures (`solver.boundary_pressure = "solved"`, Band et al.
/// 2018, or `"extrapolated"`, Adami et al. 2012): the samples within reach of the fluid
/// this step and the arrays of the pressure solve. Empty for a mirrored boundary.
#[derive(Clone, Debug, Default)]
struct Walls {
    /// Every boundary particle's pressure, Pa (0 where no fluid is within reach); kept
    /// between steps for the warm start (not in checkpoints: a resumed run starts it at 0).
    p: Vec<f32>,
    /// A solved boundary's densities of every boundary particle (empty otherwise).
    densities: passes::RowDensities,
    samples: Active,
    /// A solved boundary's advected density and diagonal of each active sample.
    rho_adv: Vec<f32>,
    a_bb: Vec<f32>,
    /// The active samples' pressure iterates.
    p_now: Vec<f32>,
    p_next: Vec<f32>,
    /// Scratch: whether each boundary particle is a fluid particle's neighbour.
    near: Vec<bool>,
}

/// The active samples ([`BoundaryRows`]): boundary indices (ascending), what the rows read
/// of each, and their fluid neighbours.
#[derive(Clone, Debug, Default)]
struct Active {
    index: Vec<u32>,
    x: Vec<Vec3>,
    psi: Vec<f32>,
    wall_density: Vec<f32>,
    rest_density: Vec<f32>,
    fluid: NeighbourList,
}

impl Walls {
    /// An extrapolated boundary's pressures from the fluid's `p` (the active samples', then
    /// all of them).
    fn extrapolate(&mut self, exec: Exec, k: &Params, x: &[Vec3], rho: &[f32], p: &[f32]) {
        passes::extrapolate_boundary_pressure(exec, k, &self.samples.rows(), x, rho, p, &mut self.p_now);
        scatter(&self.samples.index, &self.p_now, &mut self.p);
    }
}

impl Active {
    fn rows(&self) -> BoundaryRows<'_> {
        BoundaryRows { fluid: &self.fluid, x: &self.x, psi: &self.psi, wall_density: &self.wall_density, rest_density: &self.rest_density }
    }
}

impl World {
    fn with<'a>(&'a self, lists: &'a Lists, boundary_p: &'a [f32]) -> Neighbourhood<'a> {
        Neighbourhood {
            fluid: &lists.fluid,
            boundary: &lists.boundary,
            boundary_x: &self.boundary.x,
            boundary_psi: &self.boundary.psi,
            boundary_friction: &self.boundary.friction,
            boundary_p,
            boundary_v: &self.boundary.v,
        }
    }
}

/// A running simulation of one scene on the CPU. Cloning copies the whole state (the
/// benches step clones of one settled state).
#[derive(Clone)]
pub struct Simulation {
    scene: Scene,
    exec: Exec,
    params: Params,
    world: World,
    fluid_ranges: CellRanges,
    lists: Lists,
    f: Fluid,
    /// Fluid particles inside the grid occupy indices 0..active, flying ones
    /// active..moving, drained ones moving..drained, lost ones drained..born, the unborn
    /// born..n.
    active: usize,
    moving: usize,
    drained: usize,
    born: usize,
    /// The emitters and drains (`scene/flow.rs`).
    flow: Flow,
    /// Particles outside the box (flying or above the walls) after the last search.
    outside: u32,
    /// Particles in the walls' cores after the last search (`StepStats::breached`).
    breached: u32,
    /// Steps, time, the wanted step, the solver target and the last step's statistics
    /// (`params.dt` is the step actually taken).
    clock: Clock,
    /// The state after the last accepted step, which a rejected step goes back to.
    good: Good,
    walls: Walls,
    /// The fluid in the grid as the last step's forces found it, kept where the scene has
    /// force or pressure probes (`None` before the first step, after a state is set, and
    /// without such probes): [`Simulation::integrated`].
    integrated: Option<Integrated>,
    timer: PassClock,
}

/// Positions, velocities and densities before a step's integration, with that step's
/// pressures (the solver's order of the time).
#[derive(Clone, Debug, Default)]
struct Integrated {
    time: f64,
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    rho: Vec<f32>,
    p: Vec<f32>,
}

/// The persistent fields of the last accepted state, in its order
/// ([`crate::timestep::Stepper::accept`]).
#[derive(Clone, Debug, Default)]
struct Good {
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    p: Vec<f32>,
    id: Vec<u32>,
}

/// Wall-clock time of each pass of the last step, ms, in step order (the CPU twin of the
/// GPU's timestamp queries; seven `Instant::now` calls a step).
#[derive(Clone, Debug)]
struct PassClock {
    lap_start: Instant,
    passes: Vec<(&'static str, f64)>,
}

impl PassClock {
    fn new() -> Self {
        Self { lap_start: Instant::now(), passes: Vec::new() }
    }

    fn start(&mut self) {
        self.passes.clear();
        self.lap_start = Instant::now();
    }

    /// Ends the current pass under `name` and starts the next.
    fn lap(&mut self, name: &'static str) {
        let now = Instant::now();
        self.passes.push((name, (now - self.lap_start).as_secs_f64() * 1e3));
        self.lap_start = now;
    }
}

impl Simulation {
    /// Sets up a scene: builds the particles, the grid and the boundary volumes, sorts the
    /// fluid and computes its density.
    pub fn new(mut scene: Scene, exec: Exec) -> Result<Self, Error> {
        scene.fix_emitter_ends();
        scene.validate()?;
        scene.check_cpu_memory()?;
        let Start { world, params, fluid_x: mut x, fluid_v: mut v, clock } = Start::new(&scene, exec)?;
        let n = x.len();
        let flow = Flow::of(&scene, n);
        x.shrink_to_fit();
        v.shrink_to_fit();
        let f = Fluid {
            x,
            v,
            p: vec![0.0; n],
            id: (0..n as u32).collect(),
            rho: vec![0.0; n],
            d_ii: vec![Vec3::ZERO; n],
            s: vec![Vec3::ZERO; n],
            a_ii: vec![0.0; n],
            rho_adv: vec![0.0; n],
            v_adv: vec![Vec3::ZERO; n],
            p_next: vec![0.0; n],
        };
        let mut s = Self {
            scene,
            exec,
            params,
            fluid_ranges: CellRanges::new(world.grid.key_count),
            lists: Lists::default(),
            world,
            f,
            active: n,
            moving: n,
            drained: n,
            born: flow.initial as usize,
            flow,
            outside: 0,
            breached: 0,
            clock,
            good: Good::default(),
            walls: Walls::default(),
            integrated: None,
            timer: PassClock::new(),
        };
        if s.params.own_boundary_pressure() {
            s.walls.p = vec![0.0; s.world.boundary.x.len()];
        }
        if s.params.boundary_pressure == BoundaryPressure::Solved {
            s.walls.densities = passes::RowDensities::new(exec, &s.scene, &s.world.grid, &s.world.boundary);
        }
        s.emit();
        s.settle();
        s.keep();
        Ok(s)
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn exec(&self) -> Exec {
        self.exec
    }

    /// Steps completed.
    pub fn steps(&self) -> u64 {
        self.clock.step
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.clock.time
    }

    /// The time step the controller wants next (a step near a frame end may be shorter,
    /// see [`crate::timestep::plan_step`]).
    pub fn time_step(&self) -> f32 {
        self.clock.dt_next
    }

    /// The fluid particles the arrays hold: the capacity, every one the emitters will
    /// deliver included ([`Self::born_count`] of them exist now).
    pub fn fluid_count(&self) -> usize {
        self.f.x.len()
    }

    /// The particles born so far: the initial fluid and those emitted (the removed
    /// included).
    pub fn born_count(&self) -> usize {
        self.born
    }

    /// The emitters and drains.
    pub fn flow(&self) -> &Flow {
        &self.flow
    }

    /// The layers due by now into the unborn slots, at the clock's time.
    fn emit(&mut self) {
        let to = self.flow.born(self.clock.time);
        if to > self.born {
            let f = &mut self.f;
            // The slots from `born` on are the unborn in id order: the next layers' ids.
            self.flow.emit(self.born, self.clock.time, |slot, x, v| {
                f.x[slot] = x;
                f.v[slot] = v;
                f.p[slot] = 0.0;
            });
            self.born = to;
        }
    }

    pub fn boundary_count(&self) -> usize {
        self.world.boundary.x.len()
    }

    /// Statistics of the last step (or of the initial state before any step).
    pub fn last_stats(&self) -> StepStats {
        self.clock.last
    }

    fn drained(&self) -> u32 {
        (self.drained - self.moving) as u32
    }

    fn lost(&self) -> u32 {
        (self.born - self.drained) as u32
    }

    /// `neighbour_search`: cell keys, sort, reorder of the persistent fields (x, v, p, id)
    /// through the arrays the next step recomputes, and cell ranges. Flying particles
    /// ([`FLYING_KEY`]) sort after the grid's, lost ones ([`LOST_KEY`]) last; the lost
    /// stop where they are.
    fn neighbour_search(&mut self) {
        let exec = self.exec;
        self.world.boundary.place(exec, &self.world.grid, self.clock.time);
        let grid = &self.world.grid;
        let f = &mut self.f;
        let n = f.x.len();
        // The sort keys [cell key, index] live in v_adv's buffer, dead from integration to
        // the next step's predict_advection (2 of its 3 words per particle).
        let keys: &mut [[u32; 2]] = bytemuck::cast_slice_mut(&mut bytemuck::cast_slice_mut::<Vec3, u32>(&mut f.v_adv)[..2 * n]);
        let (x, flow, born) = (&f.x, &self.flow, self.born);
        exec.fill(keys, |i| [if i < born { sort_key(grid, flow, x[i]) } else { UNBORN_KEY }, i as u32]);
        exec.sort_distinct(keys);
        let src = |i: usize| keys[i][1] as usize;
        let (x, v, p, id) = (&f.x, &f.v, &f.p, &f.id);
        exec.fill2(&mut f.d_ii, &mut f.s, |i| (x[src(i)], v[src(i)]));
        exec.fill(&mut f.p_next, |i| p[src(i)]);
        std::mem::swap(&mut f.x, &mut f.d_ii);
        std::mem::swap(&mut f.v, &mut f.s);
        std::mem::swap(&mut f.p, &mut f.p_next);
        // The ids: each key's index, the source, becomes the id it points to (the keys'
        // cell words are all that is read of them from here on).
        exec.map_in_place(keys, |&[cell, source]| [cell, id[source as usize]]);
        exec.fill(&mut f.id, |i| keys[i][1]);
        self.active = keys.partition_point(|k| k[0] < FLYING_KEY);
        self.moving = keys.partition_point(|k| k[0] < DRAINED_KEY);
        self.drained = keys.partition_point(|k| k[0] < LOST_KEY);
        f.v[self.moving..].fill(Vec3::ZERO);
        let (lo, hi, x) = (self.world.box_min, self.world.box_max, &f.x);
        let breach = self.world.breach;
        let counts = exec.map_chunks(self.moving, |r| {
            x[r].iter().fold((0, 0), |(outside, breached), &p| {
                (outside + !(p.cmpge(lo).all() && p.cmple(hi).all()) as usize, breached + breach.holds(p) as usize)
            })
        });
        self.outside = counts.iter().map(|c| c.0).sum::<usize>() as u32;
        self.breached = counts.iter().map(|c| c.1).sum::<usize>() as u32;
        self.fluid_ranges.build(exec, n, |i| keys[i][0]);
        self.timer.lap("neighbour_sort");
        let (w, x) = (&self.world, &self.f.x[..self.active]);
        let k = &self.params.kernel;
        self.lists.fluid.build(exec, &w.grid, &self.fluid_ranges, &self.f.x, x, k.h2(), k);
        self.lists.boundary.build_sets(exec, &w.grid, &w.boundary.sets(), x, k.h2(), k);
        if self.params.own_boundary_pressure() {
            self.find_walls();
        }
    }

    /// The active boundary samples (those in some fluid particle's boundary list) and
    /// their fluid neighbour lists. The marking is one sequential pass over the pairs.
    fn find_walls(&mut self) {
        let (w, b) = (&mut self.walls, &self.world.boundary);
        w.near.clear();
        w.near.resize(b.x.len(), false);
        for i in 0..self.active {
            for &j in self.lists.boundary.of(i) {
                w.near[j as usize] = true;
            }
        }
        let a = &mut w.samples;
        a.index.clear();
        // Still samples only: a moving obstacle's or body's keep p_b = 0, and so push with
        // the mirrored p_i term alone (an extrapolated p_b would need the wall's
        // acceleration in its head, Adami et al. 2012, not followed yet).
        a.index.extend((0..b.still() as u32).filter(|&j| w.near[j as usize]));
        // (An extrapolated boundary has no densities: those stay empty.)
        let gather = |to: &mut Vec<f32>, from: &[f32], index: &[u32]| {
            to.clear();
            if !from.is_empty() {
                to.extend(index.iter().map(|&j| from[j as usize]));
            }
        };
        a.x.clear();
        a.x.extend(a.index.iter().map(|&j| b.x[j as usize]));
        gather(&mut a.psi, &b.psi, &a.index);
        gather(&mut a.wall_density, &w.densities.wall_density, &a.index);
        gather(&mut a.rest_density, &w.densities.rest_density, &a.index);
        let n = a.index.len();
        for v in [&mut w.rho_adv, &mut w.a_bb, &mut w.p_now, &mut w.p_next] {
            v.resize(n, 0.0);
        }
        let world = &self.world;
        a.fluid.build(self.exec, &world.grid, &self.fluid_ranges, &self.f.x, &a.x, self.params.kernel.h2(), &self.params.kernel);
    }

    /// Density of the particles in the grid; the flying and lost have none (0).
    fn compute_density(&mut self) -> SumMax {
        let n = self.active;
        self.f.rho[n..].fill(0.0);
        let nb = self.world.with(&self.lists, &[]);
        passes::compute_density(self.exec, &self.params, &nb, &self.f.x[..n], &mut self.f.rho[..n])
    }

    /// Advances one checked time step ([`crate::timestep::take_step`]). On failure the
    /// state is the last good one (that of the last accepted step).
    pub fn step(&mut self) -> Result<StepStats, SimulationFailure> {
        self.step_until(f64::INFINITY)
    }

    /// Advances one checked time step, not past simulated time `t_end`: no step shorter than
    /// half the wanted one, and the last one ends at exactly `t_end`
    /// ([`crate::timestep::plan_step`]). The adaptive step's wanted step does not shrink
    /// with a shortened step.
    pub fn step_until(&mut self, t_end: f64) -> Result<StepStats, SimulationFailure> {
        match timestep::take_step(self, t_end) {
            Ok(result) => result,
            Err(never) => match never {},
        }
    }

    /// One attempt at a step of `dt` ([`Stepper::attempt`]).
    fn attempt_step(&mut self, dt: f32, ends_at: Option<f64>) -> Result<StepStats, SimulationFailure> {
        let start = Instant::now();
        self.timer.start();
        self.params.dt = dt;
        self.world.boundary.set_velocities(dt);
        // Read now: the placement at the step's end zeroes them. A running emitter's speed
        // counts before its water exists.
        let wall_speed = self.world.boundary.moving_speed().max(self.flow.speed_at(self.clock.time));
        let target = self.clock.solver_target;
        let (iterations, solver_error, hit_max) = match self.scene.solver.method {
            Method::Iisph => self.pressure_solve_iisph(),
            Method::Wcsph => {
                let n = self.active;
                passes::compute_pressure_tait(self.exec, &self.params, &self.f.rho[..n], &mut self.f.p[..n]);
                self.timer.lap("compute_pressure_tait");
                (0, 0.0, false)
            }
        };
        let motion = self.integrate();
        self.commit(motion)?;
        self.timer.lap("integrate");
        let step = self.clock.step + 1;
        self.clock.step = step;
        self.clock.time = ends_at.unwrap_or(self.clock.time + dt as f64);
        self.emit();
        self.neighbour_search();
        self.timer.lap("neighbour_lists");
        let err = self.compute_density();
        self.timer.lap("compute_density");
        let measured = err.mean();
        self.clock.solver_target = next_solver_target(self.scene.solver.eta, self.clock.solver_target, solver_error, measured);
        if hit_max {
            log::warn!(
                "step {step}: pressure solve stopped at max_iterations = {} with estimated error {:.4} % above its target {:.4} % \
                 (eta {:.4} %; the target drops below eta while the measured error runs above the estimate)",
                self.scene.solver.max_iterations,
                100.0 * solver_error,
                100.0 * target,
                100.0 * self.scene.solver.eta
            );
        }
        self.clock.last = StepStats {
            step,
            iterations,
            solver_error,
            avg_density_error: measured,
            max_density_error: err.max,
            max_speed: motion.max_speed.max(wall_speed),
            escaped: self.outside,
            breached: self.breached,
            lost: self.lost(),
            drained: self.drained(),
            hit_max_iterations: hit_max,
            physics_ms: start.elapsed().as_secs_f64() * 1e3,
            dt,
            rejected: 0,
            relax: self.params.relax,
        };
        Ok(self.clock.last)
    }

    /// Keeps the current state as the last good one (see [`Good`]).
    fn keep(&mut self) {
        let (f, g) = (&self.f, &mut self.good);
        for (to, from) in [(&mut g.x, &f.x), (&mut g.v, &f.v)] {
            to.resize(from.len(), Vec3::ZERO);
            self.exec.fill(to, |i| from[i]);
        }
        g.p.resize(f.p.len(), 0.0);
        self.exec.fill(&mut g.p, |i| f.p[i]);
        g.id.resize(f.id.len(), 0);
        self.exec.fill(&mut g.id, |i| f.id[i]);
        self.world.boundary.keep_bodies();
    }

    /// Wall-clock ms of each pass of the last step, in step order (`predict_advection`,
    /// `compute_aii`, `pressure_solve` (the whole loop) or `compute_pressure_tait`,
    /// `integrate`, `neighbour_search`, `compute_density`).
    pub fn pass_ms(&self) -> &[(&'static str, f64)] {
        &self.timer.passes
    }

    /// The current stopping target of the pressure loop (see [`ETA_SAFETY`]).
    pub fn solver_target(&self) -> f32 {
        self.clock.solver_target
    }

    /// Advection prediction and the pressure loop. Returns (iterations, error, hit max).
    fn pressure_solve_iisph(&mut self) -> (u32, f32, bool) {
        let n = self.active;
        let exec = self.exec;
        let k = self.params;
        let nb = self.world.with(&self.lists, &self.walls.p);
        let f = &mut self.f;
        let (x, rho) = (&f.x[..n], &f.rho[..n]);
        passes::predict_advection(exec, &k, &nb, x, &f.v[..n], rho, &mut f.v_adv[..n], &mut f.d_ii[..n]);
        self.timer.lap("predict_advection");
        let (v_adv, d_ii) = (&f.v_adv[..n], &f.d_ii[..n]);
        passes::compute_aii(exec, &k, &nb, x, v_adv, rho, d_ii, &mut f.rho_adv[..n], &mut f.a_ii[..n]);
        // Warm start p_i = 0.5 p_i(t - dt).
        let p = &f.p;
        exec.fill(&mut f.p_next[..n], |i| k.warm_start * p[i]);
        std::mem::swap(&mut f.p, &mut f.p_next);
        let w = &mut self.walls;
        let solved = k.boundary_pressure == BoundaryPressure::Solved;
        let extrapolated = k.boundary_pressure == BoundaryPressure::Extrapolated;
        if solved {
            passes::compute_boundary_aii(exec, &k, &w.samples.rows(), x, v_adv, &mut w.rho_adv, &mut w.a_bb);
            // The same warm start; samples the fluid has left go back to 0.
            let (index, p_all) = (&w.samples.index, &w.p);
            exec.fill(&mut w.p_now, |a| k.warm_start * p_all[index[a] as usize]);
            w.p.fill(0.0);
            scatter(&w.samples.index, &w.p_now, &mut w.p);
        } else if extrapolated {
            // The active samples' pressures are extrapolated before they are read; those the
            // fluid has left go back to 0.
            w.p.fill(0.0);
        }
        self.timer.lap("compute_aii");

        let settings = &self.scene.solver;
        let mut iterations = 0;
        let mut error;
        loop {
            if extrapolated {
                w.extrapolate(exec, &k, &f.x[..n], &f.rho[..n], &f.p[..n]);
            }
            let nb = self.world.with(&self.lists, &w.p);
            let (x, rho) = (&f.x[..n], &f.rho[..n]);
            // p / rho^2 in p_next, free until compute_pressure writes it.
            passes::pressure_over_density2(exec, rho, &f.p[..n], &mut f.p_next[..n]);
            passes::compute_sum_dij_pj(exec, &k, &nb, x, &f.p_next[..n], &f.d_ii[..n], &f.p[..n], &mut f.s[..n]);
            let residual = passes::compute_pressure(
                exec,
                &k,
                &nb,
                x,
                rho,
                &f.rho_adv[..n],
                &f.d_ii[..n],
                &f.a_ii[..n],
                &f.s[..n],
                &f.p[..n],
                &mut f.p_next[..n],
            );
            std::mem::swap(&mut f.p, &mut f.p_next);
            error = residual.mean();
            if solved {
                // The stopping rule stays the fluid's: the boundary rows' mean compression was
                // below it on the tanks and dam breaks tried (stopping on the larger of the
                // two changed no iteration count there).
                let rows = w.samples.rows();
                passes::compute_boundary_pressure(exec, &k, &rows, x, &f.s[..n], &w.rho_adv, &w.a_bb, &w.p_now, &mut w.p_next);
                std::mem::swap(&mut w.p_now, &mut w.p_next);
                scatter(&w.samples.index, &w.p_now, &mut w.p);
            }
            iterations += 1;
            if (error <= self.clock.solver_target && iterations >= settings.min_iterations) || iterations >= settings.max_iterations {
                break;
            }
        }
        if extrapolated {
            w.extrapolate(exec, &k, &f.x[..n], &f.rho[..n], &f.p[..n]);
        }
        self.timer.lap("pressure_solve");
        (iterations, error, error > self.clock.solver_target && iterations >= settings.max_iterations)
    }

    /// Writes the new positions to `s` and velocities to `d_ii` (both free now): the
    /// fluid in the grid, then the flying particles ballistically.
    fn integrate(&mut self) -> Motion {
        let (n, m) = (self.active, self.moving);
        let f = &mut self.f;
        // p / rho^2 in p_next, free after the pressure solve.
        passes::pressure_over_density2(self.exec, &f.rho[..n], &f.p[..n], &mut f.p_next[..n]);
        if self.world.boundary.has_bodies() {
            // The fluid's push on the bodies over this step, and their step under it.
            let b = &self.world.boundary;
            let mut forces = vec![[Vec3::ZERO; 2]; b.x.len() - b.still()];
            let (p_rho2, g) = (&f.p_next[..n], &self.world.grid);
            passes::moving_forces(self.exec, &self.params, g, &self.fluid_ranges, &f.x, &f.v[..n], &f.rho[..n], p_rho2, b, &mut forces);
            self.world.boundary.advance_bodies(self.params.dt, &forces);
            self.timer.lap("moving_forces");
        }
        if self.scene.probes.iter().any(|p| p.kind.reads_boundary()) {
            let kept = self.integrated.get_or_insert_with(Integrated::default);
            kept.time = self.clock.time;
            refill(&mut kept.x, &f.x[..n]);
            refill(&mut kept.v, &f.v[..n]);
            refill(&mut kept.rho, &f.rho[..n]);
            refill(&mut kept.p, &f.p[..n]);
        }
        let nb = self.world.with(&self.lists, &self.walls.p);
        let (x, rho, p_rho2) = (&f.x[..n], &f.rho[..n], &f.p_next[..n]);
        let (x_new, v_new) = (&mut f.s[..m], &mut f.d_ii[..m]);
        let (x_new, x_fly) = x_new.split_at_mut(n);
        let (v_new, v_fly) = v_new.split_at_mut(n);
        let fluid = match self.scene.solver.method {
            Method::Iisph => passes::integrate(self.exec, &self.params, &nb, x, &f.v_adv[..n], p_rho2, x_new, v_new),
            Method::Wcsph => passes::integrate_wcsph(self.exec, &self.params, &nb, x, &f.v[..n], rho, p_rho2, x_new, v_new),
        };
        let flying = passes::integrate_ballistic(&self.params, &f.x[n..m], &f.v[n..m], x_fly, v_fly);
        fluid.merge(flying.offset(n as u32))
    }

    /// Accepts the integrated state, or refuses it and keeps the old one.
    fn commit(&mut self, m: Motion) -> Result<(), SimulationFailure> {
        let step = self.clock.step + 1;
        if let Some((i, field)) = m.non_finite {
            // Name the particle the NaN came from when it was already in the state (one
            // step spreads it through a neighbourhood), else the first one it reached.
            let f = &self.f;
            let source = (0..self.moving).find(|&k| !(f.x[k].is_finite() && f.v[k].is_finite()));
            let (i, field) = match source {
                Some(k) => (k as u32, if f.x[k].is_finite() { "velocity" } else { "position" }),
                None => (i, field),
            };
            return Err(SimulationFailure::NonFinite {
                step,
                particle: self.f.id[i as usize],
                field,
                max_speed: self.clock.last.max_speed,
            });
        }
        let fastest = || Ok::<u32, std::convert::Infallible>(self.f.id[m.fastest as usize]);
        if let Ok(Some(failure)) = SimulationFailure::check_motion(step, m.max_speed, self.params.dt, self.params.kernel.h, fastest) {
            return Err(failure);
        }
        let n = self.moving;
        let f = &mut self.f;
        // In parallel: one thread copies ~8 GB/s, 3 ms for 1 M particles.
        let (s, d_ii) = (&f.s, &f.d_ii);
        self.exec.fill2(&mut f.x[..n], &mut f.v[..n], |i| (s[i], d_ii[i]));
        Ok(())
    }

    /// Fluid positions in scene order (index = particle id).
    pub fn positions(&self) -> Vec<Vec3> {
        self.in_scene_order(&self.f.x)
    }

    /// Fluid velocities in scene order.
    pub fn velocities(&self) -> Vec<Vec3> {
        self.in_scene_order(&self.f.v)
    }

    /// Fluid densities in scene order (0 for flying and lost particles: no neighbours).
    pub fn densities(&self) -> Vec<f32> {
        self.in_scene_order(&self.f.rho)
    }

    /// Fluid pressures in scene order.
    pub fn pressures(&self) -> Vec<f32> {
        self.in_scene_order(&self.f.p)
    }

    /// The `wanted` fields in scene order (the others empty).
    pub fn fields_of(&self, wanted: crate::io::Wanted) -> crate::io::Fields {
        crate::io::Fields {
            x: if wanted.x { self.positions() } else { Vec::new() },
            v: if wanted.v { self.velocities() } else { Vec::new() },
            rho: if wanted.rho { self.densities() } else { Vec::new() },
            p: if wanted.p { self.pressures() } else { Vec::new() },
        }
    }

    /// Sets the fluid pressures (scene order, Pa): the warm start of the next step's
    /// pressure solve. Fails on a length mismatch or a negative or non-finite value.
    pub fn set_pressures(&mut self, p: &[f32]) -> Result<(), Error> {
        self.integrated = None;
        if p.len() != self.f.p.len() {
            return Err(Error::Scene(format!("expected {} pressures, got {}", self.f.p.len(), p.len())));
        }
        if let Some(bad) = p.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::Scene(format!("pressures must be finite and non-negative, got {bad}")));
        }
        for (slot, &id) in self.f.p.iter_mut().zip(&self.f.id) {
            *slot = p[id as usize];
        }
        self.keep();
        Ok(())
    }

    /// The whole state, for [`crate::checkpoint`].
    pub fn checkpoint(&self) -> crate::checkpoint::Checkpoint {
        crate::checkpoint::Checkpoint {
            scene: self.scene.clone(),
            step: self.clock.step,
            time: self.clock.time,
            dt: self.clock.dt_next,
            solver_target: self.clock.solver_target,
            id: self.f.id.clone(),
            x: self.f.x.clone(),
            v: self.f.v.clone(),
            p: self.f.p.clone(),
            bodies: self.world.boundary.save_bodies(),
            last_dt: self.clock.last.dt,
            last_relax: self.clock.last.relax,
        }
    }

    /// Continues a run from a checkpoint: bitwise the state the checkpointed run had (the
    /// particles keep their internal order, so every later step sums in the same order).
    pub fn from_checkpoint(ck: crate::checkpoint::Checkpoint, exec: Exec) -> Result<Self, Error> {
        let mut s = Self::new(ck.scene, exec)?;
        let n = s.f.x.len();
        if ck.id.len() != n {
            return Err(Error::Scene(format!("the checkpoint holds {} particles but its scene makes {n}", ck.id.len())));
        }
        s.f.id = ck.id;
        s.f.x = ck.x;
        s.f.v = ck.v;
        s.f.p = ck.p;
        s.world.boundary.load_bodies(&ck.bodies);
        s.born = s.flow.born(ck.time);
        s.clock = Clock { step: ck.step, time: ck.time, dt_next: ck.dt, solver_target: ck.solver_target, ..Default::default() };
        s.clock.last.step = ck.step;
        (s.clock.last.dt, s.clock.last.relax) = (ck.last_dt, ck.last_relax);
        s.settle();
        s.keep();
        Ok(s)
    }

    /// Replaces the fluid positions and velocities (scene order, as [`Self::positions`]
    /// returns them), then sorts and recomputes the density as a new step would; the
    /// pressures stay as the warm start. Fails on a length mismatch or a non-finite value.
    /// The rows of the emitters' unborn (ids from [`Self::born_count`] on) are not read.
    pub fn set_state(&mut self, x: &[Vec3], v: &[Vec3]) -> Result<(), Error> {
        self.integrated = None;
        let n = self.f.x.len();
        check_state(&self.world.grid, n, self.born, x, v)?;
        let f = &mut self.f;
        // The unborn (ids from `born` on) stay parked.
        for k in 0..self.born {
            let id = f.id[k] as usize;
            f.x[k] = x[id];
            f.v[k] = v[id];
        }
        self.settle();
        self.keep();
        Ok(())
    }

    /// Replaces the fluid velocities alone (scene order): no particle moves, so nothing is
    /// sorted or recomputed; the next step starts from them. Fails on a length mismatch or
    /// a non-finite value.
    pub fn set_velocities(&mut self, v: &[Vec3]) -> Result<(), Error> {
        self.integrated = None;
        check_velocities(self.f.v.len(), v)?;
        let f = &mut self.f;
        for (k, &id) in f.id.iter().enumerate() {
            f.v[k] = v[id as usize];
        }
        self.keep();
        Ok(())
    }

    /// The neighbour search and density of a state set from outside (new, checkpoint,
    /// `set_state`), and the measured statistics of `last` from them.
    fn settle(&mut self) {
        self.neighbour_search();
        let err = self.compute_density();
        let (lost, drained) = (self.lost(), self.drained());
        let last = &mut self.clock.last;
        last.avg_density_error = err.mean();
        last.max_density_error = err.max;
        last.escaped = self.outside;
        last.breached = self.breached;
        last.lost = lost;
        last.drained = drained;
    }

    /// Fault injection, for testing that failures are caught: sets the velocity of the
    /// particle with scene-order index `id` to NaN (no-op for an unknown id).
    #[doc(hidden)]
    pub fn inject_nan_velocity(&mut self, id: u32) {
        if let Some(k) = self.f.id.iter().position(|&i| i == id) {
            self.f.v[k] = Vec3::NAN;
        }
    }

    /// The probes' values for the current state ([`crate::probes::Probes::sample`]).
    pub fn sample_probes(&self, probes: &crate::probes::Probes) -> Vec<f64> {
        let mut f = self.fields_of(crate::io::Wanted::ALL);
        // The particles in the simulation (born, neither lost nor drained), as the CLI's.
        f.keep(&self.flow.live(self.born, self.world.grid.origin.y, &f.x));
        probes.sample(&crate::probes::State {
            time: self.clock.time,
            x: &f.x,
            v: &f.v,
            rho: &f.rho,
            p: &f.p,
            boundary_p: &self.walls.p,
            integrated: self.integrated(),
        })
    }

    /// The fluid in the grid as the last step computed its forces: positions, velocities
    /// and densities before that step's integration, with the pressures it integrated
    /// (kept only where the scene has force or pressure probes, which read these:
    /// after the step the particles have moved, and with a solved boundary pressure the
    /// forces at the new positions were 1.1 % short of the weight the step's own forces
    /// carried, `tests/walls.rs`). None before the first step and after a state is set.
    pub fn integrated(&self) -> Option<crate::probes::Integrated<'_>> {
        self.integrated.as_ref().map(|k| crate::probes::Integrated { time: k.time, x: &k.x, v: &k.v, rho: &k.rho, p: &k.p })
    }

    /// Each boundary particle's own pressure (Pa, in the order of [`Self::boundary`]);
    /// empty for a mirrored boundary, whose particles have none of their own.
    pub fn boundary_pressures(&self) -> &[f32] {
        &self.walls.p
    }

    /// The rigid bodies now (`crate::bodies`), in obstacle order; none without any.
    pub fn bodies(&self) -> Vec<crate::bodies::BodyState> {
        self.world.boundary.body_states()
    }

    /// Starts the bodies' mean force ([`crate::bodies::BodyState::mean`]) over again.
    pub fn mark_bodies(&mut self) {
        self.world.boundary.mark_bodies();
    }

    /// Each rigid body's pose now (obstacle index, pose).
    pub fn body_poses(&self) -> Vec<(usize, crate::scene::Pose)> {
        self.world.boundary.body_poses()
    }

    /// Boundary particle positions (key order) and their psi = rho0 V_b.
    pub fn boundary(&self) -> (&[Vec3], &[f32]) {
        (&self.world.boundary.x, &self.world.boundary.psi)
    }

    fn in_scene_order<T: Copy + Default>(&self, a: &[T]) -> Vec<T> {
        let mut out = vec![T::default(); a.len()];
        for (value, &id) in a.iter().zip(&self.f.id) {
            out[id as usize] = *value;
        }
        out
    }

    /// The state hash of [`crate::io::state_hash`].
    pub fn state_hash(&self) -> String {
        crate::io::state_hash(&self.positions(), &self.velocities())
    }

    /// Bytes of every allocation the solver owns (particle arrays, boundary, grid tables
    /// and cell ranges).
    pub fn memory_bytes(&self) -> usize {
        self.memory_by_array().iter().map(|(_, b)| b).sum()
    }

    /// The bytes of [`Simulation::memory_bytes`] array by array (capacities, not lengths).
    pub fn memory_by_array(&self) -> Vec<(&'static str, usize)> {
        fn held<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let (f, w) = (&self.f, &self.world);
        vec![
            ("x", held(&f.x)),
            ("v", held(&f.v)),
            ("d_ii", held(&f.d_ii)),
            ("s", held(&f.s)),
            ("v_adv", held(&f.v_adv)),
            ("p", held(&f.p)),
            ("p_next", held(&f.p_next)),
            ("id", held(&f.id)),
            ("rho", held(&f.rho)),
            ("a_ii", held(&f.a_ii)),
            ("rho_adv", held(&f.rho_adv)),
            ("kept_state", held(&self.good.x) + held(&self.good.v) + held(&self.good.p) + held(&self.good.id)),
            ("fluid_lists", self.lists.fluid.memory_bytes()),
            ("boundary_lists", self.lists.boundary.memory_bytes()),
            ("fluid_ranges", self.fluid_ranges.memory_bytes()),
            ("boundary_ranges", w.boundary.ranges.memory_bytes()),
            ("boundary_x", held(&w.boundary.x)),
            ("boundary_psi", held(&w.boundary.psi)),
            ("boundary_friction", held(&w.boundary.friction)),
            ("boundary_pressure_rows", {
                let (b, a) = (&self.walls, &self.walls.samples);
                let floats = [&b.p, &b.densities.wall_density, &b.densities.rest_density, &b.rho_adv, &b.a_bb, &b.p_now, &b.p_next];
                let active = [&a.psi, &a.wall_density, &a.rest_density];
                held(&b.near)
                    + held(&a.index)
                    + held(&a.x)
                    + a.fluid.memory_bytes()
                    + floats.iter().chain(&active).map(|v| held(v)).sum::<usize>()
            }),
            ("grid_spread", w.grid.spread.iter().map(held).sum()),
        ]
    }
}

impl Stepper for Simulation {
    type Error = std::convert::Infallible;

    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn clock(&mut self) -> &mut Clock {
        &mut self.clock
    }

    fn attempt(&mut self, step: Planned) -> Result<Result<StepStats, SimulationFailure>, Self::Error> {
        self.params.relax = step.relax;
        self.params.warm_start = step.warm;
        Ok(self.attempt_step(step.dt, step.ends_at))
    }

    /// The copy of the accepted state is the checks' only cost: it is timed as the pass
    /// `keep_state` and counted in the step's `physics_ms`.
    fn accept(&mut self) -> Result<(), Self::Error> {
        let start = Instant::now();
        self.keep();
        let ms = start.elapsed().as_secs_f64() * 1e3;
        self.timer.passes.push(("keep_state", ms));
        self.clock.last.physics_ms += ms;
        Ok(())
    }

    /// The kept arrays back, then the search and density of `settle`: the kept state is
    /// key-sorted, so the stable sort leaves its order and the sums are those it had.
    fn rewind(&mut self) -> Result<(), Self::Error> {
        let (f, g) = (&mut self.f, &self.good);
        for (to, from) in [(&mut f.x, &g.x), (&mut f.v, &g.v)] {
            self.exec.fill(to, |i| from[i]);
        }
        self.exec.fill(&mut f.p, |i| g.p[i]);
        self.exec.fill(&mut f.id, |i| g.id[i]);
        self.world.boundary.restore_bodies();
        // The clock is the kept state's (take_step): its search puts the moving obstacles
        // back where they were, and the emitters' born count is its.
        self.born = self.flow.born(self.clock.time);
        self.settle();
        Ok(())
    }

    fn fastest_particle(&self) -> Result<u32, Self::Error> {
        let v = &self.f.v;
        let k = (0..v.len()).fold(0, |best, k| if v[k].length_squared() > v[best].length_squared() { k } else { best });
        Ok(self.f.id.get(k).copied().unwrap_or(0))
    }

    fn densest_particle(&self) -> Result<u32, Self::Error> {
        let rho = &self.f.rho;
        let k = (0..rho.len()).fold(0, |best, k| if rho[k] > rho[best] { k } else { best });
        Ok(self.f.id.get(k).copied().unwrap_or(0))
    }

    fn breached_particle(&self) -> Result<u32, Self::Error> {
        let k = self.f.x.iter().position(|&p| self.world.breach.holds(p)).unwrap_or(0);
        Ok(self.f.id.get(k).copied().unwrap_or(0))
    }

    fn first_emitted(&self) -> Option<u32> {
        (!self.flow.emitters.is_empty()).then_some(self.flow.initial as u32)
    }
}
