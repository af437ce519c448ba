//! Time steps that hold, on every backend: the plan of the next step (frame ends reached
//! without slivers), the adaptive controller, and the guarded step that checks every step
//! it takes and retakes the ones that fail.
//!
//! Every backend steps through [`take_step`], which owns the rules; a backend only says how
//! to attempt one step, how to keep the state it accepted and how to go back to it
//! ([`Stepper`]). The rules:
//!
//! - **The plan** ([`plan_step`]): the step the controller wants, except near the end of a
//!   frame: when a full step would leave less than half a step, what is left is spread
//!   over the last two steps in equal parts. No step is
//!   shorter than half the wanted one (a frame end is never reached by a sliver: a step of
//!   1e-7 s removes the existing compression within it, and the particles fly), and the
//!   clock lands on the frame end exactly. An adaptive step reaches a frame end within 15 %
//!   of the wanted step in one step instead ([`stretched`]).
//! - **The controller** ([`adapt_time_step`]): CFL on the largest speed plus
//!   SPlisHSPlasH's iteration feedback, in `[min_time_step, max_time_step]`.
//! - **The check** ([`Limits::judge`]): an IISPH step whose *measured* mean compression is
//!   above [`REJECT_DENSITY`] times eta, or any step that moved its fastest particle more
//!   than [`MAX_MOVE`] spacings (half the walls' thickness where that is less), or that put
//!   fluid into the core of a wall or the floor ([`crate::scene::BreachZone`]: it would
//!   leak through), or whose largest speed is above
//!   the scene's speed limit ([`Scene::speed_limit`], a net for garbage velocities), is
//!   rejected: the state before it is restored and the step retaken with half
//!   the time step, up to `simulation.max_retakes` ([`MAX_RETAKES`]) times and not below
//!   [`Limits::min_dt`]; then the
//!   run fails ([`SimulationFailure::Rejected`]) with the last good state kept. A
//!   non-finite state is not retaken (no step size cures a NaN already in the state): it
//!   fails at once, the last good state kept.
//! - A fixed step whose largest move passes [`CFL_WARNING`] spacings gets one warning.
//!
//! The checks use numbers every step computes anyway (the measured density error, the
//! largest speed); what they cost is the copy of the accepted state (x, v, p and the
//! order: 32 bytes per particle on the CPU, 36 on the GPU, in device memory).

use crate::scene::{Method, Scene};
pub use crate::scene::{MAX_RETAKES, SPEED_LIMIT_FACTOR};
use crate::SimulationFailure;

/// The pressure loop stops when the solver's *estimated* average compression is under a
/// target below eta. The estimate is a linearisation of the density sum, and the
/// compression measured at the new positions runs higher: by up to 10 % on `breaking_dam`
/// at the thesis's time step and 20 % in the hydrostatic tank. So the target follows the
/// last step's measured-to-estimated ratio, `target = ETA_SAFETY * eta / max(1, ratio)`,
/// which keeps the *measured* mean under eta (the tests check the measured value).
pub const ETA_SAFETY: f32 = 0.9;

/// Bounds of the measured-to-estimated ratio the target follows.
const RATIO_RANGE: (f32, f32) = (1.0, 2.0);

/// The next step's stopping target (see [`ETA_SAFETY`]) after a step whose pressure solve
/// estimated the mean compression `estimated` and whose density pass measured `measured`;
/// `previous` where the step estimated none (WCSPH, or nothing compressed). Every backend
/// calls this (the GPU after reading its step's statistics).
pub fn next_solver_target(eta: f32, previous: f32, estimated: f32, measured: f32) -> f32 {
    if estimated > 0.0 {
        ETA_SAFETY * eta / (measured / estimated).clamp(RATIO_RANGE.0, RATIO_RANGE.1)
    } else {
        previous
    }
}

/// A step whose measured mean compression is above this many times eta is retaken.
pub const REJECT_DENSITY: f32 = 2.0;

/// A fixed time step warns once when a step moves the fastest particle more than this
/// many spacings (the adaptive step's default CFL is 0.2).
pub const CFL_WARNING: f32 = 0.5;

