//! Water in and out: `[[emitter]]` adds layers of fluid at a rectangle or disc on a plane,
//! `[[drain]]` removes the fluid that reaches a box.
//!
//! The particle count is fixed at the start: the *capacity*, the scene's fluid blocks plus
//! every particle the emitters will have delivered by their end. The particles not yet
//! emitted are the *unborn*: they sit at the end of every backend's arrays, parked under
//! the grid, and sort after everything else (`crate::sim::UNBORN_KEY`), so no pass sees
//! them and the sort never moves them. An emitter's layer `k` is due at
//! `start + k spacing / speed`; the layers of all emitters, ordered by due time (then
//! emitter), take the unborn ids in that order, so which particle is which does not
//! depend on the time steps, and the number born by time `t` ([`Flow::born`]) is a
//! function of `t` alone: a retaken step or a resumed checkpoint needs no record of it.
//! A layer is placed where it would be had it left the plane at its due time, at the
//! emitter's speed: `centre + q + speed (t - t_k) direction`, so successive layers stay
//! one spacing apart whatever the step.
//!
//! A drained particle is removed as a lost one is: it stops where it entered the drain,
//! and since it stays inside the box it stays removed (`crate::sim::DRAINED_KEY`).

use super::Scene;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Most drains a scene may have (the GPU's parameters hold their boxes).
pub const MAX_DRAINS: usize = 8;

/// `[[emitter]]`: fluid leaving a rectangle or disc at a speed along its normal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmitterSpec {
    /// The centre of the rectangle or disc, m (scaled with `simulation.scale`).
    pub centre: [f32; 3],
    /// The direction the water leaves in (any length; the emitting plane is normal to it).
    pub direction: [f32; 3],
    /// m/s along `direction`.
    pub speed: f32,
    /// A rectangle's sides, m (built as whole numbers of spacings, with a warning where
    /// that changes them: `Scene::geometry_warnings`): `width` across the direction
    /// (horizontal; along x for a vertical jet), `height` the other way (3D only; a 2D
    /// emitter is a line `width` long). Its layer is the square lattice of the spacing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f32>,
    /// A disc's radius, m (built as a whole number of spacings), instead of `width` and `height`
    /// (in 2D: a line 2 radius long). Its layer is rings half a spacing apart, whose
    /// points cover pi radius^2 to rounding.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f32>,
    /// When the first layer leaves, s.
    #[serde(default)]
    pub start: f64,
    /// When the emitter stops, s; default the run's end (`simulation.end_time`, or the
    /// last frame's end), written into the scene when a simulation starts
    /// ([`Scene::fix_emitter_ends`]), so a resumed run keeps it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
}

/// `[[drain]]`: a box that removes the fluid that enters it (in 2D its z is ignored).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrainSpec {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// One emitter, resolved: its layer's points (offsets from `centre`), its velocity and
/// its layers' times.
#[derive(Clone, Debug)]
pub struct Emitter {
    pub centre: Vec3,
    pub velocity: Vec3,
    pub points: Vec<Vec3>,
    pub start: f64,
    /// Seconds between layers: spacing / speed.
    pub every: f64,
    pub layers: u64,
    pub end: f64,
}

impl Emitter {
    /// The mass it delivers per second, kg/s (2D: per metre of depth): its particles' mass
    /// times their number per second, rho0 A v over the kernel's lattice sum
    /// (`Scene::particle_mass`), with A the lattice's area, `points` spacings^(d-1).
    pub fn mass_rate(&self, scene: &Scene) -> f64 {
        let s = scene.simulation.spacing as f64;
        scene.particle_mass() as f64 * self.points.len() as f64 * self.velocity.length() as f64 / s
    }
}

/// A scene's emitters and drains at run time (empty for a scene with neither).
#[derive(Clone, Debug, Default)]
pub struct Flow {
    pub emitters: Vec<Emitter>,
    /// Drain boxes (min, max); in 2D their z spans everything.
    pub drains: Vec<(Vec3, Vec3)>,
    /// Every layer in emission order: (due time, emitter), and the particles born once it
    /// is out (the initial fluid's count plus all layers up to it).
    layers: Vec<(f64, u32)>,
    born_after: Vec<u64>,
    /// The fluid particles the scene starts with.
    pub initial: u64,
}

