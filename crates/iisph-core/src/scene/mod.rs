//! Scenes: the TOML schema (documented in `scenes/README.md`; `schema.rs`), loading with
//! overrides (`load.rs`), validation (`validate.rs`), the particle set-up a scene describes
//! (`build.rs`), and here what the rest of the code asks of a scene.
//!
//! A scene is data: lengths in metres, times in seconds, densities in kg/m^3. Unknown keys
//! are refused, so a typo never silently falls back to a default.

mod body;
mod build;
mod flow;
mod load;
mod mesh;
mod motion;
mod schema;
mod shape;
mod validate;

pub use body::BodySpec;
pub use build::Setup;
pub use flow::{parking, DrainSpec, Emitter, EmitterSpec, Flow, MAX_DRAINS};
pub use load::parse_override;
pub use motion::{Motion, MotionKind, Path, Pose};
pub use schema::*;
pub use shape::Solid;
pub use validate::{available_memory, CPU_BYTES_FIXED, CPU_BYTES_PER_FLUID};

use crate::grid::GridGeometry;
use crate::Error;
use glam::Vec3;

/// A box by its lower and upper corners.
pub type Aabb = (Vec3, Vec3);

impl Scene {
    /// Whether the scene is 2D (`simulation.dimensions = 2`).
    pub fn is_planar(&self) -> bool {
        self.simulation.dimensions == 2
    }

    /// Support radius h in metres.
    pub fn support_radius(&self) -> f32 {
        SUPPORT_PER_SPACING * self.simulation.spacing
    }

    /// The solids a picture shows, as boxes (min, max): the floor slab and the walls around
    /// the domain (wall_layers spacings thick, up to the wall tops; no walls in z in 2D),
    /// and the box obstacles (the curved ones: [`Scene::curved_solids`]). In 2D the boxes
    /// are the particles' plane, one spacing deep.
    pub fn solid_boxes(&self) -> (Vec<Aabb>, Vec<Aabb>) {
        let (lo, hi, _) = self.snapped_domain();
        let t = self.domain.wall_layers as f32 * self.simulation.spacing;
        let (zlo, zhi) = if self.is_planar() { (lo.z, hi.z) } else { (lo.z - t, hi.z + t) };
        let mut walls = vec![
            (Vec3::new(lo.x - t, lo.y - t, zlo), Vec3::new(hi.x + t, lo.y, zhi)),
            (Vec3::new(lo.x - t, lo.y, zlo), Vec3::new(lo.x, hi.y, zhi)),
            (Vec3::new(hi.x, lo.y, zlo), Vec3::new(hi.x + t, hi.y, zhi)),
        ];
        if !self.is_planar() {
            walls.push((Vec3::new(lo.x, lo.y, lo.z - t), Vec3::new(hi.x, hi.y, lo.z)));
            walls.push((Vec3::new(lo.x, lo.y, hi.z), Vec3::new(hi.x, hi.y, hi.z + t)));
        }
        let obstacles = self.obstacles.iter().filter(|o| o.shape.is_box()).map(|o| self.extent(o.min, o.max)).collect();
        (walls, obstacles)
    }

    /// The wall friction (m^2/s) of boundary particle `x`: its obstacle's (the first
    /// whose box holds it), else the domain's.
    pub fn friction_at(&self, x: Vec3) -> f32 {
        match self.boundary_part(x) {
            BoundaryPart::Obstacle(k) => self.obstacles[k].friction,
            _ => self.domain.friction,
        }
    }

    /// What boundary particle `x` belongs to: an obstacle whose box holds it (the first),
    /// else the floor (below the domain's inner floor), else a side wall, x before z (a
    /// vertical corner column counts to its x wall).
    pub fn boundary_part(&self, x: Vec3) -> BoundaryPart {
        let tol = 1e-3 * self.simulation.spacing;
        if let Some(k) = self.obstacles.iter().position(|o| {
            let (lo, hi) = self.extent(o.min, o.max);
            x.cmpge(lo - tol).all() && x.cmple(hi + tol).all()
        }) {
            return BoundaryPart::Obstacle(k);
        }
        let (dmin, dmax, _) = self.snapped_domain();
        if x.y < dmin.y {
            return BoundaryPart::Floor;
        }
        if x.x < dmin.x || x.x > dmax.x {
            return BoundaryPart::Side(0, x.x > dmax.x);
        }
        BoundaryPart::Side(2, x.z > dmax.z)
    }

    /// A force probe's target (its `target` key), or why it names none.
    pub fn force_target(&self, p: &ProbeSpec) -> Result<ForceTarget, String> {
        let t = p.target.as_deref().unwrap_or("");
        let planar = self.is_planar();
        let part = match t {
            "domain" => return Ok(ForceTarget::Domain),
            "floor" => BoundaryPart::Floor,
            "x_min" => BoundaryPart::Side(0, false),
            "x_max" => BoundaryPart::Side(0, true),
            "z_min" if !planar => BoundaryPart::Side(2, false),
            "z_max" if !planar => BoundaryPart::Side(2, true),
            _ => match t.strip_prefix("obstacle.").and_then(|k| k.parse::<usize>().ok()) {
                Some(k) if k < self.obstacles.len() => BoundaryPart::Obstacle(k),
                Some(k) => {
                    return Err(format!(
                        "target `{t}`: the scene has {} obstacles (obstacle.0 is the first), not {}",
                        self.obstacles.len(),
                        k + 1
                    ))
                }
                None => {
                    let walls = if planar { "floor, x_min, x_max" } else { "floor, x_min, x_max, z_min, z_max" };
                    return Err(format!("target must be obstacle.N, domain, {walls}; got `{t}`"));
                }
            },
        };
        Ok(ForceTarget::Part(part))
    }