/// A step that moves the fastest particle more than this many spacings is retaken (half
/// the support radius: the neighbour search still follows it, but the step is far past
/// any CFL bound; a shorter step always cures it, unlike a speed limit).
pub const MAX_MOVE: f32 = 1.0;

/// Statistics of one time step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Steps completed, this one included.
    pub step: u64,
    /// Pressure iterations (0 for WCSPH).
    pub iterations: u32,
    /// The solver's own estimate of the average compression at its last iteration.
    /// It stops below a target under eta, see [`crate::sim::ETA_SAFETY`].
    pub solver_error: f32,
    /// Measured: mean over active fluid particles of max(rho / rho0 - 1, 0), at the new
    /// positions.
    pub avg_density_error: f32,
    /// Measured: the largest max(rho / rho0 - 1, 0).
    pub max_density_error: f32,
    /// Largest particle speed after the step, m/s.
    pub max_speed: f32,
    /// Fluid particles outside the box (the domain up to the wall tops) after the step:
    /// flying or splashing over the walls. They come back or are lost.
    pub escaped: u32,
    /// Fluid particles removed for good so far: fallen below the floor outside the walls.
    pub lost: u32,
    /// Fluid particles in the core of a wall or the floor after the step
    /// ([`crate::scene::BreachZone`]): through it, or on their way. A step that raises it
    /// is retaken, so an accepted step has none (unless `simulation.check_steps` is off or
    /// a state set from outside put them there).
    pub breached: u32,
    /// Fluid particles removed by the drains so far (`[[drain]]`).
    pub drained: u32,
    /// The pressure solve stopped at max_iterations without reaching eta.
    pub hit_max_iterations: bool,
    /// Wall-clock time of the step, ms.
    pub physics_ms: f64,
    /// The step's time step, s (varies with `simulation.adaptive_time_step`, a frame's last
    /// step or two may be shorter to end it on time, and a retaken step is halved).
    pub dt: f32,
    /// Attempts of this step that were rejected and retaken with half the time step
    /// (this module).
    pub rejected: u32,
    /// The fraction of the existing compression the step removed ([`Planned::relax`]; 0
    /// before the first step).
    pub relax: f32,
}

/// A step at least this fraction of the wanted one removes all the existing compression
/// ([`Planned::relax`] = 1): every step [`plan_step`] makes to end a frame (at least half
/// the wanted step, which may grow by 1.1 before the frame's last one: 0.5 / 1.1). A
/// sliver (the last step of an end time off the step grid) and a retaken step are
/// relaxed, `dt / wanted`: a step retaken at half its length that had to remove all the
/// compression, four times the pressure in half the time, failed the 3D tank of
/// `iisph validate --cases hydrostatic` with the solved boundary at its 25th step after
/// four retakes (it ran with 0.999). Until 2026-12-24 this was 0.999, and a frame split in two halves
/// removed only half its compression each. The full step after them then needed 40-100
/// iterations, shrank the wanted step and split the next frame again: a limit cycle that
/// kept a 3D tank at rest at 0.134 m/s rms on adaptive steps with frames as long as the
/// largest step (0.044 on its fixed step, and now on the adaptive one;
/// `examples/settle`, VALIDATION.md section 2b).
const FULL_STEP: f32 = 0.45;

/// Relative slack within which a step that would end at a frame's end is taken as it is
/// (the clock then set to the frame's end exactly): float sums of equal steps do not add up
/// exactly.
const SNAP: f64 = 1e-6;

