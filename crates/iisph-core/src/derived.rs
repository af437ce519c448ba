//! Fields derived from a particle state for colouring and output: the density error and
//! the vorticity, computed on the CPU from positions, velocities and densities (any
//! backend's, read back), in the particles' own order.

use crate::exec::Exec;
use crate::grid::CellRanges;
use crate::{Error, Scene};
use glam::Vec3;

/// The density error of each particle, percent: `100 (rho / rho0 - 1)` (positive where
/// compressed).
pub fn density_error(scene: &Scene, rho: &[f32]) -> Vec<f32> {
    let rho0 = scene.simulation.rest_density;
    rho.iter().map(|r| 100.0 * (r / rho0 - 1.0)).collect()
}

/// The magnitude of the vorticity `curl v` at each particle, 1/s (2D: |omega_z|), by the
/// SPH difference form `sum_j V_j grad_i W_ij x (v_j - v_i)` with the rest volume `V_j`
/// and the scene's kernel, over the particles of `x` alone (no boundary: a wall's shear
/// layer reads the fluid's side). Particles outside the scene's grid (the emitters'
/// unborn, the lost) read 0.
pub fn vorticity(scene: &Scene, x: &[Vec3], v: &[Vec3]) -> Result<Vec<f32>, Error> {
    if x.len() != v.len() {
        return Err(Error::Scene(format!("vorticity: {} positions and {} velocities", x.len(), v.len())));
    }
    let grid = scene.grid_geometry()?;
    let kernel = scene.kernel();
    let h2 = kernel.h * kernel.h;
    let volume = scene.particle_mass() / scene.simulation.rest_density;
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by_cached_key(|&i| grid.key_of(x[i]));
    let xs: Vec<Vec3> = order.iter().map(|&i| x[i]).collect();
    let vs: Vec<Vec3> = order.iter().map(|&i| v[i]).collect();
    let mut ranges = CellRanges::new(grid.key_count);
    ranges.build(Exec::Seq, xs.len(), |i| grid.key_of(xs[i]));
    let planar = scene.is_planar();
    use rayon::prelude::*;
    Ok((0..x.len())
        .into_par_iter()
        .map(|i| {
            if !grid.contains(x[i]) {
                return 0.0;
            }
            let mut w = Vec3::ZERO;
            grid.for_each_neighbour(&ranges, &xs, x[i], h2, |j, r| w += kernel.grad_w(r).cross(vs[j] - v[i]));
            let w = w * volume;
            if planar {
                w.z.abs()
            } else {
                w.length()
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block turning rigidly at Omega about its centre's z axis: the vorticity is 2 Omega
    /// everywhere; the particles two support radii inside the block (full neighbourhoods)
    /// read it within 3 %, in 2D and 3D (measured: 1.3 % and 2.0 % at worst, the kernel's
    /// lattice sums at h = 2 spacings). Would fail on a wrong sign, a missing volume or a
    /// kernel gradient off by a factor.
    #[test]
    fn a_rigid_rotation_has_twice_its_rate_as_vorticity() {
        let omega = 1.5f32;
        for (name, planar) in [("hydrostatic_2d", true), ("hydrostatic", false)] {
            let scene = Scene::load(name, &[]).unwrap();
            let x = scene.build().fluid_x;
            let centre = x.iter().fold(Vec3::ZERO, |a, &b| a + b) / x.len() as f32;
            let v: Vec<Vec3> = x.iter().map(|&p| Vec3::Z.cross(p - centre) * omega).collect();
            let w = vorticity(&scene, &x, &v).unwrap();
            let (lo, hi) = x.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), &p| (a.min(p), b.max(p)));
            let margin = 2.0 * scene.support_radius();
            let inside = |p: Vec3| (0..if planar { 2 } else { 3 }).all(|a| p[a] > lo[a] + margin && p[a] < hi[a] - margin);
            let read: Vec<f32> = x.iter().zip(&w).filter(|(p, _)| inside(**p)).map(|(_, w)| *w).collect();
            assert!(read.len() > 20, "{name}: {} interior particles", read.len());
            let worst = read.iter().map(|w| (w / (2.0 * omega) - 1.0).abs()).fold(0.0f32, f32::max);
            println!("{name}: {} interior particles, vorticity within {:.3} % of 2 Omega", read.len(), 100.0 * worst);
            assert!(worst < 0.03, "{name}: vorticity off 2 Omega by {:.2} %", 100.0 * worst);
        }
    }

    /// The density error is the relative compression in percent.
    #[test]
    fn density_error_is_percent_compression() {
        let scene = Scene::load("hydrostatic_2d", &[]).unwrap();
        let e = density_error(&scene, &[1000.0, 1010.0, 995.0]);
        assert!((e[0]).abs() < 1e-6 && (e[1] - 1.0).abs() < 1e-4 && (e[2] + 0.5).abs() < 1e-4, "{e:?}");
    }
}
