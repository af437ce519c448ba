//! The shape of an `[[obstacle]]`: its box, or the sphere, cylinder or mesh inscribed in it.
//!
//! A box is lined on the fluid's lattice as it always was (`Scene::build`). A sphere or a
//! cylinder (2D: a disc, a sphere in the plane) is sampled on its own surface instead:
//! `wall_layers` shells at depths `(k + 1/2)` spacings under the surface, each with points
//! about a spacing apart (a Fibonacci lattice on a sphere, rings on a cylinder and discs on
//! its caps), so the water meets a smooth wall rather than a staircase; the Akinci volumes
//! (`passes::compute_boundary_volume`) weigh the uneven sampling as they weigh corners.
//! A closed triangle mesh (`scene/mesh.rs`) is sampled the same way: points about a spacing
//! apart on its triangles, moved inward by the layers' depths along their normals.
//! A curved or mesh obstacle may sit inside a fluid block: the block's particles closer
//! than half a spacing to its surface, or inside it, are left out.

use super::mesh::{self, Polygon, TriMesh};
use super::{Obstacle, Scene, Shape};
use glam::{DVec3, Vec3};
use std::f64::consts::PI;

/// An obstacle's solid as the build, the checks, the probes and the pictures see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solid {
    pub shape: Shape,
    /// Its box, scaled (`Scene::extent`; in 2D one spacing deep about z = 0).
    pub lo: Vec3,
    pub hi: Vec3,
    /// The axis of a cylinder (0, 1, 2); a 2D sphere, a disc, is a cylinder along z (2),
    /// a 3D sphere has 1.
    pub axis: usize,
    /// A mesh obstacle's mesh (read once per file; None where it could not be read, which
    /// the scene's checks refuse).
    pub mesh: Option<&'static TriMesh>,
    /// A polygon obstacle's polygon (None where its corners are refused by the checks).
    pub polygon: Option<&'static Polygon>,
}

impl Solid {
    pub fn centre(&self) -> Vec3 {
        0.5 * (self.lo + self.hi)
    }

    /// Whether it is sampled on its own surface rather than on the lattice: round across
    /// `axis` (a sphere, a cylinder, a disc), a mesh or a polygon.
    pub fn is_curved(&self) -> bool {
        self.shape != Shape::Box
    }

    /// The two axes across a cylinder's (or a disc's) axis.
    fn across(&self) -> (usize, usize) {
        ((self.axis + 1) % 3, (self.axis + 2) % 3)
    }

    /// The radius of a sphere or cylinder: half the box's side across the axis (the mean
    /// of the sides, which the checks require equal; a 3D sphere's, of all three).
    pub fn radius(&self) -> f32 {
        let e = self.hi - self.lo;
        if self.shape == Shape::Sphere && !self.is_disc() {
            return (e.x + e.y + e.z) / 6.0;
        }
        let (u, w) = self.across();
        0.25 * (e[u] + e[w])
    }

    /// Whether a disc: a sphere of a 2D scene ([`Scene::solid`] gives it axis z).
    fn is_disc(&self) -> bool {
        self.shape == Shape::Sphere && self.axis == 2
    }

    /// Whether `x` lies inside the solid grown by `margin` (a box: inside the box grown).
    pub fn holds(&self, x: Vec3, margin: f32) -> bool {
        let c = self.centre();
        let r = self.radius() + margin;
        // Every solid lies in its box: a box is it, a mesh or polygon is tested only inside.
        let in_box = x.cmpge(self.lo - margin).all() && x.cmple(self.hi + margin).all();
        match self.shape {
            Shape::Box => in_box,
            Shape::Polygon => self.polygon.is_some_and(|poly| {
                let p = DVec3::new(x.x as f64, x.y as f64, 0.0);
                in_box
                    && (mesh::inside_2d(poly.placed(self.lo, self.hi), p)
                        || poly.placed(self.lo, self.hi).any(|e| mesh::distance_2d(e, p) < margin as f64))
            }),
            Shape::Mesh => self.mesh.is_some_and(|m| {
                let p = x.as_dvec3();
                in_box
                    && (mesh::winding(m.placed(self.lo, self.hi), p) > 0.5
                        || m.placed(self.lo, self.hi).any(|t| mesh::distance(&t, p) < margin as f64))
            }),
            Shape::Sphere if !self.is_disc() => (x - c).length_squared() < r * r,
            _ => {
                let (u, w) = self.across();
                let (du, dw) = (x[u] - c[u], x[w] - c[w]);
                let half = 0.5 * (self.hi[self.axis] - self.lo[self.axis]) + margin;
                du * du + dw * dw < r * r && (self.is_disc() || (x[self.axis] - c[self.axis]).abs() < half)
            }
        }
    }

