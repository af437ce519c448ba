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
        // The walls on their lattice (`WallLattice`: `wall_sampling` points a spacing,
        // `b` apart); a 2D scene has no walls in z (its walls are the lines of the floor
        // and the sides) and its one layer of particles at z = min + s / 2.
        let (b, r) = self.boundary_spacing();
        let w = self.wall_lattice();
        let planar = self.is_planar();
        // (k + r / 2) b: the water's lattice's (k + 1/2) s, to the bit, at r = 1.
        let c = |k: i64| (k as f32 + 0.5 * r as f32) * b;
        let mut boundary_x = Vec::new();
        for k in w.lo[2]..=w.hi[2] {
            let z = if planar { 0.5 * s } else { c(k) };
            for j in w.lo[1]..=w.hi[1] {
                for i in w.lo[0]..=w.hi[0] {
                    let inside = [i, j, k].iter().enumerate().all(|(a, c)| (w.inner_lo[a]..=w.inner_hi[a]).contains(c));
                    if !inside {
                        boundary_x.push(dmin + Vec3::new(c(i), c(j), z));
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

    /// The boundary particles of obstacle `o` where it was built: a box's
    /// [`Scene::lattice_layers`] inside its faces, its first half a spacing inside them as
    /// the walls' are ([`super::WallLattice`]), or a curved solid's surface samples.
    fn obstacle_samples(&self, o: &super::Obstacle) -> Vec<Vec3> {
        let s = self.simulation.spacing;
        let (b, r) = self.boundary_spacing();
        if !o.shape.is_box() {
            return self.solid(o).samples(b, self.domain.wall_layers * r);
        }
        let l = self.lattice_layers() as usize;
        let (min, max) = self.extent(o.min, o.max);
        let planar = self.is_planar();
        // Each axis's points from half a spacing inside the lower face, `b` apart, to about
        // half a spacing inside the upper one (at least one point); in 2D z the fluid's
        // one layer.
        let axis = |a: usize| -> Vec<f32> {
            let (e, step, r) = if planar && a == 2 { ((max - min)[a], s, 1) } else { ((max - min)[a], b, r) };
            let n = ((e - s) / step).round().max(0.0) as usize;
            // (k + r / 2) b: the water's lattice's (k + 1/2) s, to the bit, at r = 1.
            (0..=n).map(|k| min[a] + (k as f32 + 0.5 * r as f32) * step).collect()
        };
        let (xs, ys, zs) = (axis(0), axis(1), axis(2));
        let shell = |c: usize, n: usize| c < l || c + l >= n;
        let mut out = Vec::new();
        for (k, &z) in zs.iter().enumerate() {
            for (j, &y) in ys.iter().enumerate() {
                for (i, &x) in xs.iter().enumerate() {
                    if shell(i, xs.len()) || shell(j, ys.len()) || (!planar && shell(k, zs.len())) {
                        out.push(Vec3::new(x, y, z));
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