    /// The point a force probe's torque is taken about: an obstacle's centre, else the
    /// centre of the wall's inner face (the floor's, or a side wall's up to the wall top),
    /// the domain box's centre for `domain`.
    pub fn force_centre(&self, target: ForceTarget) -> Vec3 {
        let (dmin, dmax, _) = self.snapped_domain();
        let mid = 0.5 * (dmin + dmax);
        let planar_z = |v: Vec3| if self.is_planar() { Vec3::new(v.x, v.y, 0.0) } else { v };
        planar_z(match target {
            ForceTarget::Domain => mid,
            ForceTarget::Part(BoundaryPart::Obstacle(k)) => {
                let (lo, hi) = self.extent(self.obstacles[k].min, self.obstacles[k].max);
                0.5 * (lo + hi)
            }
            ForceTarget::Part(BoundaryPart::Floor) => Vec3::new(mid.x, dmin.y, mid.z),
            ForceTarget::Part(BoundaryPart::Side(a, at_max)) => {
                let mut c = mid;
                c[a] = if at_max { dmax[a] } else { dmin[a] };
                c
            }
        })
    }

    /// The `probes.csv` columns of probe `p`: its name, or for a force probe one column per
    /// component, `{name}_pressure_x`, ..., `{name}_friction_x`, ..., then the torques
    /// `{name}_torque_pressure_x`, ... (2D: forces in x and y, torques about z).
    pub fn probe_columns(&self, p: &ProbeSpec) -> Vec<String> {
        if p.kind != ProbeKind::Force {
            return vec![p.name.clone()];
        }
        let (forces, torques): (&[&str], &[&str]) =
            if self.is_planar() { (&["x", "y"], &["z"]) } else { (&["x", "y", "z"], &["x", "y", "z"]) };
        let mut c = Vec::new();
        for part in ["pressure", "friction"] {
            c.extend(forces.iter().map(|a| format!("{}_{part}_{a}", p.name)));
        }
        for part in ["pressure", "friction"] {
            c.extend(torques.iter().map(|a| format!("{}_torque_{part}_{a}", p.name)));
        }
        c
    }

    /// Whether any wall has friction.
    pub fn has_friction(&self) -> bool {
        self.domain.friction > 0.0 || self.obstacles.iter().any(|o| o.friction > 0.0)
    }

    /// A probe's `position`, scaled with the geometry (the origin where it has none).
    pub fn probe_position(&self, p: &ProbeSpec) -> Vec3 {
        self.scaled(p.position.unwrap_or_default())
    }

