//! Surface meshes of the fluid, for Blender, ParaView and renderers that want water, not
//! spheres: the free surface reconstructed by `splashsurf_lib` (InteractiveComputerGraphics,
//! the SPlisHSPlasH group) with marching cubes over the SPH density of the particles, and
//! written as Wavefront OBJ (`frame_NNNNN.obj`: vertices and triangles, which both open).
//!
//! The reconstruction's parameters default from the scene ([`MeshSettings::for_scene`]):
//! particle radius half a spacing, the kernel's compact support the solver's support
//! radius (two spacings), marching cubes of 0.75 particle radii, iso value 0.6 of the rest
//! density (splashsurf's default). Each can be overridden.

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
}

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
        })
    }

    /// These settings with the values given replacing theirs, checked ([`Self::validate`]):
    /// what `iisph run --mesh-*` and `Simulation.surface_mesh(...)` ask for.
    pub fn overridden(
        self,
        particle_radius: Option<f32>,
        support_radius: Option<f32>,
        cube_size: Option<f32>,
        iso: Option<f32>,
    ) -> Result<Self, Error> {
        let s = Self {
            particle_radius: particle_radius.unwrap_or(self.particle_radius),
            support_radius: support_radius.unwrap_or(self.support_radius),
            cube_size: cube_size.unwrap_or(self.cube_size),
            iso: iso.unwrap_or(self.iso),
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

/// A triangle mesh: vertex positions and counter-clockwise (outward) triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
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

    /// Writes the mesh as Wavefront OBJ (`v x y z` lines, then `f a b c`, 1-based).
    pub fn write_obj(&self, path: &Path) -> Result<(), Error> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut w = std::io::BufWriter::new(file);
        let mut write = || -> std::io::Result<()> {
            writeln!(w, "# iisph surface mesh: {} vertices, {} triangles", self.vertices.len(), self.triangles.len())?;
            for v in &self.vertices {
                writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
            }
            for t in &self.triangles {
                writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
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
    let surface = splashsurf_lib::reconstruct_surface::<i64, f32>(&positions, &params)
        .map_err(|e| Error::Scene(format!("surface mesh: the reconstruction failed: {e}")))?;
    let mesh = &surface.mesh;
    let too_many = mesh.vertices.len() > u32::MAX as usize;
    if too_many {
        return Err(Error::Scene(format!("surface mesh: {} vertices are more than an OBJ index of u32 holds here", mesh.vertices.len())));
    }
    Ok(SurfaceMesh {
        vertices: mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        triangles: mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of fluid at rest, free in space (20 x 10 x 15 particles on the lattice): its
    /// mesh is closed (every edge shared by two triangles) and encloses the block's volume
    /// (N spacing^3) within 5 %; its triangles face outwards (positive volume).
    #[test]
    fn a_block_at_rest_is_closed_and_holds_its_volume() {
        let s = 0.05f32;
        let x: Vec<Vec3> = (0..15)
            .flat_map(|k| (0..10).flat_map(move |j| (0..20).map(move |i| (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s)))
            .collect();
        let settings =
            MeshSettings { particle_radius: 0.5 * s, support_radius: 2.0 * s, cube_size: 0.375 * s, iso: 0.6, rest_density: 1000.0 };
        let mesh = reconstruct(&x, &settings).unwrap();
        let block = x.len() as f64 * (s as f64).powi(3);
        eprintln!(
            "{} vertices, {} triangles, volume {:.5} m^3 (block {block:.5})",
            mesh.vertices.len(),
            mesh.triangles.len(),
            mesh.volume()
        );
        assert!(!mesh.triangles.is_empty());
        assert_eq!(mesh.open_edges(), 0, "the mesh has open edges");
        assert!((mesh.volume() / block - 1.0).abs() < 0.05, "volume {} m^3 against the block's {block}", mesh.volume());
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
