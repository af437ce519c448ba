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
//!   `F_b = m psi_b p_i / rho_i^2 gradW_ib` (Akinci et al. 2012's mirrored pressure, as the
//!   solver integrates it), so at rest the floor carries the weight of the water above it.
//!   In 2D forces and areas are per metre of depth; the value is Pa either way.
//! - `front` along an axis: the leading edge of the fluid body, plus half a spacing. In the
//!   particles' projection on the axis, the body is what is reached from the rearmost
//!   particle without a gap wider than one support radius h, and beyond such gaps of at
//!   most 4 h every segment that holds at least 1 % of the particles (a slug cut off
//!   after an impact is still the body; a droplet ahead of it is not); its leading edge is
//!   the foremost particle with at least 4 particles within h / 2 of it along the axis (a
//!   chain of 2-4 particles sliding single file ahead of the water is not the front).

use crate::kernel::CubicSpline;
use crate::passes::Boundary;
use crate::scene::{ProbeKind, Scene};
use crate::Exec;
use glam::Vec3;

/// A probe ready to sample.
#[derive(Clone, Debug)]
enum Gauge {
    Level { x: f32, z: f32 },
    Pressure { normal: Vec3, area: f32, boundary: Vec<(Vec3, f32)> },
    Front { axis: usize },
}

/// The probes of a scene, with what they need of it (the kernel, the floor, the boundary
/// particles behind each pressure sensor).
#[derive(Clone, Debug)]
pub struct Probes {
    names: Vec<String>,
    gauges: Vec<Gauge>,
    interval: Vec<Option<f64>>,
    kernel: CubicSpline,
    volume: f32,
    mass: f32,
    spacing: f32,
    floor: f32,
    planar: bool,
}

impl Probes {
    /// The probes of `scene` (validated: every pressure probe lies on a face). Builds the
    /// boundary once if a pressure probe needs it.
    pub fn new(scene: &Scene) -> Self {
        let sim = &scene.simulation;
        let (min, _) = scene.domain_box();
        let mut boundary = None;
        let gauges = scene
            .probes
            .iter()
            .map(|p| match p.kind {
                ProbeKind::Level => {
                    let q = scene.probe_position(p);
                    Gauge::Level { x: q.x, z: q.z }
                }
                ProbeKind::Front => Gauge::Front { axis: p.axis_index() },
                ProbeKind::Pressure => {
                    let b = boundary.get_or_insert_with(|| {
                        let grid = scene.grid_geometry().expect("a validated scene has a grid");
                        Boundary::new(Exec::Seq, scene, &grid, scene.build().boundary_x)
                    });
                    let face = scene.probe_face(p).expect("a validated pressure probe lies on a face");
                    let patch: Vec<(Vec3, f32)> =
                        b.x.iter().zip(&b.psi).filter(|(x, _)| face.covers(**x)).map(|(x, psi)| (*x, *psi)).collect();
                    // The face the patch stands for: a spacing (2D, per metre of depth) or
                    // a spacing squared per particle of its first layer.
                    let columns = patch.iter().filter(|(x, _)| face.first_layer(*x)).count();
                    let area = columns as f32 * sim.spacing.powi(sim.dimensions as i32 - 1);
                    Gauge::Pressure { normal: face.normal, area, boundary: patch }
                }
            })
            .collect();
        Probes {
            names: scene.probes.iter().map(|p| p.name.clone()).collect(),
            gauges,
            interval: scene.probes.iter().map(|p| p.interval).collect(),
            kernel: scene.kernel(),
            volume: scene.particle_mass() / sim.rest_density,
            mass: scene.particle_mass(),
            spacing: sim.spacing,
            floor: min.y + 0.5 * sim.spacing,
            planar: scene.is_planar(),
        }
    }

    /// The probe names, in scene order (the columns of `probes.csv` after `time`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Which probes read the pressure (in scene order): before the first step no pressure
    /// has been solved (the state's pressures are all 0), so these have no value there.
    pub fn reads_pressure(&self) -> Vec<bool> {
        self.gauges.iter().map(|g| matches!(g, Gauge::Pressure { .. })).collect()
    }

    /// Every probe's value for the state `x` (positions), `rho` and `p` (densities and
    /// pressures), all in one order: metres for level and front, Pa for pressure.
    pub fn sample(&self, x: &[Vec3], rho: &[f32], p: &[f32]) -> Vec<f64> {
        self.gauges
            .iter()
            .map(|g| match g {
                Gauge::Level { x: gx, z: gz } => self.level(x, *gx, *gz),
                Gauge::Pressure { normal, area, boundary } => self.pressure(x, rho, p, *normal, *area, boundary),
                Gauge::Front { axis } => self.front(x, *axis),
            })
            .collect()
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

    fn pressure(&self, x: &[Vec3], rho: &[f32], p: &[f32], normal: Vec3, area: f32, patch: &[(Vec3, f32)]) -> f64 {
        let k = &self.kernel;
        // The fluid within reach of the patch, then every pair with it.
        let (lo, hi) = patch.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), (b, _)| (lo.min(*b), hi.max(*b)));
        let near = |q: Vec3| q.cmpgt(lo - k.h).all() && q.cmplt(hi + k.h).all();
        let mut force = 0.0f64;
        for (i, xi) in x.iter().enumerate().filter(|(_, q)| near(**q)) {
            let pi_rho2 = p[i] / (rho[i] * rho[i]);
            if pi_rho2 == 0.0 {
                continue;
            }
            for (b, psi) in patch {
                let g = k.grad_w(*xi - *b);
                // F_b . (-n): the push into the wall.
                force -= (self.mass * psi * pi_rho2 * g.dot(normal)) as f64;
            }
        }
        force / area as f64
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