    /// The boundary samples of a sphere, cylinder, disc, mesh or polygon: `layers` shells,
    /// spacing `s` apart, the first half a spacing under the surface (a box: none; it is
    /// lined on the lattice by `Scene::build`).
    pub fn samples(&self, s: f32, layers: u32) -> Vec<Vec3> {
        let (c, r, s) = (self.centre().as_dvec3(), self.radius() as f64, s as f64);
        let mut out = Vec::new();
        let depth = |k: u32| r - (k as f64 + 0.5) * s;
        match self.shape {
            Shape::Box => {}
            Shape::Mesh => {
                let tris: Vec<[DVec3; 3]> = self.mesh.map_or(Vec::new(), |m| m.placed(self.lo, self.hi).collect());
                out = mesh::samples(&tris, s, layers);
            }
            Shape::Polygon => {
                let edges: Vec<[DVec3; 2]> = self.polygon.map_or(Vec::new(), |p| p.placed(self.lo, self.hi).collect());
                out = mesh::samples_2d(&edges, s, layers);
            }
            Shape::Sphere if !self.is_disc() => {
                for k in 0..layers {
                    let rk = depth(k);
                    if rk < 0.25 * s {
                        out.push(c);
                        break;
                    }
                    let n = ((4.0 * PI * rk * rk) / (s * s)).round().max(1.0) as usize;
                    // The Fibonacci lattice: n points of equal area each.
                    let golden = PI * (3.0 - 5f64.sqrt());
                    out.extend((0..n).map(|i| {
                        let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                        let (ring, phi) = ((1.0 - y * y).max(0.0).sqrt(), golden * i as f64);
                        c + rk * DVec3::new(ring * phi.cos(), y, ring * phi.sin())
                    }));
                }
            }
            _ => {
                let (a, (u, w)) = (self.axis, self.across());
                // Stations along the axis: the disc's one plane, or a cylinder's rings.
                let (lo, len) = (self.lo[a] as f64, (self.hi[a] - self.lo[a]) as f64);
                let stations: Vec<f64> = if self.is_disc() {
                    vec![c[a]]
                } else {
                    let m = (len / s).round().max(1.0) as usize;
                    (0..m).map(|j| lo + (j as f64 + 0.5) * len / m as f64).collect()
                };
                let point = |t: f64, rho: f64, phi: f64| {
                    let mut p = c;
                    (p[a], p[u], p[w]) = (t, c[u] + rho * phi.cos(), c[w] + rho * phi.sin());
                    p
                };
                let ring = |t: f64, rho: f64, stagger: f64, out: &mut Vec<DVec3>| {
                    let n = (2.0 * PI * rho / s).round().max(1.0) as usize;
                    let step = 2.0 * PI / n as f64;
                    out.extend((0..n).map(|i| point(t, rho, (i as f64 + stagger) * step)));
                };
                for (j, &t) in stations.iter().enumerate() {
                    for k in 0..layers {
                        let rk = depth(k);
                        if rk < 0.25 * s {
                            out.push(point(t, 0.0, 0.0));
                            break;
                        }
                        ring(t, rk, 0.5 * (j % 2) as f64, &mut out);
                    }
                }
                if !self.is_disc() {
                    // The caps, inside the side's shells: rings a spacing apart.
                    let inner = r - layers as f64 * s;
                    for k in 0..layers.min(((len / s).round() as u32).div_ceil(2)) {
                        for t in [lo + (k as f64 + 0.5) * s, lo + len - (k as f64 + 0.5) * s] {
                            out.push(point(t, 0.0, 0.0));
                            let mut rho = s;
                            while rho < inner + 0.25 * s {
                                ring(t, rho, 0.0, &mut out);
                                rho += s;
                            }
                        }
                    }
                }
            }
        }
        out.into_iter().map(|p| p.as_vec3()).collect()
    }