impl Flow {
    /// `scene`'s flow (the scene already validated), its fluid arrays built with
    /// `capacity` particles (`Scene::build`: the blocks', then the unborn).
    pub fn of(scene: &Scene, capacity: usize) -> Self {
        let emitters: Vec<Emitter> = (0..scene.emitters.len()).map(|k| scene.emitter(k)).collect();
        let emitted: u64 = emitters.iter().map(|e| e.points.len() as u64 * e.layers).sum();
        let initial = capacity as u64 - emitted;
        let mut layers: Vec<(f64, u32)> = emitters
            .iter()
            .enumerate()
            .flat_map(|(e, em)| (0..em.layers).map(move |k| (em.start + k as f64 * em.every, e as u32)))
            .collect();
        layers.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut total = initial;
        let born_after = layers
            .iter()
            .map(|&(_, e)| {
                total += emitters[e as usize].points.len() as u64;
                total
            })
            .collect();
        Self { drains: scene.drain_boxes(), emitters, layers, born_after, initial }
    }

    /// `scene`'s drains alone (what a picture needs to hide the drained).
    pub fn of_drains(scene: &Scene) -> Self {
        Self { drains: scene.drain_boxes(), ..Self::default() }
    }

    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty() && self.drains.is_empty()
    }

    /// Every particle there will be: the initial fluid and all emitted.
    pub fn capacity(&self) -> u64 {
        self.born_after.last().copied().unwrap_or(self.initial)
    }

    /// Layers due by time `t`.
    fn layers_by(&self, t: f64) -> usize {
        self.layers.partition_point(|&(due, _)| due <= t)
    }

    /// Particles born by time `t` (the initial ones included).
    pub fn born(&self, t: f64) -> usize {
        match self.layers_by(t) {
            0 => self.initial as usize,
            k => self.born_after[k - 1] as usize,
        }
    }

    /// The layers due by time `t` that are not yet out when `born` particles are: at time
    /// `t`, `put(slot, x, v)` for each of their particles, slots (= ids) from `born` up.
    pub fn emit(&self, born: usize, t: f64, mut put: impl FnMut(usize, Vec3, Vec3)) {
        let first = self.born_after.partition_point(|&n| n <= born as u64);
        let last = self.layers_by(t).max(first);
        let mut slot = born;
        for &(due, e) in &self.layers[first..last] {
            let em = &self.emitters[e as usize];
            let travelled = em.velocity * (t - due) as f32;
            for &q in &em.points {
                put(slot, em.centre + q + travelled, em.velocity);
                slot += 1;
            }
        }
    }

    /// The fastest emitter running at time `t`, m/s (0 if none): the step's speed includes
    /// it before its water exists.
    pub fn speed_at(&self, t: f64) -> f32 {
        self.emitters.iter().filter(|e| e.start <= t && t <= e.end).map(|e| e.velocity.length()).fold(0.0, f32::max)
    }

    /// Which of the particles at `x` (scene order) are in the simulation when `born` are
    /// born: born, not below the grid's `bottom` (lost), not in a drain (drained).
    pub fn live(&self, born: usize, bottom: f32, x: &[Vec3]) -> Vec<bool> {
        x.iter().enumerate().map(|(i, p)| i < born && p.y >= bottom && !self.drains(*p)).collect()
    }

    /// Whether `p` is inside a drain.
    pub fn drains(&self, p: Vec3) -> bool {
        self.drains.iter().any(|(lo, hi)| p.cmpge(*lo).all() && p.cmple(*hi).all())
    }
}

/// Where an unborn particle waits: under the grid, below the scene's first emitter.
pub fn parking(scene: &Scene, grid_bottom: f32) -> Vec3 {
    let c = scene.emitters.first().map_or(Vec3::ZERO, |e| Vec3::from(e.centre) * scene.simulation.scale);
    Vec3::new(c.x, grid_bottom - scene.simulation.spacing, if scene.is_planar() { 0.0 } else { c.z })
}

impl Scene {
    /// Writes each emitter's default end, the end of the run it starts in, into the scene,
    /// so that a checkpoint keeps it: a run resumed for longer (`--resume --until`) keeps
    /// the capacity it was built with, and the emitter stops where the first run ended.
    pub fn fix_emitter_ends(&mut self) {
        let end = self.frame_end_time(self.frame_count());
        for e in &mut self.emitters {
            e.end.get_or_insert(end);
        }
    }