/// The step to take from `time` when the controller wants `dt`, not past `t_end`, and never
/// shorter than `min_dt` where more than one step is left: `(dt, None)` while a full step
/// leaves at least half a step; when it would leave less, the last two steps share what is
/// left equally (`(left / 2, None)`), or, when that would be shorter than `min_dt`, one
/// step takes it all; the last step is `(left, Some(t_end))`, the clock then set to `t_end` exactly (`dt` itself when
/// it ends there within a millionth, so that equal fixed steps stay bitwise equal). So a
/// step is never shorter than half the wanted one, except where the whole interval left
/// from `time` is (a frame shorter than half a step: the scene's frame rules prevent it,
/// see [`Scene::frame_count`]).
pub fn plan_step(dt: f32, time: f64, t_end: f64, min_dt: f32) -> (f32, Option<f64>) {
    let (left, d) = (t_end - time, dt as f64);
    if left <= d * (1.0 + SNAP) {
        let last = if left >= d * (1.0 - SNAP) { dt } else { (left as f32).max(f32::MIN_POSITIVE) };
        return (last, Some(t_end));
    }
    // A full step now leaves at least half a step for the last one: take it (so an end
    // time off the step grid ends as it always did, with one shorter last step).
    let rest = left - d;
    if rest >= 0.5 * d && rest >= min_dt as f64 {
        return (dt, None);
    }
    let half = 0.5 * left;
    if half < min_dt as f64 {
        return (left as f32, Some(t_end));
    }
    (half as f32, None)
}

/// An adaptive step may grow by up to this factor (and to `max_time_step`) to reach the
/// end of a frame in one step ([`stretched`]).
pub const STRETCH: f32 = 1.15;

/// On adaptive steps, the one step to `t_end` from `time` where what is left is more
/// than the wanted step `dt` but at most [`STRETCH`] times it (and `max_time_step`):
/// `(left, Some(t_end))`. [`plan_step`] would split it into two halves, and on frames as
/// long as the largest step every iteration feedback's 0.9 did: two half steps, each
/// removing all the compression (four times the pressure), then a full one started from
/// their pressure. That kept a 2D tank at rest on fine extrapolated walls restless at
/// 0.45 m/s rms over 2-3 s (0.042 now), the default 2D tank at 0.081 (0.062) and the 3D
/// one at 0.0445 over 2-4 s (0.0434; `examples/settle`). The CFL bound is the controller's
/// choice, not a limit: a stretched step moves the fastest particle at most 0.23 spacings
/// at the default cfl, and the step checks judge it as any other.
pub fn stretched(scene: &Scene, dt: f32, time: f64, t_end: f64) -> Option<(f32, Option<f64>)> {
    if !scene.simulation.adaptive_time_step {
        return None;
    }
    let left = t_end - time;
    let most = (STRETCH * dt).min(scene.max_time_step()) as f64 * (1.0 + SNAP);
    (left > dt as f64 * (1.0 + SNAP) && left <= most).then_some((left as f32, Some(t_end)))
}

/// The adaptive time step (`simulation.adaptive_time_step`), after SPlisHSPlasH: the CFL
/// bound `cfl * spacing / v` on the last step's largest speed (plus, for WCSPH, the speed
/// of sound), and the pressure solver's iteration feedback: the previous step times 0.9
/// when it needed more than 10 iterations, times 1.1 below 5 or when it stopped at
/// `solver.min_iterations` (so that a floor of 5 or more, which SPlisHSPlasH's rule would
/// never let grow the step again, does not ratchet it down); the smaller of the two,
/// clamped to `[min_time_step, max_time_step]`.
pub fn adapt_time_step(scene: &Scene, dt: f32, max_speed: f32, iterations: u32) -> f32 {
    let sim = &scene.simulation;
    let sound = if scene.solver.method == Method::Wcsph { scene.speed_of_sound() } else { 0.0 };
    let cfl = sim.cfl * sim.spacing / (max_speed + sound).max(1e-6);
    let at_floor = iterations <= scene.solver.min_iterations;
    let feedback = match (scene.solver.method, iterations) {
        (Method::Iisph, i) if i > 10 && !at_floor => 0.9 * dt,
        (Method::Iisph, i) if i < 5 || at_floor => 1.1 * dt,
        (Method::Iisph, _) => dt,
        (Method::Wcsph, _) => scene.max_time_step(),
    };
    feedback.min(cfl).clamp(sim.min_time_step, scene.max_time_step())
}

/// The time step the controller wants after a step with statistics `st` taken when it
/// wanted `wanted`: [`adapt_time_step`] with the adaptive step, else
/// `simulation.time_step`. Computed at the end of a step, so that a checkpoint holds it and
/// a resumed run is bitwise the same.
pub fn next_time_step(scene: &Scene, wanted: f32, st: &StepStats) -> f32 {
    if scene.simulation.adaptive_time_step {
        adapt_time_step(scene, wanted, st.max_speed, st.iterations)
    } else {
        scene.simulation.time_step
    }
}

