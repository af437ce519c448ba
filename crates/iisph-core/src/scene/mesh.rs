//! A closed triangle mesh for `shape = "mesh"` obstacles, read from OBJ (`tobj`) or STL
//! (`stl_io`), welded, checked closed and turned outward, its vertices stored in the unit
//! cube of its own bounding box (the obstacle's box gives its place and size); and its 2D
//! twin, the simple polygon of `shape = "polygon"`, checked and turned counter-clockwise.
//!
//! Meshes are read once per file (path, size and modification time) and kept for the
//! process: a scene is plain data and asks for its obstacles' solids many times.

use glam::{DVec3, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// A welded, closed, outward triangle mesh in the unit cube of its bounding box.
#[derive(Debug, PartialEq)]
pub struct TriMesh {
    /// Vertices, each coordinate in [0, 1] across the mesh's bounding box.
    pub vertices: Vec<Vec3>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// The bounding box's sides in the file's units (its proportions).
    pub extent: Vec3,
}

/// Values made once per key and kept for the process.
type Interned<K, T> = Mutex<Option<HashMap<K, &'static T>>>;

/// The value of `key` in `cache`, made by `make` the first time (a failure is not kept).
fn intern<K: std::hash::Hash + Eq, T>(
    cache: &Interned<K, T>,
    key: K,
    make: impl FnOnce() -> Result<T, String>,
) -> Result<&'static T, String> {
    let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
    let map = cache.get_or_insert_with(HashMap::new);
    if let Some(v) = map.get(&key) {
        return Ok(v);
    }
    let v: &'static T = Box::leak(Box::new(make()?));
    map.insert(key, v);
    Ok(v)
}

/// The mesh in `path` (read on first use, then shared), or why it cannot be used.
pub fn load(path: &Path) -> Result<&'static TriMesh, String> {
    static CACHE: Interned<(PathBuf, u64, Option<std::time::SystemTime>), TriMesh> = Mutex::new(None);
    let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
    intern(&CACHE, (path.to_path_buf(), meta.len(), meta.modified().ok()), || {
        let (positions, triangles) = read(path)?;
        build(&positions, &triangles).map_err(|e| format!("{}: {e}", path.display()))
    })
}

/// Positions and triangles of an OBJ (every object in it) or an STL file, by extension.
fn read(path: &Path) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    match ext.as_str() {
        "obj" => {
            let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
            let (models, _) = tobj::load_obj(path, &options).map_err(|e| fail(&e))?;
            let (mut positions, mut triangles) = (Vec::new(), Vec::new());
            for m in &models {
                let base = positions.len() as u32;
                positions.extend(m.mesh.positions.chunks_exact(3).map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)));
                triangles.extend(m.mesh.indices.chunks_exact(3).map(|t| [base + t[0], base + t[1], base + t[2]]));
            }
            Ok((positions, triangles))
        }
        "stl" => {
            let mut file = std::fs::File::open(path).map_err(|e| fail(&e))?;
            let stl = stl_io::read_stl(&mut file).map_err(|e| fail(&e))?;
            let positions = stl.vertices.iter().map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)).collect();
            let triangles = stl.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect();
            Ok((positions, triangles))
        }
        _ => Err(format!("{}: a mesh must be an .obj or .stl file", path.display())),
    }
}

