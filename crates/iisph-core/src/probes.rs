//! Probes: what a laboratory measures, read off a particle state. A scene's `[[probe]]`
//! sections ([`crate::scene::ProbeSpec`]) become [`Probes`], which any backend samples from
//! its fields in scene order (positions, densities, pressures), so the CPU and the GPU
//! solver report the same quantity by the same code.
//!
//! - `level` at a horizontal position: the water depth above the floor there, the
//!   integral of the fluid's volume fraction `c(y) = sum_j V_j W(|q(y) - x_j|)` (V_j the rest
//!   volume m / rho0, q(y) the vertical line through the gauge) from one support radius
//!   below the floor up to the first height above the floor where `c` falls under 1 %: the
//!   kernel's smoothing of the surface is symmetric and nothing leaks under the floor, so a
//!   column of depth H integrates to H, while spray and airborne sheets above a gap of air
//!   are not counted. A dry floor reads 0.
//! - `pressure` on a wall or obstacle face, averaged over a `size` square (2D: segment)
//!   centred at `position`: the normal force that the fluid's pressure term exerts on the
//!   boundary particles behind that patch, divided by its area. The force on boundary
//!   particle b is the reaction to the term fluid particle i feels from b,
//!   `F_b = m psi_b (p_i / rho_i^2 + p_b / rho0^2) gradW_ib` as the solver integrates it
//!   (p_b = 0 for Akinci et al. 2012's mirrored pressure, whose term is the p_i one; the
//!   solved p_b of Band et al. 2018 or the extrapolated one of Adami et al. 2012 otherwise), so at rest the floor carries the weight of
//!   the water above it. In 2D forces and areas are per metre of depth; the value is Pa
//!   either way.
//! - `force` on a `target` (an obstacle, the floor, a side wall, or the whole domain box):
//!   the sum of those forces over the target's boundary particles, the pressure part and
//!   the wall-friction part apart (the reaction to the boundary viscosity term), and their
//!   torques about the target's centre (`Scene::force_centre`). N and N m; in 2D N/m and
//!   N m/m, forces in x and y and torques about z.
//! - `kinetic`: the fluid's kinetic energy `sum_i m |v_i|^2 / 2`, J (2D: J/m), every
//!   particle counted (flying ones too; the lost are at rest).
//! - `front` along an axis: the leading edge of the fluid body, plus half a spacing. In the
//!   particles' projection on the axis, the body is what is reached from the rearmost
//!   particle without a gap wider than one support radius h, and beyond such gaps of at
//!   most 4 h every segment that holds at least 1 % of the particles (a slug cut off
//!   after an impact is still the body; a droplet ahead of it is not); its leading edge is
//!   the foremost particle with at least 4 particles within h / 2 of it along the axis (a
//!   chain of 2-4 particles sliding single file ahead of the water is not the front).

use crate::kernel::CubicSpline;
use crate::passes::{wall_reaction, Boundary, Params};
use crate::scene::{BoundaryPart, ForceTarget, ProbeKind, Scene};
use crate::Exec;
use glam::{DVec3, IVec3, Vec3};
use std::collections::HashMap;

/// What the probes read of a state: the fluid's positions, velocities, densities and
/// pressures (one order, any), and each boundary particle's solved pressure in the
/// boundary's key-sorted order ([`Boundary`]; empty for a mirrored boundary).
#[derive(Clone, Copy, Debug)]
pub struct State<'a> {
    /// The state's simulated time, s (where the moving obstacles are).
    pub time: f64,
    pub x: &'a [Vec3],
    pub v: &'a [Vec3],
    pub rho: &'a [f32],
    pub p: &'a [f32],
    pub boundary_p: &'a [f32],
    /// Where the force and pressure probes read the fluid, if the backend kept it:
    /// [`crate::Simulation::integrated`]. None: they read `x`, `v`, `rho` and `p`.
    pub integrated: Option<Integrated<'a>>,
}

impl<'a> State<'a> {
    /// The fluid the force and pressure probes read: [`State::integrated`] where the
    /// backend kept it, else the state itself.
    fn forces(&self) -> Integrated<'a> {
        self.integrated.unwrap_or(Integrated { time: self.time, x: self.x, v: self.v, rho: self.rho, p: self.p })
    }
}