/// The scalar state a step changes, kept by every backend and restored with its arrays
/// when a step is retaken.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Clock {
    /// Steps completed.
    pub step: u64,
    /// Simulated time, s (the sum of the steps taken, frame ends set exactly).
    pub time: f64,
    /// The step the controller wants next (the adaptive step's state).
    pub dt_next: f32,
    /// The pressure loop's stopping target for the next step
    /// ([`crate::sim::next_solver_target`]).
    pub solver_target: f32,
    /// Statistics of the last step (of the initial state before the first).
    pub last: StepStats,
    /// The fixed step's CFL warning was given.
    pub cfl_warned: bool,
}

/// A step to attempt, as [`take_step`] planned it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Planned {
    /// Its length, s.
    pub dt: f32,
    /// The time it ends at exactly (the clock set to it), when it ends a frame.
    pub ends_at: Option<f64>,
    /// The fraction of the existing compression the step's pressure solve removes:
    /// `dt / wanted`, 1 for a step within 0.1 % of the wanted length
    /// ([`crate::passes::Params::relax`]).
    pub relax: f32,
    /// The fraction of the last accepted step's pressure the solve starts from:
    /// `solver.warm_start`, scaled down after a sliver ([`warm_start`]).
    pub warm: f32,
}

/// The warm start of a step of `dt` after an accepted one of `last` s that removed the
/// fraction `relax` of the compression (0: no step yet). A step's pressure is `relax C /
/// last^2` for the compression `C` it removes, so the one this step needs is that times
/// `f = last^2 / (relax dt^2)`. A sliver's (a step of 1e-8 s asked for by `step_until`, or a
/// step retaken twice) is thousands of times a full step's, and started from as it is it
/// threw the next step's particles at 40-80 m/s on every scene tried: after a step with
/// `relax` under 1/2, shorter than any the planner makes for a frame's end
/// ([`plan_step`]), `solver.warm_start` is scaled by `f` (at most 1).
/// Every other step keeps the warm start as it is, as SPlisHSPlasH's do, so a run without
/// slivers computes what it did before the rule.
pub fn warm_start(scene: &Scene, last: f32, relax: f32, dt: f32) -> f32 {
    let w = scene.solver.warm_start;
    if relax > 0.0 && relax < 0.5 {
        w * (last * last / (relax * dt * dt)).min(1.0)
    } else {
        w
    }
}

/// What a backend does for [`take_step`].
pub trait Stepper {
    /// Errors of the backend itself (a lost GPU), not of the simulation.
    type Error;

    fn scene(&self) -> &Scene;

    fn clock(&mut self) -> &mut Clock;

    /// Attempts the step `step`; on success the state has advanced and the clock with it
    /// (`step + 1`, `time` to `ends_at` or `time + dt`, `last`, `solver_target`; not
    /// `dt_next`, which [`take_step`] sets). A step the motion checks refuse (a non-finite
    /// state, a move of more than the support radius) is `Ok(Err(failure))`; the state is
    /// then undefined until [`Stepper::rewind`].
    fn attempt(&mut self, step: Planned) -> Result<Result<StepStats, SimulationFailure>, Self::Error>;

    /// Keeps the current state (positions, velocities, pressures, particle order) as the
    /// one [`Stepper::rewind`] goes back to.
    fn accept(&mut self) -> Result<(), Self::Error>;

    /// Restores the state [`Stepper::accept`] kept and recomputes what follows from it
    /// (neighbourhoods, densities, the moving obstacles' placement at the clock's time);
    /// [`take_step`] calls it with the clock already back at that state's, and restores
    /// the clock again after it.
    fn rewind(&mut self) -> Result<(), Self::Error>;

    /// The fluid particle (scene order) with the largest speed in the current state.
    fn fastest_particle(&self) -> Result<u32, Self::Error>;

    /// The fluid particle (scene order) with the largest density in the current state.
    fn densest_particle(&self) -> Result<u32, Self::Error>;