/// Welds equal positions, drops degenerate triangles, checks that every edge joins
/// exactly two triangles in opposite directions (closed and consistently wound) and turns
/// the mesh outward (positive signed volume).
fn build(positions: &[DVec3], triangles: &[[u32; 3]]) -> Result<TriMesh, String> {
    if triangles.is_empty() {
        return Err("the mesh has no triangles".into());
    }
    if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i as usize >= positions.len())) {
        return Err(format!("a triangle indexes vertex {} of {}", t.iter().max().unwrap(), positions.len()));
    }
    let (lo, hi) = positions.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let extent = hi - lo;
    if !extent.is_finite() || extent.min_element() <= 0.0 {
        return Err(format!("the mesh is flat or not finite (its box is {} x {} x {})", extent.x, extent.y, extent.z));
    }
    // Weld: positions equal to a millionth of the box's largest side are one vertex.
    let quantum = 1e-6 * extent.max_element();
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut welded: Vec<DVec3> = Vec::new();
    let remap: Vec<u32> = positions
        .iter()
        .map(|&p| {
            let q = ((p - lo) / quantum).round();
            *index.entry([q.x as i64, q.y as i64, q.z as i64]).or_insert_with(|| {
                welded.push(p);
                welded.len() as u32 - 1
            })
        })
        .collect();
    let mut tris: Vec<[u32; 3]> =
        triangles.iter().map(|t| t.map(|i| remap[i as usize])).filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
    // Each directed edge once, and its reverse once.
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &tris {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *edges.entry((a, b)).or_default() += 1;
        }
    }
    let at = |i: u32| welded[i as usize];
    for (&(a, b), &n) in &edges {
        let back = edges.get(&(b, a)).copied().unwrap_or(0);
        if n != 1 || back != 1 {
            let (pa, pb) = (at(a), at(b));
            let what = if n + back == 1 {
                "belongs to one triangle only (the mesh is not closed)".to_string()
            } else if back == 0 || n > 1 {
                format!("is used {} times in one direction and {back} in the other (the triangles are not wound consistently, or more than two meet)", n)
            } else {
                "is not shared by exactly two triangles".into()
            };
            return Err(format!("the edge ({:.4}, {:.4}, {:.4}) - ({:.4}, {:.4}, {:.4}) {what}", pa.x, pa.y, pa.z, pb.x, pb.y, pb.z));
        }
    }
    let volume: f64 = tris.iter().map(|t| at(t[0]).dot(at(t[1]).cross(at(t[2])))).sum::<f64>() / 6.0;
    if volume < 0.0 {
        tris.iter_mut().for_each(|t| t.swap(1, 2));
    }
    let vertices = welded.iter().map(|&p| ((p - lo) / extent).as_vec3()).collect();
    Ok(TriMesh { vertices, triangles: tris, extent: extent.as_vec3() })
}

impl TriMesh {
    /// The triangles placed in the box `lo`..`hi` (each axis scaled to fill it).
    pub fn placed(&self, lo: Vec3, hi: Vec3) -> impl Iterator<Item = [DVec3; 3]> + '_ {
        let (lo, e) = (lo.as_dvec3(), (hi - lo).as_dvec3());
        self.triangles.iter().map(move |t| t.map(|i| lo + self.vertices[i as usize].as_dvec3() * e))
    }
}

/// The winding number of the placed triangles about `x` (1 inside a closed outward mesh,
/// 0 outside; van Oosterom and Strackee's solid angle per triangle).
pub fn winding(tris: impl Iterator<Item = [DVec3; 3]>, x: DVec3) -> f64 {
    let mut sum = 0.0;
    for t in tris {
        let [a, b, c] = t.map(|p| p - x);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        sum += 2.0 * num.atan2(den);
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// The distance from `x` to triangle `t` (Ericson, Real-Time Collision Detection 5.1.5).
pub fn distance(t: &[DVec3; 3], x: DVec3) -> f64 {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, x - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = x - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (x - (a + ab * (d1 / (d1 - d3)))).length();
    }
    let cp = x - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (x - (a + ac * (d2 / (d2 - d6)))).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return (x - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).length();
    }
    let denom = 1.0 / (va + vb + vc);
    (x - (a + ab * (vb * denom) + ac * (vc * denom))).length()
}