/// The fluid as a step computed its forces on the boundary (positions, velocities and
/// densities before its integration, and its pressures; one order, any), and the step's
/// start, where its moving obstacles stood.
#[derive(Clone, Copy, Debug)]
pub struct Integrated<'a> {
    pub time: f64,
    pub x: &'a [Vec3],
    pub v: &'a [Vec3],
    pub rho: &'a [f32],
    pub p: &'a [f32],
}

/// A probe ready to sample.
#[derive(Clone, Debug)]
enum Gauge {
    Level {
        x: f32,
        z: f32,
    },
    /// The boundary particles behind the sensor.
    Pressure {
        normal: Vec3,
        area: f32,
        patch: Patch,
    },
    Front {
        axis: usize,
    },
    /// The boundary particles of the target, and the torque's centre.
    Force {
        patch: Patch,
        centre: Vec3,
    },
    /// A moving obstacle's force: its particles where its path has them at the sample's
    /// time, and the torque's centre as built (moved with the obstacle).
    MovingForce {
        obstacle: usize,
        centre: Vec3,
        path: crate::scene::Path,
    },
    Kinetic,
}

/// The boundary particles a pressure or force probe sums over, found once: their indices
/// into the boundary, the same binned by cells of a support radius, and the box (widened
/// by a support radius) outside which no fluid particle reaches them.
#[derive(Clone, Debug)]
struct Patch {
    members: Vec<u32>,
    cells: HashMap<IVec3, Vec<usize>>,
    lo: Vec3,
    hi: Vec3,
}

impl Patch {
    /// The particles of `points` at which `keep` holds.
    fn new(points: &[Vec3], h: f32, keep: impl Fn(Vec3) -> bool) -> Self {
        let members: Vec<u32> = (0..points.len() as u32).filter(|&k| keep(points[k as usize])).collect();
        let mut cells: HashMap<IVec3, Vec<usize>> = HashMap::new();
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for (slot, &m) in members.iter().enumerate() {
            let x = points[m as usize];
            cells.entry(cell_of(x, h)).or_default().push(slot);
            (lo, hi) = (lo.min(x), hi.max(x));
        }
        Patch { members, cells, lo: lo - Vec3::splat(h), hi: hi + Vec3::splat(h) }
    }
}

/// The cell of a support radius `h` that holds `x`.
fn cell_of(x: Vec3, h: f32) -> IVec3 {
    (x / h).floor().as_ivec3()
}

/// The probes of a scene, with what they need of it (the kernel, the floor, the boundary
/// particles behind each pressure sensor or force target).
#[derive(Clone, Debug)]
pub struct Probes {
    /// The `probes.csv` columns, and the interval of each (a force probe has several
    /// columns, sampled together).
    names: Vec<String>,
    interval: Vec<Option<f64>>,
    /// Whether each column reads the pressure ([`Probes::reads_pressure`]).
    pressure_columns: Vec<bool>,
    /// Whether each column is a mean over its interval ([`Probes::averaged`]).
    averaged_columns: Vec<bool>,
    gauges: Vec<Gauge>,
    /// Each gauge's column count and whether it averages.
    gauge_columns: Vec<(usize, bool)>,
    /// The force probes whose region (`min`, `max`) holds none of their target's boundary
    /// particles ([`Probes::empty_regions`]).
    empty: Vec<String>,
    kernel: CubicSpline,
    /// The solver's constants (the pair forces are its terms' reactions).
    params: Params,
    volume: f32,
    mass: f32,
    rest_density: f32,
    spacing: f32,
    floor: f32,
    planar: bool,
    /// Built once if a pressure or force probe needs it.
    boundary: Option<Boundary>,
    /// The moving obstacles' particles, if a force probe is on one.
    moving: Option<crate::passes::MovingBoundary>,
}

/// The boundary particles a force sums over: positions, psi, friction, their own
/// pressures (empty: mirrored) and velocities (none: at rest).
struct Walls<'a> {
    x: &'a [Vec3],
    psi: &'a [f32],
    friction: &'a [f32],
    p: &'a [f32],
    v: Option<&'a [Vec3]>,
}