    /// A fluid particle (scene order) in the walls' cores in the current state
    /// ([`crate::scene::BreachZone`]), 0 if none.
    fn breached_particle(&self) -> Result<u32, Self::Error>;

    /// The first id the emitters give (`scene::Flow::initial`), None without emitters: a
    /// failure at a particle from it on names the emitter as the likely cause.
    fn first_emitted(&self) -> Option<u32> {
        None
    }
}

/// Why a step was rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum Rejection {
    /// The measured mean compression above the limit.
    Density { measured: f32, limit: f32 },
    /// The largest speed above the scene's speed limit.
    Speed { speed: f32, limit: f32 },
    /// The fastest particle moved more than `limit` spacings ([`Limits::max_move`]).
    Move { speed: f32, spacings: f32, limit: f32 },
    /// Fluid particles reached the core of a wall ([`crate::scene::BreachZone`]).
    Breach { count: u32, speed: f32 },
    /// A particle moved more than the support radius.
    Motion(SimulationFailure),
}

impl Rejection {
    /// One line for the failure message.
    fn describe(&self) -> String {
        match self {
            Rejection::Density { measured, limit } => {
                format!("the measured mean compression {:.3} % is above {REJECT_DENSITY} eta = {:.3} %", 100.0 * measured, 100.0 * limit)
            }
            Rejection::Speed { speed, limit } => {
                format!(
                    "the largest speed {speed:.2} m/s (of the fluid or a moving wall) is above the scene's speed limit {limit:.2} m/s \
                     (simulation.speed_limit)"
                )
            }
            Rejection::Move { speed, spacings, limit } => {
                format!("the fastest particle or moving wall ({speed:.2} m/s) moved {spacings:.2} spacings in the step, more than {limit}")
            }
            Rejection::Breach { count, speed } => {
                format!(
                    "{count} fluid particle(s) went into the core of a wall or the floor, a quarter of its thickness from every \
                     face (the fastest of all the fluid at {speed:.2} m/s): the wall does not hold this flow (a shorter time \
                     step, or thicker walls, domain.wall_layers)"
                )
            }
            Rejection::Motion(SimulationFailure::BlowUp { distance, support, speed, .. }) => {
                format!("a particle moved {distance:.4} m in one step, more than the support radius {support:.4} m ({speed:.2} m/s)")
            }
            Rejection::Motion(f) => f.to_string(),
        }
    }
}

/// The bounds a step is judged by, from the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Measured mean compression above which an IISPH step is rejected (None: WCSPH,
    /// whose compression eta does not bound).
    pub density: Option<f32>,
    /// Largest speed, m/s ([`Scene::speed_limit`]).
    pub speed: f32,
    /// The particle spacing, m.
    pub spacing: f32,
    /// The most spacings a step may move the fastest particle: [`MAX_MOVE`], or half the
    /// walls' thickness (`domain.wall_layers` spacings) where that is less, so that no
    /// particle crosses the walls' cores ([`crate::scene::BreachZone`], half the thickness
    /// wide) within one step, unseen.
    pub max_move: f32,
    /// No step, planned or retaken, is shorter (`min_time_step`, and at most a
    /// sixteenth of a fixed `time_step`).
    pub min_dt: f32,
    /// Retakes of a step before the run fails (`simulation.max_retakes`).
    pub retakes: u32,
    /// A step that puts more fluid into the walls' cores than there was is rejected.
    pub breach: bool,
}

impl Limits {
    pub fn of(scene: &Scene) -> Self {
        let sim = &scene.simulation;
        let min_dt = if sim.adaptive_time_step { sim.min_time_step } else { sim.min_time_step.min(sim.time_step / 16.0) };
        if !sim.check_steps {
            // Only the failures no step survives, and no retake.
            return Self {
                density: None,
                speed: f32::INFINITY,
                spacing: f32::INFINITY,
                max_move: MAX_MOVE,
                min_dt,
                retakes: 0,
                breach: false,
            };
        }
        let density = (scene.solver.method == Method::Iisph).then_some(REJECT_DENSITY * scene.solver.eta);
        let max_move = MAX_MOVE.min(0.5 * scene.domain.wall_layers as f32);
        Self { density, speed: scene.speed_limit(), spacing: sim.spacing, max_move, min_dt, retakes: sim.max_retakes, breach: true }
    }