/// Points about `s` apart on the placed triangles, then `layers` copies moved inward by
/// `(k + 1/2) s` along their triangle's normal, each layer thinned to points at least
/// 0.70 s apart (random sequential adsorption from area-proportional candidates in a fixed
/// low-discrepancy order). That is about 1.2 points per s^2, denser than the sphere's
/// shells (1 per s^2): at 0.78 s (1 per s^2) the largest gaps were 0.83 s against the
/// Fibonacci lattice's 0.76 and a submerged mesh sphere read 2.4 % less buoyancy than the
/// built-in one; at 0.70 s both read 0.993-0.994 of their rho0 g V (tests/shapes.rs). The
/// Akinci volumes weigh the denser sampling. Deterministic.
pub fn samples(tris: &[[DVec3; 3]], s: f64, layers: u32) -> Vec<DVec3> {
    let area: f64 = tris.iter().map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()).sum();
    // Ten candidates per wanted point, spread over the triangles by area.
    let wanted = 10.0 * area / (s * s);
    let mut candidates: Vec<(DVec3, DVec3)> = Vec::new();
    let (mut carried, mut k) = (0.0, 0u64);
    for t in tris {
        let cross = (t[1] - t[0]).cross(t[2] - t[0]);
        let a = 0.5 * cross.length();
        if a <= 0.0 {
            continue;
        }
        let n = cross / (2.0 * a);
        carried += wanted * a / area;
        while carried >= 1.0 {
            carried -= 1.0;
            k += 1;
            // The R2 sequence (Roberts 2018), folded into the triangle.
            let (g1, g2) = (0.754_877_666_246_692_7, 0.569_840_290_998_053_2);
            let (mut u, mut v) = ((0.5 + g1 * k as f64).fract(), (0.5 + g2 * k as f64).fract());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            candidates.push((t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]), n));
        }
    }
    let mut out = Vec::new();
    for layer in 0..layers {
        let depth = (layer as f64 + 0.5) * s;
        out.extend(thin(candidates.iter().map(|&(p, n)| p - depth * n), 0.70 * s));
    }
    out
}

/// The points of `points`, in order, that are at least `d` from every point kept before.
fn thin(points: impl Iterator<Item = DVec3>, d: f64) -> Vec<DVec3> {
    let mut grid: HashMap<[i64; 3], Vec<DVec3>> = HashMap::new();
    let cell = |p: DVec3| (p / d).floor().as_i64vec3().to_array();
    let mut kept = Vec::new();
    for p in points {
        let c = cell(p);
        let near = (-1..=1).any(|i| {
            (-1..=1).any(|j| {
                (-1..=1).any(|k| grid.get(&[c[0] + i, c[1] + j, c[2] + k]).is_some_and(|v| v.iter().any(|q| q.distance_squared(p) < d * d)))
            })
        });
        if !near {
            grid.entry(c).or_default().push(p);
            kept.push(p);
        }
    }
    kept
}

/// A simple polygon in the plane, counter-clockwise, its corners in the unit square of its
/// own bounding box (z = 0).
#[derive(Debug, PartialEq)]
pub struct Polygon {
    pub corners: Vec<Vec3>,
}

/// The polygon of `corners` (x and y used; read once per list, then shared), or what is
/// wrong with it: fewer than three corners, two equal neighbours, edges that cross, or no
/// area.
pub fn polygon(corners: &[[f32; 3]]) -> Result<&'static Polygon, String> {
    static CACHE: Interned<Vec<[u32; 2]>, Polygon> = Mutex::new(None);
    intern(&CACHE, corners.iter().map(|c| [c[0].to_bits(), c[1].to_bits()]).collect(), || make_polygon(corners))
}

fn make_polygon(corners: &[[f32; 3]]) -> Result<Polygon, String> {
    let n = corners.len();
    if n < 3 {
        return Err(format!("a polygon needs at least three corners, got {n}"));
    }
    let pts: Vec<DVec3> = corners.iter().map(|c| DVec3::new(c[0] as f64, c[1] as f64, 0.0)).collect();
    let (lo, hi) = pts.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let e = hi - lo;
    if !e.is_finite() || e.x <= 0.0 || e.y <= 0.0 {
        return Err("the polygon's corners span no area".into());
    }
    let edge = |i: usize| (pts[i], pts[(i + 1) % n]);
    if let Some(i) = (0..n).find(|&i| (edge(i).1 - edge(i).0).length() <= 1e-9 * e.max_element()) {
        return Err(format!("corners {i} and {} of the polygon are the same point", (i + 1) % n));
    }
    for i in 0..n {
        let (a, b) = edge(i);
        // Edges that share no corner must not meet (adjacent ones meet at their corner).
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            let (c, d) = edge(j);
            if segments_meet(a, b, c, d) {
                return Err(format!("edges {i} and {j} of the polygon cross (it must be simple)"));
            }
        }
    }
    let area: f64 = (0..n).map(|i| edge(i).0.x * edge(i).1.y - edge(i).1.x * edge(i).0.y).sum::<f64>() / 2.0;
    let mut unit: Vec<Vec3> = pts.iter().map(|&p| (((p - lo) / DVec3::new(e.x, e.y, 1.0)) * DVec3::new(1.0, 1.0, 0.0)).as_vec3()).collect();
    if area < 0.0 {
        unit.reverse();
    }
    Ok(Polygon { corners: unit })
}