    /// The wall or obstacle face a pressure probe lies on: the nearest face plane whose
    /// rectangle holds the probe's position, within one spacing of it.
    pub fn probe_face(&self, p: &ProbeSpec) -> Result<Face, String> {
        let s = self.simulation.spacing;
        let q = self.probe_position(p);
        let half = 0.5 * p.size.unwrap_or(0.0) * self.simulation.scale;
        let planar = self.is_planar();
        let depth = self.domain.wall_layers as f32 * s;
        let (dmin, dmax, _) = self.snapped_domain();
        // (point on the plane, normal into the fluid, the face's box, an obstacle's) per
        // candidate face.
        let mut faces: Vec<(Vec3, Vec3, Vec3, Vec3, bool)> = Vec::new();
        let top = Vec3::new(dmax.x, dmax.y, dmax.z);
        faces.push((dmin, Vec3::Y, dmin, Vec3::new(dmax.x, dmin.y, dmax.z), false));
        faces.push((dmin, Vec3::X, dmin, Vec3::new(dmin.x, top.y, dmax.z), false));
        faces.push((dmax, -Vec3::X, Vec3::new(dmax.x, dmin.y, dmin.z), top, false));
        if !planar {
            faces.push((dmin, Vec3::Z, dmin, Vec3::new(dmax.x, top.y, dmin.z), false));
            faces.push((dmax, -Vec3::Z, Vec3::new(dmin.x, dmin.y, dmax.z), top, false));
        }
        // A pressure probe lies on a flat face: a box obstacle's, not a curved one's.
        for o in self.obstacles.iter().filter(|o| o.shape.is_box()) {
            let (lo, hi) = self.extent(o.min, o.max);
            let e = ((hi - lo) / s).round() * s;
            let hi = lo + e;
            for a in 0..if planar { 2 } else { 3 } {
                let n = Vec3::from_array(std::array::from_fn(|k| if k == a { 1.0 } else { 0.0 }));
                let (mut flo, mut fhi) = (lo, hi);
                fhi[a] = lo[a];
                faces.push((lo, -n, flo, fhi, true));
                (flo[a], fhi[a]) = (hi[a], hi[a]);
                faces.push((hi, n, flo, fhi, true));
            }
        }
        let tol = 1e-3 * s;
        let best = faces
            .into_iter()
            .filter(|(_, n, lo, hi, _)| {
                // The position within the face's rectangle (any value along the normal).
                let inside = |a: usize| n[a] != 0.0 || (q[a] >= lo[a] - tol && q[a] <= hi[a] + tol);
                (0..3).all(|a| (planar && a == 2) || inside(a))
            })
            .map(|(o, n, lo, hi, obstacle)| ((q - o).dot(n).abs(), o, n, obstacle.then_some((lo, hi))))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((d, _, n, Some((lo, hi)))) = best {
            // Next to an obstacle's convex edge (one not against the floor or a wall) the
            // fluid fills half a neighbourhood and the mirrored boundary pressure reads
            // about half the true value beside it and negative values on the top: refused.
            let h = self.support_radius();
            let axes = (0..3).filter(|&a| n[a] == 0.0 && !(planar && a == 2));
            for a in axes {
                let (low_free, high_free) = ((lo[a] - dmin[a]).abs() > tol, (dmax[a] - hi[a]).abs() > tol);
                let near_low = low_free && q[a] - half - lo[a] < h - tol;
                let near_high = high_free && hi[a] - (q[a] + half) < h - tol;
                if d <= s && (near_low || near_high) {
                    let edge = if near_low { lo[a] } else { hi[a] };
                    return Err(format!(
                        "its patch reaches within one support radius ({h} m) of an obstacle's convex edge at {} = {edge} m, where the \
                         mirrored boundary pressure reads about half the true value (the fluid fills half a neighbourhood) and \
                         negative values on the top: place it at least {h} m from the edge",
                        ["x", "y", "z"][a]
                    ));
                }
            }
        }
        match best.map(|(d, o, n, _)| (d, o, n)) {
            Some((d, o, n)) if d <= s => {
                // The face's origin: the probe's position moved onto the plane.
                let origin = q - (q - o).dot(n) * n;
                let t0 = if n.x != 0.0 { Vec3::Y } else { Vec3::X };
                let t1 = if planar { Vec3::Z } else { n.cross(t0) };
                Ok(Face { origin, normal: n, tangents: [t0, t1], half, depth, spacing: s, pitch: self.boundary_spacing().0, planar })
            }
            Some((d, _, _)) => Err(format!("its position is {d:.3} m from the nearest wall or obstacle face (at most one spacing, {s} m)")),
            None => Err("its position is on no wall or obstacle face".into()),
        }
    }

    /// The smoothing kernel: the cubic spline of support [`Scene::support_radius`],
    /// normalised in the scene's dimensions.
    pub fn kernel(&self) -> crate::kernel::CubicSpline {
        crate::kernel::CubicSpline::with_dimensions(self.support_radius(), self.simulation.dimensions)
    }

    /// Mass of one fluid particle (kg; in 2D kg per metre of depth): rest density times
    /// spacing cubed (2D: squared), over the kernel's lattice sum
    /// ([`crate::kernel::CubicSpline::lattice_sum`]), so that water on the lattice starts
    /// at its rest density exactly. In 3D that sum is 0.999972 and changes nothing that
    /// matters. In 2D it is 1.000862: with mass rho0 s^2 every 2D block started 0.086 %
    /// compressed, and an `eta` under half that could fail the first step.
    pub fn particle_mass(&self) -> f32 {
        let s = self.simulation.spacing;
        let d = self.simulation.dimensions;
        self.simulation.rest_density * s.powi(d as i32) / self.kernel().lattice_sum(s, d)
    }

    /// WCSPH speed of sound, given or derived (see [`SolverSettings::speed_of_sound`]).
    pub fn speed_of_sound(&self) -> f32 {
        self.solver.speed_of_sound.unwrap_or_else(|| {
            let g = Vec3::from(self.simulation.gravity).length().max(1e-3);
            10.0 * (2.0 * g * self.domain_height()).sqrt()
        })
    }

    /// The camera's eye and target, scaled with the geometry. In 2D the eye looks at the
    /// plane along -z from where the domain and its headroom fill the vertical field of
    /// view (its x and y are the file's `eye`).
    pub fn camera_eye_target(&self) -> (Vec3, Vec3) {
        let (eye, target) = (self.scaled(self.camera.eye), self.scaled(self.camera.target));
        if !self.is_planar() {
            return (eye, target);
        }
        let (min, max) = (self.scaled(self.domain.min), self.scaled(self.domain.max));
        let tan = (0.5 * self.camera.fov_deg.to_radians()).tan();
        // The domain's height plus a quarter above it, or its width at a 16:9 frame.
        let half = (0.625 * (max.y - min.y)).max(0.5 * (max.x - min.x) * 9.0 / 16.0) * 1.1;
        (Vec3::new(eye.x, eye.y, half / tan), target)
    }

    /// Height of the domain (m, scaled): the depth scale for colour ranges and WCSPH.
    pub fn domain_height(&self) -> f32 {
        (self.domain.max[1] - self.domain.min[1]) * self.simulation.scale
    }