    /// Why the step with statistics `st`, taken from a state with `breached` particles in
    /// the walls' cores, must be retaken, or None.
    pub fn judge(&self, st: &StepStats, breached: u32) -> Option<Rejection> {
        // NaN fails too (a NaN speed is caught before, as a non-finite state).
        if st.max_speed > self.speed || st.max_speed.is_nan() {
            return Some(Rejection::Speed { speed: st.max_speed, limit: self.speed });
        }
        let spacings = st.max_speed * st.dt / self.spacing;
        if spacings > self.max_move {
            return Some(Rejection::Move { speed: st.max_speed, spacings, limit: self.max_move });
        }
        if self.breach && st.breached > breached {
            return Some(Rejection::Breach { count: st.breached, speed: st.max_speed });
        }
        match self.density {
            Some(limit) if st.avg_density_error > limit || st.avg_density_error.is_nan() => {
                Some(Rejection::Density { measured: st.avg_density_error, limit })
            }
            _ => None,
        }
    }
}

/// One checked step not past `t_end` (see the module's rules): the step planned from the
/// wanted one, attempted, judged, and retaken with half the step while it is rejected. On
/// success the returned statistics count the retakes ([`StepStats::rejected`]); on a
/// failure (`Ok(Err(..))`) the state and clock are those of the last accepted step.
pub fn take_step<S: Stepper>(s: &mut S, t_end: f64) -> Result<Result<StepStats, SimulationFailure>, S::Error> {
    let before = *s.clock();
    let limits = Limits::of(s.scene());
    let mut wanted = before.dt_next;
    let mut rejected = 0;
    loop {
        let (dt, ends_at) = match stretched(s.scene(), wanted, before.time, t_end) {
            Some(step) if rejected == 0 => step,
            _ => plan_step(wanted, before.time, t_end, limits.min_dt),
        };
        // A step of at least FULL_STEP of the wanted one removes all the compression, unless
        // it is a retake.
        let relax = if rejected == 0 && dt >= FULL_STEP * before.dt_next { 1.0 } else { dt / before.dt_next };
        let warm = warm_start(s.scene(), before.last.dt, before.last.relax, dt);
        let attempt = match s.attempt(Planned { dt, ends_at, relax, warm }) {
            Ok(a) => a,
            Err(e) => {
                // A backend error (a lost GPU): the clock as it was, the state unknown.
                *s.clock() = before;
                return Err(e);
            }
        };
        let rejection = match attempt {
            Err(failure @ SimulationFailure::NonFinite { .. }) => {
                rewind_to(s, before)?;
                return Ok(Err(failure));
            }
            Err(failure) => Rejection::Motion(failure),
            Ok(st) => match limits.judge(&st, before.last.breached) {
                None => {
                    s.accept()?;
                    let warn = !before.cfl_warned && fixed_step_too_large(s.scene(), &st);
                    let next = next_time_step(s.scene(), wanted, &st);
                    let clock = s.clock();
                    clock.last.rejected = rejected;
                    clock.dt_next = next;
                    clock.cfl_warned |= warn;
                    return Ok(Ok(clock.last));
                }
                Some(r) => r,
            },
        };
        rejected += 1;
        let retake = 0.5 * dt;
        if rejected > limits.retakes || retake < limits.min_dt {
            let particle = match &rejection {
                Rejection::Density { .. } => s.densest_particle()?,
                Rejection::Speed { .. } | Rejection::Move { .. } => s.fastest_particle()?,
                Rejection::Breach { .. } => s.breached_particle()?,
                Rejection::Motion(SimulationFailure::BlowUp { particle, .. }) => *particle,
                Rejection::Motion(_) => s.fastest_particle()?,
            };
            let mut reason = rejection.describe();
            if matches!(rejection, Rejection::Density { .. }) && s.first_emitted().is_some_and(|first| particle >= first) {
                reason.push_str(
                    " at a particle an emitter placed: has the water covered its nozzle? (a layer placed onto water has no \
                     room: keep the nozzle above the water's reach)",
                );
            }
            rewind_to(s, before)?;
            return Ok(Err(SimulationFailure::Rejected { step: before.step + 1, particle, reason, retakes: rejected - 1, dt }));
        }
        log::debug!("step {}: retaken with dt = {retake:e} s: {}", before.step + 1, rejection.describe());
        rewind_to(s, before)?;
        wanted = retake;
    }
}

