//! Surface meshes of the fluid, for Blender, ParaView and renderers that want water, not
//! spheres: the free surface reconstructed by `splashsurf_lib` (InteractiveComputerGraphics,
//! the SPlisHSPlasH group) with marching cubes over the SPH density of the particles, and
//! written as Wavefront OBJ (`frame_NNNNN.obj`: vertices and triangles, which both open).
//!
//! The reconstruction's parameters default from the scene ([`MeshSettings::for_scene`]):
//! particle radius half a spacing, the kernel's compact support the solver's support
//! radius (two spacings), marching cubes of 0.75 particle radii, iso value 0.6 of the rest
//! density (splashsurf's default). Each can be overridden.
//!
//! The raw marching-cubes surface is bumpy at the particles' scale (one blob per particle
//! on a flat face). It is post-processed with splashsurf_lib's own tools, as its
//! `reconstruction_pipeline` does: the marching-cubes cleanup (Moore and Warren's vertex
//! snapping), then weighted smoothing of the vertices (the weights of Löschner, Böttcher,
//! Jeske and Bender 2023: each vertex moves by a weight from the particles' distance-
//! weighted neighbour count around it, so the bulk is smoothed and isolated particles and
//! thin sheets keep their volume; Taubin's shrink-free steps where splashsurf takes plain
//! Laplacian ones), then Laplacian smoothing of the vertex normals, which the OBJ carries
//! (`vn`).

use crate::{Error, Scene};
use glam::Vec3;
use splashsurf_lib::nalgebra::Vector3;
use std::io::Write;
use std::path::Path;

/// What the reconstruction uses, lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshSettings {
    /// The particles' radius (their volume is the sphere's).
    pub particle_radius: f32,
    /// The reconstruction kernel's compact support radius.
    pub support_radius: f32,
    /// Edge of the marching cubes.
    pub cube_size: f32,
    /// The surface: where the interpolated density is this fraction of the rest density.
    pub iso: f32,
    pub rest_density: f32,
    /// Iterations of the weighted Taubin smoothing of the vertices (0: the raw
    /// marching-cubes surface, no cleanup, no normals).
    pub smoothing_iters: u32,
    /// Iterations of the Laplacian smoothing of the vertex normals.
    pub normal_smoothing_iters: u32,
}

/// The distance-weighted neighbour count at which a vertex is smoothed in full
/// (splashsurf's default normalisation); below it the weight falls by a smooth step.
const SMOOTHING_WEIGHT_NORMALIZATION: f32 = 13.0;
/// Taubin's lambda and mu (mu < -lambda: the pass band's edge at k = 1/lambda + 1/mu = 0.11).
const TAUBIN: (f32, f32) = (0.5, -0.53);
/// Defaults of [`MeshSettings::smoothing_iters`] and [`MeshSettings::normal_smoothing_iters`]
/// (splashsurf's recommended 25 and 10).
pub const SMOOTHING_ITERS: u32 = 25;
pub const NORMAL_SMOOTHING_ITERS: u32 = 10;

impl MeshSettings {
    /// The defaults for `scene` (module docs); refuses a 2D scene.
    pub fn for_scene(scene: &Scene) -> Result<Self, Error> {
        if scene.is_planar() {
            return Err(Error::Scene(format!(
                "scene `{}` is 2D: surface meshes are reconstructed for 3D scenes only (a 2D scene's surface is a line)",
                scene.name
            )));
        }
        let r = 0.5 * scene.simulation.spacing;
        Ok(Self {
            particle_radius: r,
            support_radius: scene.support_radius(),
            cube_size: 0.75 * r,
            iso: 0.6,
            rest_density: scene.simulation.rest_density,
            smoothing_iters: SMOOTHING_ITERS,
            normal_smoothing_iters: NORMAL_SMOOTHING_ITERS,
        })
    }