    fn scaled(&self, v: [f32; 3]) -> Vec3 {
        Vec3::from(v) * self.simulation.scale
    }

    /// The box from `min` to `max`, scaled; in 2D one spacing deep around z = 0 (so that
    /// the lattice code builds one layer at z = 0 exactly: -s/2 + (0 + 0.5) s).
    fn extent(&self, min: [f32; 3], max: [f32; 3]) -> (Vec3, Vec3) {
        let (mut lo, mut hi) = (self.scaled(min), self.scaled(max));
        if self.is_planar() {
            let half = 0.5 * self.simulation.spacing;
            (lo.z, hi.z) = (-half, half);
        }
        (lo, hi)
    }

    /// A vector of the file as the file writes it (two components in 2D), for messages.
    fn show(&self, v: &[f32; 3]) -> String {
        format!("{:?}", &v[self.axes()])
    }

    /// The axes the scene has: x, y (and z in 3D).
    fn axes(&self) -> std::ops::Range<usize> {
        0..self.simulation.dimensions.min(3) as usize
    }
    /// The boundary particles' spacing, m, and how many of them a fluid spacing holds
    /// (`domain.wall_sampling`): `spacing / wall_sampling`.
    pub fn boundary_spacing(&self) -> (f32, u32) {
        let r = self.domain.wall_sampling.max(1);
        (self.simulation.spacing / r as f32, r)
    }

    /// The walls' lattice ([`WallLattice`]). [`Self::build`] places the walls on it and
    /// [`Self::wall_estimate`] counts them from it.
    pub(crate) fn wall_lattice(&self) -> WallLattice {
        let (_, _, dn) = self.snapped_domain();
        let r = self.domain.wall_sampling.max(1) as i64;
        let out = self.domain.wall_layers as i64 * r;
        let dn = dn.map(|n| n as i64);
        let mut w = WallLattice {
            lo: [-out; 3],
            hi: [(dn[0] + self.domain.wall_layers as i64 - 1) * r, (dn[1] - 1) * r, (dn[2] + self.domain.wall_layers as i64 - 1) * r],
            inner_lo: [1 - r; 3],
            inner_hi: [dn[0] * r - 1, (dn[1] - 1) * r, dn[2] * r - 1],
        };
        if self.is_planar() {
            // No walls in z: the one layer of particles at z = s / 2.
            (w.lo[2], w.hi[2], w.inner_lo[2], w.inner_hi[2]) = (0, 0, 0, 0);
        }
        w
    }

    /// The boundary layers a wall or a box obstacle has on its lattice: `wall_layers` on
    /// the water's, `(wall_layers - 1) wall_sampling + 1` on a finer one (the water's
    /// layers and the points between them).
    pub fn lattice_layers(&self) -> u32 {
        (self.domain.wall_layers - 1) * self.domain.wall_sampling.max(1) + 1
    }