    /// Emitter `k` resolved (its keys already checked).
    pub fn emitter(&self, k: usize) -> Emitter {
        let e = &self.emitters[k];
        let (s, scale) = (self.simulation.spacing, self.simulation.scale);
        let d = Vec3::from(e.direction).normalize();
        let (across, other) = self.emitter_axes(d);
        let whole = |len: f32| (len * scale / s).round().max(1.0) as i64;
        let mut points = Vec::new();
        let at = |i: i64, n: i64| (i as f32 + 0.5 - 0.5 * n as f32) * s;
        if let Some(r) = e.radius {
            let m = whole(r);
            if self.is_planar() {
                points.extend((0..2 * m).map(|i| across * at(i, 2 * m)));
            } else {
                // Rings at (k + 1/2) spacings, round(2 pi (k + 1/2)) points each (about a
                // spacing apart): pi m^2 spacings^2 in all, the disc's area (a square
                // lattice cut at the radius is 13 % off at 3 spacings).
                for k in 0..m {
                    let radius = (k as f32 + 0.5) * s;
                    let count = (std::f32::consts::TAU * (k as f32 + 0.5)).round() as i64;
                    let turn = if k % 2 == 1 { 0.5 } else { 0.0 };
                    for i in 0..count {
                        let a = std::f32::consts::TAU * (i as f32 + turn) / count as f32;
                        points.push(radius * (a.cos() * across + a.sin() * other));
                    }
                }
            }
        } else {
            let nu = whole(e.width.unwrap_or(s));
            let nw = if self.is_planar() { 1 } else { whole(e.height.unwrap_or(s)) };
            for j in 0..nw {
                for i in 0..nu {
                    points.push(across * at(i, nu) + if self.is_planar() { Vec3::ZERO } else { other * at(j, nw) });
                }
            }
        }
        let every = s as f64 / e.speed as f64;
        let end = e.end.unwrap_or_else(|| self.frame_end_time(self.frame_count()));
        // Layers whose due time is before the end (a small slack for a whole number).
        let layers = (((end - e.start) / every) - 1e-9).ceil().max(0.0) as u64;
        Emitter { centre: Vec3::from(e.centre) * scale, velocity: d * e.speed, points, start: e.start, every, layers, end }
    }

    /// An emitter's axes across its direction `d`: `width`'s (horizontal: x for a vertical
    /// jet) and `height`'s.
    pub fn emitter_axes(&self, d: Vec3) -> (Vec3, Vec3) {
        if self.is_planar() {
            return (Vec3::new(-d.y, d.x, 0.0), Vec3::Z);
        }
        // Near vertical, x made square to the direction.
        let across = if d.y.abs() > 0.999 { (Vec3::X - Vec3::X.dot(d) * d).normalize() } else { Vec3::Y.cross(d).normalize() };
        (across, d.cross(across))
    }

    /// The drain boxes, scaled (in 2D over every z).
    pub fn drain_boxes(&self) -> Vec<(Vec3, Vec3)> {
        let scale = self.simulation.scale;
        self.drains
            .iter()
            .map(|d| {
                let (mut lo, mut hi) = (Vec3::from(d.min) * scale, Vec3::from(d.max) * scale);
                if self.is_planar() {
                    (lo.z, hi.z) = (-1e30, 1e30);
                }
                (lo, hi)
            })
            .collect()
    }

    /// The particles the emitters deliver over their whole time (saturating).
    pub fn emitted_estimate(&self) -> u64 {
        (0..self.emitters.len()).fold(0u64, |t, k| {
            let e = self.emitter(k);
            t.saturating_add((e.points.len() as u64).saturating_mul(e.layers))
        })
    }

