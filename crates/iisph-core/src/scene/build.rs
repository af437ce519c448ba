//! The particles a scene starts with: its fluid blocks on the lattice (less what a curved
//! obstacle holds) and the boundary (walls and obstacle shells).

use super::Scene;
use glam::Vec3;

impl Scene {
    /// Builds the particles: fluid in scene order (block by block, x fastest; none inside
    /// a sphere or cylinder obstacle or within half a spacing of its surface; then the
    /// emitters' unborn, parked under the grid), then the
    /// boundary (walls and obstacle shells; the moving obstacles' apart).
    pub fn build(&self) -> Setup {
        let s = self.simulation.spacing;
        let curved = self.curved_solids();
        let mut fluid_x = Vec::new();
        let mut fluid_v = Vec::new();
        for f in &self.fluids {
            let (min, max) = self.extent(f.min, f.max);
            let n = self.block_counts(min, max);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let x = min + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s;
                        if !curved.iter().any(|c| c.holds(x, 0.5 * s)) {
                            fluid_x.push(x);
                            fluid_v.push(Vec3::from(f.velocity));
                        }
                    }
                }
            }
        }
        // The emitters' particles, unborn, parked under the grid (`flow.rs`).
        let unborn = self.emitted_estimate() as usize;
        if unborn > 0 {
            let bottom = self.grid_geometry().map_or(0.0, |g| g.origin.y);
            fluid_x.extend(std::iter::repeat_n(super::parking(self, bottom), unborn));
            fluid_v.extend(std::iter::repeat_n(Vec3::ZERO, unborn));
        }
        let (dmin, dmax, _) = self.snapped_domain();
        // The walls' lattice: `wall_sampling` points a spacing (`b` apart), as many times
        // the layers; a 2D scene has no walls in z (its walls are the lines of the floor
        // and the sides) and its one layer of particles at z = min + s / 2.
        let (b, _) = self.boundary_spacing();
        let (dn, l, lz) = self.wall_lattice();
        let (dn, l, lz) = (dn.map(|n| n as i64), l as i64, lz as i64);
        let planar = self.is_planar();
        let z = |k: i64| if planar { (k as f32 + 0.5) * s } else { (k as f32 + 0.5) * b };
        let mut boundary_x = Vec::new();
        for k in -lz..dn[2] + lz {
            for j in -l..dn[1] {
                for i in -l..dn[0] + l {
                    let inside = (0..dn[0]).contains(&i) && j >= 0 && (0..dn[2]).contains(&k);
                    if !inside {
                        boundary_x.push(dmin + Vec3::new((i as f32 + 0.5) * b, (j as f32 + 0.5) * b, z(k)));
                    }
                }
            }
        }
        let (mut moving_x, mut moving_part) = (Vec::new(), Vec::new());
        for (k, o) in self.obstacles.iter().enumerate() {
            let samples = self.obstacle_samples(o);
            if o.moves() {
                moving_part.extend(std::iter::repeat_n(k as u32, samples.len()));
                moving_x.extend(samples);
            } else {
                boundary_x.extend(samples);
            }
        }
        Setup { fluid_x, fluid_v, boundary_x, moving_x, moving_part, domain_min: dmin, domain_max: dmax }
    }

    /// The boundary particles of obstacle `o` where it was built: `wall_layers` on the
    /// lattice inside a box's faces, or a curved solid's surface samples.
    fn obstacle_samples(&self, o: &super::Obstacle) -> Vec<Vec3> {
        let s = self.simulation.spacing;
        let (b, r) = self.boundary_spacing();
        let layers = self.domain.wall_layers * r;
        if !o.shape.is_box() {
            return self.solid(o).samples(b, layers);
        }
        let l = layers as i64;
        let (min, max) = self.extent(o.min, o.max);
        let planar = self.is_planar();
        let e = (max - min) / b;
        let mut n = [e.x, e.y, e.z].map(|v| (v.round() as i64).max(1));
        if planar {
            // One layer of particles in z, at the fluid's.
            n[2] = (((max - min).z / s).round() as i64).max(1);
        }
        let shell = |c: i64, n: i64| c < l || c >= n - l;
        let z = |k: i64| if planar { (k as f32 + 0.5) * s } else { (k as f32 + 0.5) * b };
        let mut out = Vec::new();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    if shell(i, n[0]) || shell(j, n[1]) || (!planar && shell(k, n[2])) {
                        out.push(min + Vec3::new((i as f32 + 0.5) * b, (j as f32 + 0.5) * b, z(k)));
                    }
                }
            }
        }
        out
    }
}

/// The particles a scene starts with.
#[derive(Clone, Debug)]
pub struct Setup {
    pub fluid_x: Vec<Vec3>,
    pub fluid_v: Vec<Vec3>,
    /// The still boundary: walls and the obstacles that do not move.
    pub boundary_x: Vec<Vec3>,
    /// The moving obstacles' particles where they were built, obstacle by obstacle, and
    /// the obstacle (its index in the scene) of each.
    pub moving_x: Vec<Vec3>,
    pub moving_part: Vec<u32>,
    /// The domain after snapping to whole spacings.
    pub domain_min: Vec3,
    pub domain_max: Vec3,
}