impl Probes {
    /// The probes of `scene` (validated: every pressure probe lies on a face, every force
    /// probe names a target). Builds the boundary once if a probe needs it.
    pub fn new(scene: &Scene) -> Self {
        let sim = &scene.simulation;
        let (min, _) = scene.domain_box();
        let needs_boundary = scene.probes.iter().any(|p| p.kind.reads_boundary());
        let moving_target = |p: &crate::scene::ProbeSpec| {
            p.kind == ProbeKind::Force
                && matches!(scene.force_target(p), Ok(ForceTarget::Part(BoundaryPart::Obstacle(k))) if scene.obstacles[k].motion.is_some())
        };
        let (boundary, moving) = if needs_boundary {
            let grid = scene.grid_geometry().expect("a validated scene has a grid");
            let setup = scene.build();
            let moving =
                scene.probes.iter().any(moving_target).then(|| Boundary::of_setup(Exec::Seq, scene, &grid, &setup).moving).flatten();
            (Some(Boundary::new(Exec::Seq, scene, &grid, setup.boundary_x)), moving)
        } else {
            (None, None)
        };
        let h = scene.support_radius();
        let patch = |keep: &dyn Fn(Vec3) -> bool| Patch::new(&boundary.as_ref().expect("built for this probe").x, h, keep);
        let gauges: Vec<Gauge> = scene
            .probes
            .iter()
            .map(|p| match p.kind {
                ProbeKind::Level => {
                    let q = scene.probe_position(p);
                    Gauge::Level { x: q.x, z: q.z }
                }
                ProbeKind::Front => Gauge::Front { axis: p.axis_index() },
                ProbeKind::Kinetic => Gauge::Kinetic,
                ProbeKind::Pressure => {
                    let face = scene.probe_face(p).expect("a validated pressure probe lies on a face");
                    let patch = patch(&|x| face.covers(x));
                    // The face the patch stands for: what each particle of its first layer
                    // stands for, times their count. The first layer is the shallowest
                    // one behind the face and the next lies a pitch deeper: half a spacing
                    // behind a wall's face, but a box whose size is not a whole number of
                    // spacings has its far face's layer up to a spacing deep.
                    let b = boundary.as_ref().expect("built for this probe");
                    let depths: Vec<f32> = patch.members.iter().map(|&k| face.behind(b.x[k as usize])).collect();
                    let first = depths.iter().copied().fold(f32::INFINITY, f32::min);
                    let columns = depths.iter().filter(|&&d| d < first + 0.5 * face.pitch()).count();
                    let area = columns as f32 * face.face_per_particle();
                    Gauge::Pressure { normal: face.normal, area, patch }
                }
                ProbeKind::Force => {
                    let target = scene.force_target(p).expect("a validated force probe names a target");
                    let centre = scene.force_centre(target);
                    match target {
                        ForceTarget::Part(BoundaryPart::Obstacle(k)) if moving_target(p) => {
                            Gauge::MovingForce { obstacle: k, centre, path: scene.path_of(k).expect("it moves") }
                        }
                        _ => {
                            let (scale, planar) = (sim.scale, scene.is_planar());
                            let keep = |x: Vec3| target.holds(scene.boundary_part(x)) && p.region_holds(x, scale, planar);
                            Gauge::Force { patch: patch(&keep), centre }
                        }
                    }
                }
            })
            .collect();
        let empty: Vec<String> = scene
            .probes
            .iter()
            .zip(&gauges)
            .filter(|(p, g)| p.min.is_some() && matches!(g, Gauge::Force { patch, .. } if patch.members.is_empty()))
            .map(|(p, _)| p.name.clone())
            .collect();
        let (mut names, mut interval, mut pressure_columns, mut averaged_columns) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut gauge_columns = Vec::new();
        for p in &scene.probes {
            let columns = scene.probe_columns(p);
            interval.extend(columns.iter().map(|_| p.interval));
            pressure_columns.extend(columns.iter().map(|_| matches!(p.kind, ProbeKind::Pressure | ProbeKind::Force)));
            averaged_columns.extend(columns.iter().map(|_| p.averages()));
            gauge_columns.push((columns.len(), p.averages()));
            names.extend(columns);
        }
        Probes {
            names,
            interval,
            pressure_columns,
            averaged_columns,
            gauges,
            gauge_columns,
            empty,
            kernel: scene.kernel(),
            volume: scene.particle_mass() / sim.rest_density,
            mass: scene.particle_mass(),
            rest_density: sim.rest_density,
            params: Params::from_scene(scene),
            spacing: sim.spacing,
            floor: min.y + 0.5 * sim.spacing,
            planar: scene.is_planar(),
            boundary,
            moving,
        }
    }