    /// `[[emitter]]` and `[[drain]]`: finite numbers, a direction, a positive speed, one
    /// shape in whole spacings, a time span, the layer inside the domain and outside every
    /// drain; at most [`MAX_DRAINS`] drains, each a box.
    pub(super) fn check_flow(&self) -> Result<(), String> {
        let s = self.simulation.spacing;
        let planar = self.is_planar();
        for (k, e) in self.emitters.iter().enumerate() {
            let name = format!("emitter {k}");
            let d = Vec3::from(e.direction);
            if !(d.is_finite() && d.length() > 1e-6 && Vec3::from(e.centre).is_finite()) {
                return Err(format!("{name}: centre must be finite and direction a non-zero vector"));
            }
            if !(e.speed.is_finite() && e.speed > 0.0) {
                return Err(format!("{name}: speed must be a positive number of m/s, got {}", e.speed));
            }
            match (e.width, e.height, e.radius) {
                (Some(_), Some(_), _) if planar => {
                    return Err(format!("{name}: a 2D emitter is a line: give width (or radius), not height"))
                }
                (w, h, r)
                    if [w.is_some(), h.is_some() || planar, r.is_some()] == [true, true, false]
                        || (w, h, r.is_some()) == (None, None, true) =>
                {
                    for (key, len) in [("width", w), ("height", h), ("radius", r)] {
                        let Some(len) = len else { continue };
                        // Built as the nearest whole number of spacings (geometry_warnings).
                        let n = len * self.simulation.scale / s;
                        if !(n.is_finite() && n.round() >= 1.0) {
                            return Err(format!("{name}: {key} {len} m must be at least half a spacing ({} m)", 0.5 * s));
                        }
                    }
                }
                _ => {
                    let want = if planar { "width (a line) or radius" } else { "width and height (a rectangle) or radius (a disc)" };
                    return Err(format!("{name}: give {want}"));
                }
            }
            let (lo, hi, _) = self.snapped_domain();
            let size = [e.width, e.height, e.radius.map(|r| 2.0 * r)].into_iter().flatten().fold(0.0, f32::max) * self.simulation.scale;
            if size > (hi - lo).max_element() {
                return Err(format!("{name}: {size} m across is larger than the domain"));
            }
            let end = e.end.unwrap_or_else(|| self.frame_end_time(self.frame_count()));
            if !(e.start.is_finite() && e.start >= 0.0 && end.is_finite() && end > e.start) {
                return Err(format!("{name}: needs 0 <= start < end, got start {} and end {end}", e.start));
            }
            if planar && d.z != 0.0 {
                return Err(format!("{name}: a 2D direction lies in the x-y plane"));
            }
            let em = self.emitter(k);
            let half = 0.5 * s;
            let room = |p: Vec3| p.cmpge(lo + half - 1e-4 * s).all() && p.cmple(hi - half + 1e-4 * s).all();
            if let Some(q) = em.points.iter().map(|&q| em.centre + q).find(|&p| !room(p)) {
                return Err(format!(
                    "{name}: its layer reaches {} outside the domain (less half a spacing): move it inside",
                    self.show(&q.to_array())
                ));
            }
            let flow = Flow::of_drains(self);
            let layer: Vec<Vec3> = em.points.iter().map(|&q| em.centre + q).collect();
            if let Some(q) = layer.iter().find(|&&p| flow.drains(p)) {
                return Err(format!("{name}: its layer at {} is inside a drain, which would remove it at once", self.show(&q.to_array())));
            }
            // A layer must leave into air: one placed onto water (a submerged inlet) or into
            // a solid cannot make room for itself, and its first step would fail.
            let half = 0.5 * s;
            for (b, f) in self.fluids.iter().enumerate() {
                let (lo, hi) = self.extent(f.min, f.max);
                if let Some(q) = layer.iter().find(|p| p.cmpge(lo - half).all() && p.cmple(hi + half).all()) {
                    return Err(format!(
                        "{name}: its layer at {} lies in fluid block {b}: an emitter must leave into air (a nozzle under water \
                         pushes its layers into the water, which has no room for them), so move it above the water",
                        self.show(&q.to_array())
                    ));
                }
            }
            for (k, o) in self.obstacles.iter().enumerate() {
                let solid = self.solid(o);
                if let Some(q) = layer.iter().find(|&&p| solid.holds(p, half)) {
                    return Err(format!("{name}: its layer at {} lies in obstacle {k}", self.show(&q.to_array())));
                }
            }
        }
        if self.drains.len() > MAX_DRAINS {
            return Err(format!("{} drains: at most {MAX_DRAINS}", self.drains.len()));
        }
        for (k, d) in self.drains.iter().enumerate() {
            let axes = if planar { 0..2 } else { 0..3 };
            if !(d.min.iter().chain(&d.max).all(|v| v.is_finite())) || axes.clone().any(|a| d.max[a] <= d.min[a]) {
                return Err(format!("drain {k}: max {} must exceed min {} on every axis", self.show(&d.max), self.show(&d.min)));
            }
        }
        Ok(())
    }
}