    /// These settings with the values given replacing theirs, checked ([`Self::validate`]):
    /// what `iisph run --mesh-*` and `Simulation.surface_mesh(...)` ask for.
    pub fn overridden(self, lengths: [Option<f32>; 3], iso: Option<f32>, smoothing: [Option<u32>; 2]) -> Result<Self, Error> {
        let [particle_radius, support_radius, cube_size] = lengths;
        let s = Self {
            particle_radius: particle_radius.unwrap_or(self.particle_radius),
            support_radius: support_radius.unwrap_or(self.support_radius),
            cube_size: cube_size.unwrap_or(self.cube_size),
            iso: iso.unwrap_or(self.iso),
            smoothing_iters: smoothing[0].unwrap_or(self.smoothing_iters),
            normal_smoothing_iters: smoothing[1].unwrap_or(self.normal_smoothing_iters),
            ..self
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks overridden values: every length positive and finite, the iso value in (0, 1),
    /// a support radius of at least two particle radii (a shorter kernel sees no
    /// neighbour and the surface vanishes) and a cube no larger than the support radius
    /// (a coarser grid resolves nothing).
    pub fn validate(&self) -> Result<(), Error> {
        let lengths = [("particle radius", self.particle_radius), ("support radius", self.support_radius), ("cube size", self.cube_size)];
        for (what, v) in lengths {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Scene(format!("surface mesh: the {what} must be a positive length in metres, got {v}")));
            }
        }
        if !(self.iso > 0.0 && self.iso < 1.0) {
            return Err(Error::Scene(format!("surface mesh: the iso value is a fraction of the rest density in (0, 1), got {}", self.iso)));
        }
        if self.support_radius < 2.0 * self.particle_radius {
            return Err(Error::Scene(format!(
                "surface mesh: the support radius {} m is below two particle radii ({} m): the kernel would see no neighbour",
                self.support_radius,
                2.0 * self.particle_radius
            )));
        }
        for (what, n) in [("smoothing", self.smoothing_iters), ("normal smoothing", self.normal_smoothing_iters)] {
            if n > 1000 {
                return Err(Error::Scene(format!("surface mesh: {n} {what} iterations are more than 1000 (the default is tens)")));
            }
        }
        if self.cube_size > self.support_radius {
            return Err(Error::Scene(format!(
                "surface mesh: the cube size {} m is larger than the support radius {} m: the grid would resolve nothing",
                self.cube_size, self.support_radius
            )));
        }
        Ok(())
    }

    /// An upper estimate of the reconstruction's memory for `particles` particles, bytes:
    /// the marching-cubes grid points within a support radius of the fluid (a particle's
    /// share: a spacing cubed plus the surface shell, in cubes), each with its density and
    /// index (16 bytes), twice for splashsurf's subdomain margins.
    pub fn memory_estimate(&self, particles: usize) -> f64 {
        let per_particle = (2.0 * self.particle_radius as f64 / self.cube_size as f64).powi(3);
        let shell = (self.support_radius as f64 / self.cube_size as f64).powi(2);
        particles as f64 * (per_particle + shell) * 16.0 * 2.0
    }

    /// Refuses settings whose [`Self::memory_estimate`] for `particles` passes
    /// [`MESH_MEMORY_LIMIT`].
    pub fn check_memory(&self, particles: usize) -> Result<(), Error> {
        let need = self.memory_estimate(particles);
        if need > MESH_MEMORY_LIMIT as f64 {
            return Err(Error::Scene(format!(
                "surface mesh: a cube of {} m for {particles} particles needs about {:.1} GiB, more than the {} GiB allowed: \
                 use a larger --mesh-cube (default 0.75 particle radii)",
                self.cube_size,
                need / (1u64 << 30) as f64,
                MESH_MEMORY_LIMIT >> 30
            )));
        }
        Ok(())
    }
}

/// The most memory a surface reconstruction may need ([`MeshSettings::check_memory`]).
pub const MESH_MEMORY_LIMIT: u64 = 8 << 30;

/// A triangle mesh: vertex positions, counter-clockwise (outward) triangles, and unit
/// vertex normals (empty for the raw surface).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

impl SurfaceMesh {
    /// The enclosed volume (divergence theorem; m^3, positive for outward triangles).
    pub fn volume(&self) -> f64 {
        let v = |i: u32| Vec3::from(self.vertices[i as usize]).as_dvec3();
        self.triangles.iter().map(|t| v(t[0]).dot(v(t[1]).cross(v(t[2]))) / 6.0).sum()
    }