/// Goes back to the last accepted state and its clock `before`: the clock first, so that
/// what the rewind recomputes at the clock's time (the moving obstacles) is at that
/// state's, then again, since the rewind's recomputed statistics are not the step's.
fn rewind_to<S: Stepper>(s: &mut S, before: Clock) -> Result<(), S::Error> {
    *s.clock() = before;
    s.rewind()?;
    *s.clock() = before;
    Ok(())
}

/// Warns when a fixed step moved the fastest particle more than [`CFL_WARNING`]
/// spacings; true when it did ([`Clock::cfl_warned`] keeps it to once a run).
fn fixed_step_too_large(scene: &Scene, st: &StepStats) -> bool {
    let sim = &scene.simulation;
    let cfl = st.max_speed * st.dt / sim.spacing;
    let too_large = !sim.adaptive_time_step && cfl > CFL_WARNING;
    if too_large {
        log::warn!(
            "step {}: the fixed time step {} s moved the fastest particle ({:.2} m/s) {cfl:.2} spacings, more than {CFL_WARNING}: \
             too large for this flow (the steps are still checked; simulation.adaptive_time_step = true adapts it)",
            st.step,
            sim.time_step,
            st.max_speed
        );
    }
    too_large
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steps planned to a frame end: the clock lands on it, no step is shorter than half
    /// the wanted one, and equal fixed steps stay the wanted step bit for bit.
    #[test]
    fn plans_reach_the_end_without_slivers() {
        for (dt, t0, t_end) in
            [(1e-3f32, 0.0, 0.2000001), (1e-3, 0.0, 0.2), (3.5e-3, 0.1, 0.1175), (1e-3, 0.0, 1.9999e-3), (0.01, 0.0, 0.0151)]
        {
            let (mut t, mut steps) = (t0, Vec::new());
            loop {
                let (step, ends) = plan_step(dt, t, t_end, 1e-6);
                steps.push(step);
                t = ends.unwrap_or(t + step as f64);
                if ends.is_some() {
                    break;
                }
                assert!(steps.len() < 1_000_000);
            }
            assert_eq!(t, t_end);
            let shortest = steps.iter().cloned().fold(f32::INFINITY, f32::min);
            assert!(shortest >= 0.5 * dt * (1.0 - 1e-6), "dt {dt} to {t_end}: a step of {shortest}");
            assert!(steps.iter().all(|&s| s <= dt), "dt {dt} to {t_end}: {steps:?}");
            let n = steps.len();
            let equal_tail = steps[..n.saturating_sub(2)].iter().all(|&s| s == dt);
            assert!(equal_tail, "dt {dt} to {t_end}: only the last two steps may differ from the wanted one");
        }
        // The bitwise case: 5 equal steps of 3.5 ms end a 17.5 ms frame at the wanted step.
        let (mut t, dt) = (0.0f64, 3.5e-3f32);
        for k in 0..5 {
            let (step, ends) = plan_step(dt, t, 5.0 * dt as f64, 1e-4);
            assert_eq!(step, dt, "step {k}");
            t = ends.unwrap_or(t + step as f64);
        }
        assert_eq!(t, 5.0 * dt as f64);
    }

    /// The iteration feedback: more than 10 iterations shrink the step, fewer than 5 grow
    /// it, and so does a solve that stopped at `solver.min_iterations`, even one of 5 or
    /// more (which would otherwise never grow the step back after a shrink).
    #[test]
    fn iteration_feedback_grows_the_step_at_the_iteration_floor() {
        let mut scene = Scene::load("hydrostatic_2d", &[]).unwrap();
        scene.simulation.adaptive_time_step = true;
        scene.simulation.max_time_step = Some(0.01);
        let dt = 2e-3;
        let after = |scene: &Scene, iterations| adapt_time_step(scene, dt, 0.0, iterations) / dt;
        assert!((after(&scene, 12) - 0.9).abs() < 1e-6);
        assert!((after(&scene, 7) - 1.0).abs() < 1e-6);
        assert!((after(&scene, 3) - 1.1).abs() < 1e-6);
        scene.solver.min_iterations = 6;
        assert!((after(&scene, 6) - 1.1).abs() < 1e-6, "a solve stopped at its floor of 6 grows the step");
        assert!((after(&scene, 7) - 1.0).abs() < 1e-6);
        scene.solver.min_iterations = 12;
        assert!((after(&scene, 12) - 1.1).abs() < 1e-6, "at a floor above 10 the step grows, not shrinks");
        assert!((after(&scene, 13) - 0.9).abs() < 1e-6);
    }

    /// A step that puts water into the walls' cores is rejected, one that leaves
    /// what a state set from outside had there is not; a step may move the fastest
    /// particle no more than half the walls' thickness where that is under a spacing.
    #[test]
    fn a_step_into_a_walls_core_is_rejected() {
        let scene = Scene::load("hydrostatic_2d", &[]).unwrap();
        let limits = Limits::of(&scene);
        let st = StepStats { breached: 3, dt: 1e-3, ..Default::default() };
        assert!(matches!(limits.judge(&st, 2), Some(Rejection::Breach { count: 3, .. })));
        assert_eq!(limits.judge(&st, 3), None);
        let thin = Scene::load("hydrostatic_2d", &[("domain.wall_layers".into(), "1".into())]).unwrap();
        let fast = StepStats { max_speed: 0.6 * scene.simulation.spacing / 1e-3, dt: 1e-3, ..Default::default() };
        assert_eq!(limits.judge(&fast, 0), None, "0.6 spacings through two-layer walls");
        assert!(matches!(Limits::of(&thin).judge(&fast, 0), Some(Rejection::Move { limit: 0.5, .. })));
        // The zone: the core of the left and right walls and the floor (two spacings thick:
        // half a spacing in from each face and the top).
        let (z, s) = (scene.breach_zone(), scene.simulation.spacing);
        let at = |x: f32, y: f32| z.holds(glam::Vec3::new(x, y, 0.0));
        assert!(at(-0.6 * s, 0.5) && at(-1.4 * s, 0.5) && at(0.5, -0.6 * s) && at(1.0 + 1.4 * s, 0.5));
        assert!(!at(-0.4 * s, 0.5) && !at(0.5, -0.4 * s) && !at(-1.6 * s, 0.5) && !at(-s, 1.5));
        assert!(!at(-s, 1.4 - 0.4 * s) && at(-s, 1.4 - 0.6 * s), "under the wall top");
    }

    /// An adaptive step stretches by up to 15 % (and to max_time_step) to end a frame in
    /// one step; a fixed one never does.
    #[test]
    fn an_adaptive_step_stretches_to_a_near_frame_end() {
        let mut scene = Scene::load("hydrostatic_2d", &[]).unwrap();
        assert_eq!(stretched(&scene, 2.7e-3, 0.0, 3e-3), None, "fixed steps");
        scene.simulation.adaptive_time_step = true;
        assert_eq!(stretched(&scene, 2.7e-3, 0.0, 3e-3), Some((3e-3, Some(3e-3))));
        assert_eq!(stretched(&scene, 2.5e-3, 0.0, 3e-3), None, "20 % is too far");
        assert_eq!(stretched(&scene, 3e-3, 0.0, 3e-3), None, "the wanted step ends it: plan_step's");
        scene.simulation.max_time_step = Some(2.9e-3);
        assert_eq!(stretched(&scene, 2.7e-3, 0.0, 3e-3), None, "past max_time_step");
    }

    /// Two steps that would share what is left below min_dt become one.
    #[test]
    fn the_last_two_steps_never_go_below_min_dt() {
        let (step, ends) = plan_step(1e-4, 0.0, 1.5e-4, 1e-4);
        assert_eq!((step, ends), (1.5e-4, Some(1.5e-4)));
    }
}