    /// The surface as triangles for pictures: `(position, outward normal)`, three per
    /// triangle (a box: none; the renderer draws boxes itself).
    pub fn triangles(&self) -> Vec<(Vec3, Vec3)> {
        let (c, r) = (self.centre(), self.radius());
        let mut out = Vec::new();
        let mut tri = |p: [Vec3; 3], n: [Vec3; 3]| out.extend(p.into_iter().zip(n));
        match self.shape {
            Shape::Box => {}
            Shape::Polygon => {
                // The prism one spacing deep about z = 0 (as the 2D boxes are drawn): its
                // sides, and its faces as fans from the corners' mean (exact for convex
                // polygons; a concave one's front face may show fan triangles outside it).
                let edges: Vec<[DVec3; 2]> = self.polygon.map_or(Vec::new(), |p| p.placed(self.lo, self.hi).collect());
                let (z0, z1) = (self.lo.z, self.hi.z);
                let at = |p: DVec3, z: f32| Vec3::new(p.x as f32, p.y as f32, z);
                let mid = edges.iter().map(|e| e[0]).sum::<DVec3>() / edges.len().max(1) as f64;
                for &[a, b] in &edges {
                    let d = b - a;
                    let n = Vec3::new(d.y as f32, -d.x as f32, 0.0).normalize_or_zero();
                    tri([at(a, z0), at(b, z0), at(b, z1)], [n; 3]);
                    tri([at(a, z0), at(b, z1), at(a, z1)], [n; 3]);
                    tri([at(mid, z1), at(a, z1), at(b, z1)], [Vec3::Z; 3]);
                    tri([at(mid, z0), at(b, z0), at(a, z0)], [-Vec3::Z; 3]);
                }
            }
            Shape::Mesh => {
                for t in self.mesh.into_iter().flat_map(|m| m.placed(self.lo, self.hi)) {
                    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero().as_vec3();
                    tri(t.map(|p| p.as_vec3()), [n; 3]);
                }
            }
            Shape::Sphere if !self.is_disc() => {
                let (slices, stacks) = (32, 16);
                let at = |i: usize, j: usize| {
                    let (theta, phi) = (PI * j as f64 / stacks as f64, 2.0 * PI * i as f64 / slices as f64);
                    DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()).as_vec3()
                };
                for j in 0..stacks {
                    for i in 0..slices {
                        let [a, b, d, e] = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                        tri([c + r * a, c + r * d, c + r * b], [a, d, b]);
                        tri([c + r * a, c + r * e, c + r * d], [a, e, d]);
                    }
                }
            }
            _ => {
                let (a, (u, w)) = (self.axis, self.across());
                let segments = 48;
                let dir = |i: usize| {
                    let phi = 2.0 * PI * i as f64 / segments as f64;
                    let mut d = Vec3::ZERO;
                    (d[u], d[w]) = (phi.cos() as f32, phi.sin() as f32);
                    d
                };
                let (mut bottom, mut top) = (c, c);
                (bottom[a], top[a]) = (self.lo[a], self.hi[a]);
                let mut axis = Vec3::ZERO;
                axis[a] = 1.0;
                for i in 0..segments {
                    let (d0, d1) = (dir(i), dir(i + 1));
                    let [p0, p1, q0, q1] = [bottom + r * d0, bottom + r * d1, top + r * d0, top + r * d1];
                    tri([p0, p1, q1], [d0, d1, d1]);
                    tri([p0, q1, q0], [d0, d1, d0]);
                    tri([top, q0, q1], [axis; 3]);
                    tri([bottom, p1, p0], [-axis; 3]);
                }
            }
        }
        out
    }
}

impl Scene {
    /// Obstacle `o`'s solid.
    pub fn solid(&self, o: &Obstacle) -> Solid {
        let (lo, hi) = self.extent(o.min, o.max);
        // A sphere has no axis key: z in 2D (a disc), y in 3D.
        let axis = match (o.shape, o.axis.as_deref()) {
            (Shape::Sphere, _) if self.is_planar() => 2,
            (Shape::Sphere, _) => 1,
            (_, Some("x")) => 0,
            (_, Some("z")) => 2,
            _ => 1,
        };
        let mesh = match (o.shape, &o.mesh) {
            (Shape::Mesh, Some(path)) => mesh::load(std::path::Path::new(path)).ok(),
            _ => None,
        };
        let polygon = match (o.shape, &o.corners) {
            (Shape::Polygon, Some(c)) => mesh::polygon(c).ok(),
            _ => None,
        };
        Solid { shape: o.shape, lo, hi, axis, mesh, polygon }
    }