    /// Edges used by other than exactly two triangles (0 for a closed, manifold mesh).
    pub fn open_edges(&self) -> usize {
        let mut edges: Vec<(u32, u32)> =
            self.triangles.iter().flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]).map(|(a, b)| (a.min(b), a.max(b))).collect();
        edges.sort_unstable();
        edges.chunk_by(|a, b| a == b).filter(|run| run.len() != 2).count()
    }

    /// Writes the mesh as Wavefront OBJ (`v x y z` lines, `vn` normals if it has them, then
    /// `f a b c` or `f a//a b//b c//c`, 1-based).
    pub fn write_obj(&self, path: &Path) -> Result<(), Error> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut w = std::io::BufWriter::new(file);
        let mut write = || -> std::io::Result<()> {
            writeln!(w, "# iisph surface mesh: {} vertices, {} triangles", self.vertices.len(), self.triangles.len())?;
            for v in &self.vertices {
                writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
            }
            for n in &self.normals {
                writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
            }
            let normals = !self.normals.is_empty();
            for t in &self.triangles {
                let [a, b, c] = t.map(|i| i + 1);
                if normals {
                    writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
                } else {
                    writeln!(w, "f {a} {b} {c}")?;
                }
            }
            w.flush()
        };
        write().map_err(|e| Error::io(path, e))
    }
}

/// The surface of the fluid at positions `x` (non-finite ones left out).
pub fn reconstruct(x: &[Vec3], settings: &MeshSettings) -> Result<SurfaceMesh, Error> {
    settings.validate()?;
    settings.check_memory(x.len())?;
    let positions: Vec<Vector3<f32>> = x.iter().filter(|p| p.is_finite()).map(|p| Vector3::new(p.x, p.y, p.z)).collect();
    if positions.is_empty() {
        return Ok(SurfaceMesh::default());
    }
    let mut params = splashsurf_lib::Parameters::new(settings.particle_radius, settings.support_radius, settings.cube_size);
    params.rest_density = settings.rest_density;
    params.iso_surface_threshold = settings.iso;
    let smooth = settings.smoothing_iters > 0;
    // The smoothing weights need every particle's neighbours.
    params.global_neighborhood_list = smooth;
    let mut surface = splashsurf_lib::reconstruct_surface::<i64, f32>(&positions, &params)
        .map_err(|e| Error::Scene(format!("surface mesh: the reconstruction failed: {e}")))?;
    let normals = if smooth { smooth_surface(&mut surface, &positions, settings)? } else { Vec::new() };
    let mesh = &surface.mesh;
    let too_many = mesh.vertices.len() > u32::MAX as usize;
    if too_many {
        return Err(Error::Scene(format!("surface mesh: {} vertices are more than an OBJ index of u32 holds here", mesh.vertices.len())));
    }
    Ok(SurfaceMesh {
        vertices: mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        triangles: mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect(),
        normals: normals.iter().map(|n| [n.x, n.y, n.z]).collect(),
    })
}