    /// The `probes.csv` columns after `time`, in scene order (a force probe's components
    /// one after another, `Scene::probe_columns`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Which columns read the pressure: before the first step no pressure has been solved
    /// (the state's pressures are all 0), so these have no value there.
    pub fn reads_pressure(&self) -> Vec<bool> {
        self.pressure_columns.clone()
    }

    /// The force probes whose region holds none of their target's boundary particles
    /// (they would read 0): `iisph run` refuses them.
    pub fn empty_regions(&self) -> &[String] {
        &self.empty
    }

    /// Which columns are means over their interval (`average`, [`ProbeSpec::averages`]):
    /// these take [`Probes::sample_averaged`] after every step, into an [`Average`].
    pub fn averaged(&self) -> &[bool] {
        &self.averaged_columns
    }

    /// Every column's value for `state`: metres for level and front, Pa for pressure, N
    /// and N m for force (2D: per metre of depth).
    pub fn sample(&self, state: &State) -> Vec<f64> {
        self.sample_gauges(state, |_| true)
    }

    /// The averaged columns' values for `state`, NaN in the others (which are not
    /// computed: a front probe sorts the particles).
    pub fn sample_averaged(&self, state: &State) -> Vec<f64> {
        self.sample_gauges(state, |averages| averages)
    }

    /// The other columns' values for `state`, NaN in the averaged ones (whose samples are
    /// their [`Average`]s, already summed over the step that ends the frame).
    pub fn sample_instant(&self, state: &State) -> Vec<f64> {
        self.sample_gauges(state, |averages| !averages)
    }