fn segments_meet(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> bool {
    let cross = |o: DVec3, p: DVec3, q: DVec3| (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x);
    let (d1, d2, d3, d4) = (cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0) != (d2 > 0.0)) && ((d3 > 0.0) != (d4 > 0.0)) && d1 != 0.0 && d2 != 0.0 && d3 != 0.0 && d4 != 0.0 {
        return true;
    }
    let on = |p: DVec3, q: DVec3, r: DVec3| {
        cross(p, q, r) == 0.0 && r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    on(c, d, a) || on(c, d, b) || on(a, b, c) || on(a, b, d)
}

impl Polygon {
    /// The edges placed in the box `lo`..`hi` (x and y scaled to fill it, z = 0),
    /// counter-clockwise.
    pub fn placed(&self, lo: Vec3, hi: Vec3) -> impl Iterator<Item = [DVec3; 2]> + '_ {
        let (lo, e) = (lo.as_dvec3() * DVec3::new(1.0, 1.0, 0.0), (hi - lo).as_dvec3());
        let at = move |c: Vec3| lo + c.as_dvec3() * e;
        let n = self.corners.len();
        (0..n).map(move |i| [at(self.corners[i]), at(self.corners[(i + 1) % n])])
    }
}

/// Whether `x` is inside the placed edges (even-odd crossings of a ray along +x).
pub fn inside_2d(edges: impl Iterator<Item = [DVec3; 2]>, x: DVec3) -> bool {
    edges.fold(false, |inside, [a, b]| {
        let crosses = (a.y > x.y) != (b.y > x.y) && x.x < a.x + (x.y - a.y) / (b.y - a.y) * (b.x - a.x);
        inside != crosses
    })
}

/// The distance from `x` to the segment `a`-`b` in the plane.
pub fn distance_2d([a, b]: [DVec3; 2], x: DVec3) -> f64 {
    let (ab, ax) = (b - a, x - a);
    let t = (ax.dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (ax - t * ab).length()
}

/// The polygon's samples: for each of `layers` layers, the polygon moved inward by
/// `(k + 1/2) s` (each corner along its mitre, so each edge keeps its line), points a
/// spacing apart by arc length around it (as the disc's rings are), those inside the
/// polygon and at least half that depth from every edge kept (where the moved polygon
/// folds over itself, at a feature narrower than the depth, it is dropped), thinned to
/// 0.78 s.
pub fn samples_2d(edges: &[[DVec3; 2]], s: f64, layers: u32) -> Vec<DVec3> {
    let n = edges.len();
    let inward: Vec<DVec3> = edges
        .iter()
        .map(|[a, b]| {
            let d = *b - *a;
            DVec3::new(-d.y, d.x, 0.0).normalize()
        })
        .collect();
    let mut out = Vec::new();
    for layer in 0..layers {
        let depth = (layer as f64 + 0.5) * s;
        // Corner i (the start of edge i) moved along the mitre of edges i - 1 and i.
        let corners: Vec<DVec3> = (0..n)
            .map(|i| {
                let (m, q) = (inward[(i + n - 1) % n], inward[i]);
                edges[i][0] + depth * (m + q) / (1.0 + m.dot(q)).max(0.1)
            })
            .collect();
        let length: f64 = (0..n).map(|i| corners[i].distance(corners[(i + 1) % n])).sum();
        let count = (length / s).round().max(1.0) as usize;
        let step = length / count as f64;
        let (mut placed, mut walked, mut next) = (Vec::new(), 0.0, 0.5 * step);
        for i in 0..n {
            let (a, b) = (corners[i], corners[(i + 1) % n]);
            let d = a.distance(b);
            while next < walked + d && placed.len() < count {
                placed.push(a + (b - a) * ((next - walked) / d));
                next += step;
            }
            walked += d;
        }
        let kept =
            placed.into_iter().filter(|&p| inside_2d(edges.iter().copied(), p) && edges.iter().all(|&e| distance_2d(e, p) > 0.5 * depth));
        out.extend(thin(kept, 0.78 * s));
    }
    out
}