/// The post-processing of the module docs, in place on `surface`'s mesh; returns its
/// smoothed unit vertex normals.
fn smooth_surface(
    surface: &mut splashsurf_lib::SurfaceReconstruction<i64, f32>,
    x: &[Vector3<f32>],
    settings: &MeshSettings,
) -> Result<Vec<Vector3<f32>>, Error> {
    use splashsurf_lib::postprocessing as post;
    let missing = || Error::Scene("surface mesh: the reconstruction returned no particle densities or neighbours".into());
    let (densities, neighbours) =
        (surface.particle_densities.as_ref().ok_or_else(missing)?, surface.particle_neighbors.as_ref().ok_or_else(missing)?);
    // Each particle's distance-weighted neighbour count, interpolated to the vertices.
    let r2 = settings.support_radius * settings.support_radius;
    let count: Vec<f32> = {
        use rayon::prelude::*;
        neighbours
            .par_iter()
            .enumerate()
            .map(|(i, nl)| nl.iter().map(|&j| 1.0 - ((x[i] - x[j]).norm_squared() / r2).min(1.0)).sum())
            .collect()
    };
    let mass = settings.rest_density * 4.0 / 3.0 * std::f32::consts::PI * settings.particle_radius.powi(3);
    let interpolator = splashsurf_lib::sph_interpolation::SphInterpolator::new(x, densities, mass, settings.support_radius);
    let connectivity = post::marching_cubes_cleanup(&mut surface.mesh, &surface.grid, None, 5, false);
    let weights: Vec<f32> = interpolator
        .interpolate_scalar_quantity(&count, &surface.mesh.vertices, true)
        .iter()
        .map(|n| (n.max(0.0) / SMOOTHING_WEIGHT_NORMALIZATION).min(1.0))
        .map(|s| s * s * s * (s * (6.0 * s - 15.0) + 10.0))
        .collect();
    // Taubin's lambda|mu smoothing (1995): each iteration a shrinking Laplacian step and an
    // inflating one, a low-pass filter that keeps the volume (plain Laplacian steps shrank
    // a block by 4 % in 25 iterations).
    for _ in 0..settings.smoothing_iters {
        post::par_laplacian_smoothing_inplace(&mut surface.mesh, &connectivity, 1, TAUBIN.0, &weights);
        post::par_laplacian_smoothing_inplace(&mut surface.mesh, &connectivity, 1, TAUBIN.1, &weights);
    }
    let mut normals: Vec<Vector3<f32>> = surface.mesh.par_vertex_normals().iter().map(|n| n.into_inner()).collect();
    post::par_laplacian_smoothing_normals_inplace(&mut normals, &connectivity, settings.normal_smoothing_iters as usize);
    Ok(normals)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of 20 x 10 x 15 particles on the lattice, spacing `s`, from the origin, each
    /// moved by up to `jitter` spacings along each axis (a fixed pseudo-random pattern: the
    /// disorder of a settled fluid, which the perfect lattice lacks).
    fn block(s: f32, jitter: f32) -> Vec<Vec3> {
        let noise = |n: u32| {
            let h = n.wrapping_mul(0x9E37_79B9).rotate_left(13).wrapping_mul(0x85EB_CA6B);
            (h >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        (0..15)
            .flat_map(|k| (0..10).flat_map(move |j| (0..20).map(move |i| (i, j, k))))
            .enumerate()
            .map(|(n, (i, j, k))| {
                let d = Vec3::new(noise(3 * n as u32), noise(3 * n as u32 + 1), noise(3 * n as u32 + 2)) * jitter;
                (Vec3::new(i as f32, j as f32, k as f32) + 0.5 + d) * s
            })
            .collect()
    }

    /// The jitter of the smoothness test's block, spacings.
    const JITTER: f32 = 0.15;

    fn settings(s: f32, smoothing_iters: u32) -> MeshSettings {
        MeshSettings {
            particle_radius: 0.5 * s,
            support_radius: 2.0 * s,
            cube_size: 0.375 * s,
            iso: 0.6,
            rest_density: 1000.0,
            smoothing_iters,
            normal_smoothing_iters: NORMAL_SMOOTHING_ITERS,
        }
    }

    /// A block of fluid at rest, free in space: its mesh, raw and smoothed, is closed
    /// (every edge shared by two triangles) and encloses the block's volume (N spacing^3)
    /// within 5 % raw and 2 % smoothed; its triangles face outwards (positive volume).
    #[test]
    fn a_block_at_rest_is_closed_and_holds_its_volume() {
        let s = 0.05f32;
        let x = block(s, 0.0);
        let block_volume = x.len() as f64 * (s as f64).powi(3);
        for (iters, tolerance) in [(0, 0.05), (SMOOTHING_ITERS, 0.02)] {
            let mesh = reconstruct(&x, &settings(s, iters)).unwrap();
            eprintln!(
                "{iters} smoothing iterations: {} vertices, {} triangles, volume {:.5} m^3 (block {block_volume:.5}, {:+.2} %)",
                mesh.vertices.len(),
                mesh.triangles.len(),
                mesh.volume(),
                100.0 * (mesh.volume() / block_volume - 1.0)
            );
            assert!(!mesh.triangles.is_empty());
            assert_eq!(mesh.open_edges(), 0, "the mesh has open edges");
            assert!(
                (mesh.volume() / block_volume - 1.0).abs() < tolerance,
                "volume {} m^3 against the block's {block_volume}",
                mesh.volume()
            );
            assert_eq!(mesh.normals.len(), if iters > 0 { mesh.vertices.len() } else { 0 });
        }
    }

    /// The same block with its particles jittered, on its faces away from the edges (more
    /// than two spacings in from every edge of the face): the smoothed mesh's vertex
    /// normals lie within 5 degrees of the face's normal at the 99th percentile and within
    /// 2 on average, and its triangles lean less than the raw surface's, whose blobs, one
    /// per particle, lean by 6.7 degrees on average (the output has the numbers). Would fail
    /// if the smoothing were not applied or the normals were not the surface's.
    #[test]
    fn a_block_at_rest_has_flat_faces_once_smoothed() {
        let s = 0.05f32;
        let x = block(s, JITTER);
        let size = Vec3::new(20.0, 10.0, 15.0) * s;
        // The face a point lies on, away from the edges: its outward normal.
        let face = |p: Vec3| -> Option<Vec3> {
            let inner = |p: Vec3, axis: usize| (0..3).filter(|&a| a != axis).all(|a| p[a] > 2.0 * s && p[a] < size[a] - 2.0 * s);
            (0..3).find_map(|a| {
                let n = Vec3::AXES[a];
                if (p[a] - size[a]).abs() < 0.5 * s && inner(p, a) {
                    Some(n)
                } else if p[a].abs() < 0.5 * s && inner(p, a) {
                    Some(-n)
                } else {
                    None
                }
            })
        };
        let degrees = |a: Vec3, b: Vec3| a.normalize().dot(b).clamp(-1.0, 1.0).acos().to_degrees();
        let triangle_tilt = |mesh: &SurfaceMesh| {
            let tilts: Vec<f32> = mesh
                .triangles
                .iter()
                .filter_map(|t| {
                    let [a, b, c] = t.map(|i| Vec3::from(mesh.vertices[i as usize]));
                    face((a + b + c) / 3.0).map(|n| degrees((b - a).cross(c - a), n))
                })
                .collect();
            tilts.iter().sum::<f32>() / tilts.len() as f32
        };
        let raw = reconstruct(&x, &settings(s, 0)).unwrap();
        let smooth = reconstruct(&x, &settings(s, SMOOTHING_ITERS)).unwrap();
        let mut vertex_tilt: Vec<f32> = smooth
            .vertices
            .iter()
            .zip(&smooth.normals)
            .filter_map(|(&v, &n)| face(Vec3::from(v)).map(|f| degrees(Vec3::from(n), f)))
            .collect();
        vertex_tilt.sort_by(f32::total_cmp);
        let p99 = vertex_tilt[vertex_tilt.len() * 99 / 100];
        let mean = vertex_tilt.iter().sum::<f32>() / vertex_tilt.len() as f32;
        let (raw_tilt, smooth_tilt) = (triangle_tilt(&raw), triangle_tilt(&smooth));
        eprintln!(
            "face triangles' mean tilt: raw {raw_tilt:.2} degrees, smoothed {smooth_tilt:.2}; smoothed vertex normals: mean {mean:.2}, 99th percentile {p99:.2} degrees over {} vertices",
            vertex_tilt.len()
        );
        assert!(vertex_tilt.len() > 100, "too few face vertices: {}", vertex_tilt.len());
        assert!(
            p99 < 5.0 && mean < 2.0,
            "smoothed vertex normals {mean:.2} on average, {p99:.2} at the 99th percentile, degrees off the faces"
        );
        assert!(smooth_tilt < raw_tilt, "smoothing made the faces no flatter: {smooth_tilt:.2} against {raw_tilt:.2} degrees");
    }

    #[test]
    fn bad_settings_and_2d_scenes_are_refused() {
        let scene = Scene::load("hydrostatic_2d", &[]).unwrap();
        assert!(MeshSettings::for_scene(&scene).unwrap_err().to_string().contains("is 2D"));
        let ok = MeshSettings::for_scene(&Scene::load("hydrostatic", &[]).unwrap()).unwrap();
        assert!(MeshSettings { cube_size: 0.0, ..ok }.validate().unwrap_err().to_string().contains("cube size"));
        assert!(MeshSettings { iso: 1.5, ..ok }.validate().unwrap_err().to_string().contains("iso value"));
    }
}