    /// The values of the gauges for which `wanted(averages)` holds, NaN for the others.
    fn sample_gauges(&self, state: &State, wanted: impl Fn(bool) -> bool) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.names.len());
        for (g, &(columns, averages)) in self.gauges.iter().zip(&self.gauge_columns) {
            if !wanted(averages) {
                out.extend(std::iter::repeat_n(f64::NAN, columns));
                continue;
            }
            match g {
                Gauge::Level { x: gx, z: gz } => out.push(self.level(state.x, *gx, *gz)),
                Gauge::Front { axis } => out.push(self.front(state.x, *axis)),
                Gauge::Kinetic => out.push(0.5 * self.mass as f64 * state.v.iter().map(|v| v.as_dvec3().length_squared()).sum::<f64>()),
                Gauge::Pressure { normal, area, patch } => {
                    let push: f64 =
                        self.boundary_forces(state, patch, &self.still(state)).iter().map(|(p, _)| -p.dot(normal.as_dvec3())).sum();
                    out.push(push / *area as f64);
                }
                Gauge::Force { patch, centre } => self.force(state, patch, &self.still(state), *centre, &mut out),
                Gauge::MovingForce { obstacle, centre, path } => {
                    let mv = self.moving.as_ref().expect("built for this probe");
                    let own: Vec<_> = mv.at(state.forces().time).into_iter().filter(|m| m.obstacle == *obstacle).collect();
                    let x: Vec<Vec3> = own.iter().map(|m| m.x).collect();
                    let (psi, friction): (Vec<f32>, Vec<f32>) = own.iter().map(|m| (m.psi, m.friction)).unzip();
                    let v: Vec<Vec3> = own.iter().map(|m| m.v).collect();
                    // A moving obstacle's boundary is mirrored: no pressures of its own.
                    let walls = Walls { x: &x, psi: &psi, friction: &friction, p: &[], v: Some(&v) };
                    let patch = Patch::new(&x, self.kernel.h, |_| true);
                    self.force(state, &patch, &walls, path.pose(state.time).apply(*centre), &mut out);
                }
            }
        }
        out
    }

    /// The still boundary the probes read, with `state`'s boundary pressures.
    fn still<'a>(&'a self, state: &State<'a>) -> Walls<'a> {
        let b = self.boundary.as_ref().expect("built for this probe");
        Walls { x: &b.x, psi: &b.psi, friction: &b.friction, p: state.boundary_p, v: None }
    }

    /// A force probe's columns: the force on `patch` of `b`, pressure and friction apart,
    /// and their torques about `centre`.
    fn force(&self, state: &State, patch: &Patch, b: &Walls, centre: Vec3, out: &mut Vec<f64>) {
        let (mut fp, mut ff, mut tp, mut tf) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
        for (&k, (p, f)) in patch.members.iter().zip(self.boundary_forces(state, patch, b)) {
            let arm = (b.x[k as usize] - centre).as_dvec3();
            fp += p;
            ff += f;
            tp += arm.cross(p);
            tf += arm.cross(f);
        }
        if self.planar {
            out.extend([fp.x, fp.y, ff.x, ff.y, tp.z, tf.z]);
        } else {
            out.extend(fp.to_array().into_iter().chain(ff.to_array()).chain(tp.to_array()).chain(tf.to_array()));
        }
    }

    /// The force the fluid exerts on each of the boundary particles of `patch`, pressure
    /// and friction apart: the reactions to the terms the solver gives the fluid,
    /// `passes::wall_reaction` (p_b = 0 for a mirrored boundary, whose term is the p_i
    /// one; the friction of the velocity relative to a moving wall's). Particles without a
    /// density (flying, lost) exert none.
    fn boundary_forces(&self, st: &State, patch: &Patch, b: &Walls) -> Vec<(DVec3, DVec3)> {
        let k = &self.kernel;
        let inv_rho0_2 = 1.0 / (self.rest_density * self.rest_density);
        let mut forces = vec![(DVec3::ZERO, DVec3::ZERO); patch.members.len()];
        let st = st.forces();
        for i in 0..st.x.len() {
            let (xi, rho) = (st.x[i], st.rho[i]);
            if rho.is_nan() || rho <= 0.0 || !(xi.cmpge(patch.lo).all() && xi.cmple(patch.hi).all()) {
                continue;
            }
            let pi_rho2 = st.p[i] / (rho * rho);
            let c = cell_of(xi, k.h);
            let near = (0..27).filter_map(|n| patch.cells.get(&(c + IVec3::new(n % 3 - 1, n / 3 % 3 - 1, n / 9 - 1))));
            for &slot in near.flatten() {
                let m = patch.members[slot] as usize;
                let r = xi - b.x[m];
                if r.length_squared() >= k.h2() {
                    continue;
                }
                let pb = b.p.get(m).map_or(0.0, |p| p * inv_rho0_2);
                let vi = b.v.map_or(st.v[i], |v| st.v[i] - v[m]);
                let (p, f) = wall_reaction(&self.params, b.psi[m], b.friction[m], pi_rho2 + pb, rho, vi, r, k.grad_w(r));
                forces[slot].0 += p.as_dvec3();
                forces[slot].1 += f.as_dvec3();
            }
        }
        forces
    }

    fn level(&self, x: &[Vec3], gx: f32, gz: f32) -> f64 {
        let k = &self.kernel;
        let h = k.h;
        // The particles whose kernel reaches the gauge's vertical line, by height.
        let mut column: Vec<(f32, f32)> = x
            .iter()
            .filter_map(|p| {
                let d2 = (p.x - gx).powi(2) + if self.planar { 0.0 } else { (p.z - gz).powi(2) };
                (d2 < k.h2()).then_some((p.y, d2))
            })
            .collect();
        column.sort_by(|a, b| a.0.total_cmp(&b.0));
        let step = 0.125 * self.spacing;
        let (mut y, mut total, mut first) = (self.floor - h + 0.5 * step, 0.0f64, 0usize);
        loop {
            while first < column.len() && column[first].0 <= y - h {
                first += 1;
            }
            let c: f32 = column[first..]
                .iter()
                .take_while(|(py, _)| *py < y + h)
                .map(|&(py, d2)| self.volume * k.w((d2 + (py - y) * (py - y)).sqrt()))
                .sum();
            if y > self.floor && c < 0.01 {
                return total;
            }
            total += (c * step) as f64;
            y += step;
        }
    }

    /// The front rule (module doc): the particles' coordinates along the axis, sorted, split
    /// into segments at gaps wider than a support radius h; the body is the rearmost
    /// segment and every later one reached across gaps of at most [`FRONT_GAP`] h that
    /// holds at least [`FRONT_SLUG`] of the particles (a slug cut off by a small gap after
    /// an impact); its leading edge is the foremost particle with at least
    /// [`FRONT_LOCAL`] particles, itself included, within half a support radius of it
    /// along the axis (a chain of particles sliding single file ahead of the water is not
    /// the front).
    fn front(&self, x: &[Vec3], axis: usize) -> f64 {
        let mut c: Vec<f32> = x.iter().map(|p| p.to_array()[axis]).filter(|c| c.is_finite()).collect();
        if c.is_empty() {
            return f64::NAN;
        }
        c.sort_by(f32::total_cmp);
        let h = self.kernel.h;
        let mut starts: Vec<usize> = vec![0];
        starts.extend(c.windows(2).enumerate().filter(|(_, w)| w[1] - w[0] > h).map(|(k, _)| k + 1));
        starts.push(c.len());
        let slug = ((FRONT_SLUG * c.len() as f64).ceil() as usize).max(FRONT_LOCAL);
        let mut end = starts[1];
        for seg in starts[1..].windows(2) {
            let (first, next) = (seg[0], seg[1]);
            if c[first] - c[first - 1] > FRONT_GAP * h || next - first < slug {
                break;
            }
            end = next;
        }
        let body = &c[..end];
        // The foremost particle with FRONT_LOCAL particles (itself included) within half a
        // support radius (a spacing) of its coordinate, on either side.
        let local = |k: usize| {
            let (lo, hi) = (body[k] - 0.5 * h, body[k] + 0.5 * h);
            body.partition_point(|&v| v <= hi) - body.partition_point(|&v| v < lo)
        };
        let edge = (0..body.len()).rev().find(|&k| local(k) >= FRONT_LOCAL).map_or(body[body.len() - 1], |k| body[k]);
        (edge + 0.5 * self.spacing) as f64
    }
}