    /// The solids of the obstacles sampled on their own surface (all but boxes).
    pub fn curved_solids(&self) -> Vec<Solid> {
        self.obstacles.iter().map(|o| self.solid(o)).filter(Solid::is_curved).collect()
    }

    /// What is wrong with obstacle `k`'s shape, if anything: a sphere in a box that is no
    /// cube (2D: square), a cylinder whose box is not round across its axis or in a 2D
    /// scene, an axis on anything but a cylinder, a diameter under two spacings.
    pub(super) fn check_shape(&self, k: usize, o: &Obstacle) -> Result<(), String> {
        let solid = self.solid(o);
        let e = solid.hi - solid.lo;
        let s = self.simulation.spacing;
        let equal = |a: f32, b: f32| (a - b).abs() <= 1e-3 * a.max(b);
        if o.axis.is_some() && o.shape != Shape::Cylinder {
            return Err(format!("obstacle {k}: axis applies to a cylinder only"));
        }
        if o.mesh.is_some() != (o.shape == Shape::Mesh) {
            return Err(format!("obstacle {k}: shape = \"mesh\" and a mesh file go together (mesh = \"part.obj\")"));
        }
        if o.corners.is_some() != (o.shape == Shape::Polygon) {
            return Err(format!("obstacle {k}: shape = \"polygon\" and its corners go together (corners = [[0, 0], [1, 0], [0, 1]])"));
        }
        match o.shape {
            Shape::Box => return Ok(()),
            Shape::Polygon if !self.is_planar() => {
                return Err(format!("obstacle {k}: a polygon needs a 2D scene (in 3D use shape = \"mesh\")"));
            }
            Shape::Polygon => {
                mesh::polygon(o.corners.as_deref().unwrap_or_default()).map_err(|e| format!("obstacle {k}: {e}"))?;
                if e.x.min(e.y) < 2.0 * s - 1e-3 * s {
                    return Err(format!("obstacle {k}: a polygon's box must be at least two spacings ({} m) along x and y", 2.0 * s));
                }
                return Ok(());
            }
            Shape::Mesh if self.is_planar() => {
                return Err(format!("obstacle {k}: a mesh needs a 3D scene (2D polygons are not supported yet)"));
            }
            Shape::Mesh => {
                let path = o.mesh.as_deref().unwrap_or_default();
                mesh::load(std::path::Path::new(path)).map_err(|e| format!("obstacle {k}: mesh {e}"))?;
                if e.min_element() < 2.0 * s - 1e-3 * s {
                    return Err(format!("obstacle {k}: a mesh's box must be at least two spacings ({} m) along every axis", 2.0 * s));
                }
                return Ok(());
            }
            Shape::Sphere if self.is_planar() => {
                if !equal(e.x, e.y) {
                    return Err(format!("obstacle {k}: a sphere (a disc in 2D) needs a square box, not {} x {} m", e.x, e.y));
                }
            }
            Shape::Sphere => {
                if !(equal(e.x, e.y) && equal(e.y, e.z)) {
                    return Err(format!("obstacle {k}: a sphere needs a cube box, not {} x {} x {} m", e.x, e.y, e.z));
                }
            }
            Shape::Cylinder if self.is_planar() => {
                return Err(format!("obstacle {k}: a cylinder needs a 3D scene (in 2D a disc is shape = \"sphere\")"));
            }
            Shape::Cylinder => {
                if let Some(a) = o.axis.as_deref().filter(|a| !["x", "y", "z"].contains(a)) {
                    return Err(format!("obstacle {k}: axis must be x, y or z, got `{a}`"));
                }
                let (u, w) = solid.across();
                if !equal(e[u], e[w]) {
                    return Err(format!("obstacle {k}: a cylinder needs a box square across its axis, not {} x {} m", e[u], e[w]));
                }
            }
        }
        if 2.0 * solid.radius() < 2.0 * s - 1e-3 * s {
            return Err(format!("obstacle {k}: its diameter {} m is under two spacings ({} m)", 2.0 * solid.radius(), 2.0 * s));
        }
        Ok(())
    }
}