    /// The domain after growing it to a whole number of spacings: (min, max, spacings per axis).
    pub(crate) fn snapped_domain(&self) -> (Vec3, Vec3, [u32; 3]) {
        let s = self.simulation.spacing;
        let (min, max) = self.extent(self.domain.min, self.domain.max);
        let extent = max - min;
        let n = [extent.x, extent.y, extent.z].map(|e| (e / s - 1e-3).ceil().max(0.0) as u32);
        (min, min + Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32) * s, n)
    }

    /// Lattice counts of a fluid block (particles along each axis).
    fn block_counts(&self, min: Vec3, max: Vec3) -> [u32; 3] {
        let e = (max - min) / self.simulation.spacing;
        [e.x, e.y, e.z].map(|v| (v + 1e-3).floor().max(0.0) as u32)
    }

    /// The neighbour grid over domain and walls (the open top ends at the walls' top).
    /// The neighbour grid: the domain and its walls, plus headroom above the wall tops for
    /// the fluid that splashes over them. The headroom is at least a quarter of the box's
    /// height and two cells, then grown to fill the power of two of cells along y that the
    /// key space spends anyway (the cell-range tables do not grow with it). A particle that
    /// leaves the grid all the same flies on ballistically until it comes back in, or is
    /// lost once it falls below the bottom of the grid (past the floor, outside the walls):
    /// see `Simulation`.
    pub fn grid_geometry(&self) -> Result<GridGeometry, Error> {
        let (dmin, dmax, _) = self.snapped_domain();
        let wall = self.domain.wall_layers as f32 * self.simulation.spacing;
        let mut lo = dmin - Vec3::splat(wall);
        let h = self.support_radius();
        let headroom = (0.25 * (dmax.y - lo.y)).max(2.0 * h);
        let cells_y = (((dmax.y + headroom - lo.y) / h).ceil() as u32).max(1).next_power_of_two();
        // Half a cell under the power of two, so that rounding cannot add a cell.
        let mut hi = Vec3::new(dmax.x + wall, lo.y + (cells_y as f32 - 0.5) * h, dmax.z + wall);
        if self.is_planar() {
            // One cell deep around z = 0: the walk visits the 9 cells of the plane.
            (lo.z, hi.z) = (-0.5 * h, 0.5 * h);
        }
        GridGeometry::new(lo, hi, h)
    }

    /// The box the fluid is meant to stay in: the domain out to the centres of the walls'
    /// first particle layer (half a spacing past `domain.min`/`max`: fluid pressed into a
    /// wall sits a little past the domain's face) and up to the wall tops. A particle
    /// outside it is counted as escaped.
    pub fn domain_box(&self) -> (Vec3, Vec3) {
        let (dmin, dmax, _) = self.snapped_domain();
        let half = 0.5 * self.simulation.spacing;
        (dmin - Vec3::splat(half), dmax + Vec3::new(half, 0.0, half))
    }

    /// The cores of the box's walls and floor ([`BreachZone`]): a fluid particle there is
    /// more than a quarter of the walls' thickness (`domain.wall_layers` spacings) inside
    /// a wall from each of its faces, the one to the water, the one to the outside and the
    /// top. Water pressed against a face goes in by about a fifth of a spacing (impacts of
    /// `simple`); water through the wall crosses the core.
    pub fn breach_zone(&self) -> BreachZone {
        let (dmin, dmax, _) = self.snapped_domain();
        let t = self.domain.wall_layers as f32 * self.simulation.spacing;
        let (q, open) = (0.25 * t, BreachZone::OPEN);
        let (mut inner, mut outer) =
            ((dmin - Vec3::splat(q), dmax + Vec3::splat(q)), (dmin - Vec3::splat(t - q), dmax + Vec3::splat(t - q)));
        // Open above the inner box; the outer one ends a quarter thickness under the wall
        // tops: water that lands on a top (splashed over it) presses in as into a side,
        // and water that flies over a top edge and falls outside grazes the outer face.
        (inner.1.y, outer.1.y) = (open, dmax.y - q);
        if self.is_planar() {
            // No walls in z.
            (inner.0.z, inner.1.z, outer.0.z, outer.1.z) = (-open, open, -open, open);
        }
        BreachZone { inner, outer }
    }

    /// Simulated seconds per frame: `steps_per_frame * time_step`.
    pub fn frame_interval(&self) -> f64 {
        self.simulation.steps_per_frame as f64 * self.simulation.time_step as f64
    }

    /// Frames the run takes: with an end time, `end_time / frame_interval` rounded to the
    /// nearest whole number, at least 1 (so the last frame, which ends at `end_time`, is
    /// between half and one and a half frame intervals long: an end time just past a frame
    /// end does not make a frame of a sliver, whose step could not be solved); else
    /// `frames`.
    pub fn frame_count(&self) -> u32 {
        match self.simulation.end_time {
            Some(t) => ((t / self.frame_interval()) - 0.5).ceil().max(1.0).min(u32::MAX as f64) as u32,
            None => self.simulation.frames,
        }
    }

    /// The largest adaptive step: `simulation.max_time_step`, or `time_step`.
    pub fn max_time_step(&self) -> f32 {
        self.simulation.max_time_step.unwrap_or(self.simulation.time_step)
    }

    /// The largest fluid speed a step may produce (`simulation.speed_limit`, or its
    /// default from gravity, the domain and the initial speeds).
    pub fn speed_limit(&self) -> f32 {
        if let Some(v) = self.simulation.speed_limit {
            return v;
        }
        let g = Vec3::from(self.simulation.gravity);
        let (lo, hi) = self.domain_box();
        let height = (hi - lo).abs().dot(g.normalize_or_zero().abs());
        // The fastest water the scene starts or feeds: its blocks' and its emitters'.
        let blocks = self.fluids.iter().map(|f| Vec3::from(f.velocity).length());
        let initial = blocks.chain(self.emitters.iter().map(|e| e.speed)).fold(0.0, f32::max);
        (SPEED_LIMIT_FACTOR * ((2.0 * g.length() * height).sqrt() + initial)).max(1.0)
    }

    /// The simulated time at which frame `frame` (1-based) ends: `frame * frame_interval`,
    /// and `end_time` for the last frame of a run with one.
    pub fn frame_end_time(&self, frame: u32) -> f64 {
        let t = frame as f64 * self.frame_interval();
        match self.simulation.end_time {
            Some(end) if frame >= self.frame_count() => end,
            _ => t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::validate::{count_text, parse_mem_available};
    use super::*;

    #[test]
    fn every_bundled_scene_parses_and_validates() {
        for (name, _) in BUNDLED {
            let s = Scene::load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(s.name, *name);
            let setup = s.build();
            assert!(!setup.fluid_x.is_empty() && !setup.boundary_x.is_empty());
            let g = s.grid_geometry().unwrap();
            // The emitters' unborn, at the end of the fluid, wait under the grid.
            let born = setup.fluid_x.len() - s.emitted_estimate() as usize;
            for &p in setup.fluid_x[..born].iter().chain(&setup.boundary_x) {
                assert!(g.contains(p), "{name}: particle {p} outside the grid");
            }
            assert!(setup.fluid_x[born..].iter().all(|p| p.y < g.origin.y), "{name}: an unborn particle in the grid");
        }
    }

    #[test]
    fn overrides_reach_nested_keys_and_lists() {
        let o = |k: &str, v: &str| (k.to_string(), v.to_string());
        let s = Scene::load(
            "breaking_dam",
            &[o("simulation.time_step", "0.002"), o("solver.method", "wcsph"), o("fluid.0.velocity", "[1, 0, 0]")],
        )
        .unwrap();
        assert_eq!(s.simulation.time_step, 0.002);
        assert_eq!(s.solver.method, Method::Wcsph);
        assert_eq!(s.fluids[0].velocity, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_input_names_the_problem() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let err = |ov: Vec<(String, String)>| Scene::load("breaking_dam", &ov).unwrap_err().to_string();
        assert!(err(o("simulation.viscosty", "0.1")).contains("unknown field `viscosty`"));
        let e = err(o("simulation.viscosity", "0.1"));
        assert!(e.contains("simulation.viscosity was renamed: simulation.artificial_viscosity"), "{e}");
        assert!(err(o("simulation.spacing", "-1")).contains("simulation.spacing must be a positive"));
        assert!(err(o("simulation.time_step", "\"fast\"")).contains("time_step"));
        assert!(err(o("fluid.7.velocity", "[0,0,0]")).contains("no index 7"));
        // breaking_dam has no obstacles: an entry of the list cannot be named.
        assert!(err(o("obstacle.0.friction", "0.1")).contains("the scene has no `obstacle` entries, so `obstacle.0` names none"));
        assert!(err(o("solver.method", "pcisph")).contains("unknown variant `pcisph`"));
        assert!(err(o("simulation.spacing", "3")).contains("too coarse"));
        let e = err(o("solver.warm_start", "1.5"));
        assert!(e.contains("solver.warm_start is the fraction of the last pressure kept, in [0, 1], got 1.5"), "{e}");
        assert!(err(o("solver.warm_start", "-0.1")).contains("solver.warm_start"));
        let e = Scene::load("no_such_scene", &[]).unwrap_err().to_string();
        assert!(e.contains("neither a file nor a bundled scene"), "{e}");
        for msg in [err(o("simulation.viscosty", "0.1")), e] {
            assert!(!msg.contains('\n'), "not one line: {msg}");
        }
    }

    /// A 2D scene: two-component vectors (a third refused, and two refused in 3D, each
    /// naming its key), particles at z = 0 on the square lattice, walls of lines (no side
    /// walls: the counts are the 2D ones), a one-cell-deep grid, the 2D mass and kernel,
    /// and a round trip through `to_toml` (what checkpoints store).
    #[test]
    fn planar_scene_is_built_in_the_plane() {
        let s = Scene::load("dam_break_mm_2d", &[]).unwrap();
        assert!(s.is_planar());
        let setup = s.build();
        assert_eq!(setup.fluid_x.len(), 20 * 40);
        assert!(setup.fluid_x.iter().chain(&setup.boundary_x).all(|p| p.z == 0.0));
        // 120 x 60 spacings inside two layers of floor and side walls.
        assert_eq!(setup.boundary_x.len(), (120 + 4) * (60 + 2) - 120 * 60);
        assert_eq!(s.wall_estimate(), setup.boundary_x.len() as u64);
        // Sampled twice a spacing: three lines (the water's lattice's two and one between
        // them) of twice the points, the first half a spacing past the faces (241 points
        // across the box from there, 120 up), still in the plane.
        let fine = Scene::load("dam_break_mm_2d", &[("domain.wall_sampling".into(), "2".into())]).unwrap();
        let fine_x = fine.build().boundary_x;
        assert_eq!(fine_x.len(), (241 + 6) * (120 + 3) - 241 * 120);
        let lowest = fine_x.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
        let first = fine_x.iter().filter(|p| p.x > 0.1 && p.x < 0.2).map(|p| p.y).fold(f32::NEG_INFINITY, f32::max);
        assert!((first + 0.01).abs() < 1e-6 && (lowest + 0.03).abs() < 1e-6, "floor lines from {first} down to {lowest}");
        assert_eq!(fine.wall_estimate(), fine_x.len() as u64);
        assert!(fine_x.iter().all(|p| p.z == 0.0));
        assert_eq!(s.fluid_estimate(), 800);
        assert_eq!(s.grid_geometry().unwrap().dims[2], 1);
        assert_eq!(s.particle_mass(), 1000.0 * 0.02 * 0.02 / s.kernel().lattice_sum(0.02, 2));
        assert_eq!(s.kernel().sigma(), crate::kernel::CubicSpline::with_dimensions(0.04, 2).sigma());
        assert_eq!(Scene::from_toml("again", &s.to_toml(), &[]).unwrap(), s);
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let err = |scene: &str, ov: Vec<(String, String)>| Scene::load(scene, &ov).unwrap_err().to_string();
        let e = err("dam_break_mm_2d", o("fluid.0.velocity", "[1.0, 0.0, 0.0]"));
        assert!(e.contains("`fluid.0.velocity` has 3 components in a 2D scene"), "{e}");
        let e = err("dam_break_mm", o("domain.max", "[2.4, 1.2]"));
        assert!(e.contains("`domain.max` has 2 components in a 3D scene"), "{e}");
        let e = err("dam_break_mm", o("simulation.dimensions", "4"));
        assert!(e.contains("simulation.dimensions must be 2 or 3"), "{e}");
        let e = err("dam_break_mm_2d", o("fluid.0.max", "[3.0, 0.8]"));
        assert!(e.contains("lies outside the domain [[0.0, 0.0], [2.4, 1.2]]"), "{e}");
        // An obstacle is a ring of wall_layers lines, hollow inside: 10 x 10 spacings; its
        // particles have its friction, the walls the domain's.
        let ob = [o("obstacle", "[{min = [1.0, 0.0], max = [1.2, 0.2], friction = 0.02}]"), o("domain.friction", "0.01")].concat();
        let ob = Scene::load("dam_break_mm_2d", &ob).unwrap();
        let bx = ob.build().boundary_x;
        assert_eq!(bx.len() - setup.boundary_x.len(), 10 * 10 - 6 * 6);
        assert_eq!(bx.iter().filter(|&&b| ob.friction_at(b) == 0.02).count(), 10 * 10 - 6 * 6);
        assert_eq!(bx.iter().filter(|&&b| ob.friction_at(b) == 0.01).count(), setup.boundary_x.len());
        let e = err("dam_break_mm_2d", o("domain.friction", "-1"));
        assert!(e.contains("domain.friction must be zero or positive"), "{e}");
    }

    #[test]
    fn malformed_toml_reports_line_and_column() {
        let e = Scene::from_toml("bad.toml", "[simulation]\nspacing = 0.1\ntime_step = = 2\n", &[]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("bad.toml:3:"), "{msg}");
        assert!(!msg.contains('\n'));
    }

    /// A fixed time step below the default min_time_step (1e-4 s) was refused, though
    /// min_time_step bounds only the adaptive step.
    #[test]
    fn issue_fixed_time_step_below_min_time_step_is_valid() {
        let o = |k: &str, v: &str| (k.to_string(), v.to_string());
        let s = Scene::load("breaking_dam", &[o("simulation.time_step", "5e-5")]).unwrap();
        assert_eq!(s.simulation.time_step, 5e-5);
        let e = Scene::load("breaking_dam", &[o("simulation.time_step", "5e-5"), o("simulation.adaptive_time_step", "true")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("simulation.min_time_step must be positive and at most"), "{e}");
        let s = Scene::load(
            "breaking_dam",
            &[o("simulation.time_step", "5e-5"), o("simulation.adaptive_time_step", "true"), o("simulation.min_time_step", "1e-5")],
        );
        assert!(s.is_ok());
    }

    /// `--set simulation.scale=1e6` was refused with "18446744073709551615 fluid and about
    /// 0 wall particles": a saturated count printed as a number, and the wall count lost
    /// to a subtraction of two saturated products.
    #[test]
    fn issue_huge_scale_reports_honest_counts() {
        let o = |v: &str| vec![("simulation.scale".to_string(), v.to_string())];
        for scale in ["1e6", "300", "1e12"] {
            let e = Scene::load("breaking_dam", &o(scale)).unwrap_err().to_string();
            assert!(!e.contains("18446744073709551615"), "{e}");
            assert!(!e.contains(" 0 wall"), "{e}");
            assert!(e.contains("simulation.scale"), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // Counts that fit stay exact, and the wall count grows with the domain.
        let mut s = Scene::load("breaking_dam", &[]).unwrap();
        let walls = s.wall_estimate();
        let b = s.build();
        assert_eq!(s.fluid_estimate(), b.fluid_x.len() as u64);
        assert_eq!(walls, b.boundary_x.len() as u64, "breaking_dam has no obstacles");
        s.simulation.scale = 1e6;
        assert!(s.wall_estimate() > walls && s.fluid_estimate() > MAX_PARTICLES);
        assert_eq!(count_text(u64::MAX), "more than 1.8e19");
        assert_eq!(count_text(12_345), "12345");
    }

    /// A scene too large for the machine's memory aborted in the allocator; now it is
    /// refused with the numbers.
    #[test]
    fn issue_cpu_memory_is_checked_before_allocating() {
        let s = Scene::load("breaking_dam", &[]).unwrap();
        let keys = s.grid_geometry().unwrap().key_count as u64;
        let need = s.cpu_memory_estimate(keys);
        assert!(need > CPU_BYTES_PER_FLUID * s.fluid_estimate());
        assert!(s.check_memory_against(None).is_ok(), "unknown memory: no check");
        assert!(s.check_memory_against(Some(need)).is_ok());
        let e = s.check_memory_against(Some(need - 1)).unwrap_err();
        assert!(matches!(e, Error::Scene(_)), "{e:?}");
        let msg = e.to_string();
        let expect = format!(
            "scene `breaking_dam` needs about {} MiB of memory ({} fluid, {} wall particles) but the machine has {} MiB available",
            need.div_ceil(1 << 20),
            s.fluid_estimate(),
            s.wall_estimate(),
            (need - 1) >> 20
        );
        assert!(msg.starts_with(&expect), "{msg}");
        assert!(msg.ends_with("raise simulation.spacing or lower simulation.scale") && !msg.contains('\n'), "{msg}");
        let meminfo = "MemTotal:       24683536 kB\nMemFree:         1000 kB\nMemAvailable:   23814024 kB\n";
        assert_eq!(parse_mem_available(meminfo), Some(23814024 * 1024));
        assert_eq!(parse_mem_available("MemTotal: 5 kB\n"), None);
        // This machine's own figure, where there is one, is positive.
        if let Some(a) = available_memory() {
            assert!(a > 0);
        }
    }

    /// A fluid block or domain that is not a whole number of spacings was cut or grown
    /// silently.
    #[test]
    fn issue_geometry_warnings_name_cut_blocks_and_grown_domains() {
        let mut s = Scene::load("breaking_dam", &[]).unwrap();
        s.simulation.spacing = 0.025;
        s.domain.min = [0.0; 3];
        s.domain.max = [2.0, 1.0, 1.0];
        s.fluids = vec![FluidBlock { min: [0.0; 3], max: [1.0, 0.6, 0.6], velocity: [0.0; 3] }];
        s.obstacles.clear();
        s.validate().unwrap();
        assert!(s.geometry_warnings().is_empty(), "{:?}", s.geometry_warnings());
        s.fluids[0].max[0] = 1.228;
        s.domain.max[2] = 1.01;
        s.validate().unwrap();
        let w = s.geometry_warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert_eq!(
            w[0],
            "fluid block 0: 1.228 x 0.6 x 0.6 m is built as 1.225 x 0.6 x 0.6 m (49 x 24 x 24 spacings), \
             0.24 % less water: make its size a multiple of simulation.spacing = 0.025 m"
        );
        assert_eq!(s.build().fluid_x.len(), 49 * 24 * 24);
        assert!(
            w[1].starts_with("domain: 2 x 1 x 1.01 m is built as 2 x 1 x 1.025 m (80 x 40 x 41 spacings), 1.49 % more volume"),
            "{}",
            w[1]
        );
        let b = s.build();
        assert!((b.domain_max.z - 1.025).abs() < 1e-5);
    }

    #[test]
    fn geometry_errors() {
        let base = Scene::load("breaking_dam", &[]).unwrap();
        let mut s = base.clone();
        s.fluids.clear();
        assert!(s.validate().unwrap_err().to_string().contains("no fluid"));
        let mut s = base.clone();
        s.fluids[0].max[0] = 1e3;
        assert!(s.validate().unwrap_err().to_string().contains("outside the domain"));
        let mut s = base.clone();
        s.obstacles.push(Obstacle {
            min: s.fluids[0].min,
            max: s.fluids[0].max,
            friction: 0.0,
            shape: Shape::Box,
            axis: None,
            mesh: None,
            corners: None,
            motion: None,
            body: None,
        });
        assert!(s.validate().unwrap_err().to_string().contains("overlaps obstacle"));
        let mut s = base;
        s.fluids.push(s.fluids[0].clone());
        assert!(s.validate().unwrap_err().to_string().contains("overlap"));
    }

    #[test]
    fn scale_grows_particle_count_as_its_cube() {
        let o = |v: &str| vec![("simulation.scale".to_string(), v.to_string())];
        let n1 = Scene::load("breaking_dam", &o("1")).unwrap().build().fluid_x.len() as f64;
        let n2 = Scene::load("breaking_dam", &o("2")).unwrap().build().fluid_x.len() as f64;
        assert!((n2 / n1 - 8.0).abs() < 0.8, "{n1} -> {n2}");
    }
}

/// The walls' lattice: the water's lattice `domain.min + s / 2 + k s` refined
/// `domain.wall_sampling` (r) times, its point k of each axis at `domain.min + s / 2 + k b`
/// (`b = s / r`; in 2D z is the one point at s / 2). It runs from the outermost wall
/// layer (`wall_layers` spacings out, where the water's lattice would put it) to the
/// opposite one and up to the water's top layer (`lo..=hi`); a point is wall unless it is
/// inside `inner_lo..=inner_hi` on every axis, which holds the points closer than half a
/// spacing past the faces. So a wall's first layer is half a spacing past its face, where
/// the water's lattice puts its first particle, whatever the sampling: a wall whose first
/// layer sat at b / 2 was as soft as the continuum, and fast water went through it in 3D.
pub(crate) struct WallLattice {
    pub lo: [i64; 3],
    pub hi: [i64; 3],
    pub inner_lo: [i64; 3],
    pub inner_hi: [i64; 3],
}

/// Where a fluid particle has broken into a wall's core ([`Scene::breach_zone`]): inside
/// `outer` (a quarter of the walls' thickness inside their outer faces, up to as far
/// under their tops) and outside `inner` (as far past the domain's faces, open above). Such a step is retaken
/// ([`crate::StepStats::breached`], `timestep.rs`); particles that splash over the walls
/// and fall outside them are beyond `outer`. Obstacles have no such zone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BreachZone {
    pub inner: (Vec3, Vec3),
    pub outer: (Vec3, Vec3),
}

impl BreachZone {
    /// The bound of an open side (finite, for the shaders).
    pub const OPEN: f32 = 1e30;

    /// Whether `p` is in the zone.
    #[inline]
    pub fn holds(&self, p: Vec3) -> bool {
        let within = |(lo, hi): (Vec3, Vec3)| p.cmpge(lo).all() && p.cmple(hi).all();
        within(self.outer) && !within(self.inner)
    }
}