/// The front's leading edge needs this many particles within half a support radius of it.
pub const FRONT_LOCAL: usize = 4;
/// A segment of fluid beyond a gap of at most this many support radii counts as the body
/// when it holds at least [`FRONT_SLUG`] of the particles.
pub const FRONT_GAP: f32 = 4.0;
pub const FRONT_SLUG: f64 = 0.01;

/// The averaged columns' step-length-weighted sums since each one's last sample
/// ([`Probes::averaged`]): `add` after every step, `take` a column when it is sampled.
#[derive(Clone, Debug)]
pub struct Average {
    sum: Vec<f64>,
    time: Vec<f64>,
}

impl Average {
    pub fn new(probes: &Probes) -> Self {
        Average { sum: vec![0.0; probes.names.len()], time: vec![0.0; probes.names.len()] }
    }

    /// Adds a step of `dt` seconds whose end state read `values` (NaN columns are skipped).
    pub fn add(&mut self, values: &[f64], dt: f64) {
        for ((s, t), v) in self.sum.iter_mut().zip(&mut self.time).zip(values) {
            if !v.is_nan() {
                *s += v * dt;
                *t += dt;
            }
        }
    }

    /// Column `c`'s mean since its last `take`, and starts the next interval; None where
    /// no step was added.
    pub fn take(&mut self, c: usize) -> Option<f64> {
        let (s, t) = (std::mem::take(&mut self.sum[c]), std::mem::take(&mut self.time[c]));
        (t > 0.0).then(|| s / t)
    }
}

/// When the probes sample: at frame ends, each probe when its interval has passed since
/// its last sample (every frame without one). The CSV holds every probe's value at each
/// sampled time, with an empty cell for a probe not due.
#[derive(Clone, Debug)]
pub struct Schedule {
    last: Vec<Option<f64>>,
}

impl Schedule {
    pub fn new(probes: &Probes) -> Self {
        Schedule { last: vec![None; probes.names.len()] }
    }

    /// Which probes are due at time `t` (seconds); marks them sampled.
    pub fn due(&mut self, probes: &Probes, t: f64) -> Vec<bool> {
        probes
            .interval
            .iter()
            .zip(&mut self.last)
            .map(|(every, last)| {
                let due = match (every, *last) {
                    (Some(e), Some(l)) => t >= l + e * (1.0 - 1e-9),
                    _ => true,
                };
                if due {
                    *last = Some(t);
                }
                due
            })
            .collect()
    }
}
