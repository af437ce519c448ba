//! Curved obstacles (`shape = "sphere"`, `"cylinder"`; a disc in 2D) and meshes (`shape =
//! "mesh"`, OBJ or STL): sampled on their own surface about a spacing apart, carved out of
//! the fluid blocks they sit in, refused with one line where their box does not fit the
//! shape (or the mesh is not closed), and loaded as a submerged body should be: the
//! buoyancy of a fixed disc in a tank at rest, and of a fixed mesh sphere.

use glam::Vec3;
use iisph_core::probes::Probes;
use iisph_core::scene::{BoundaryPart, Shape};
use iisph_core::{Exec, Scene, Simulation};

fn scene(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::load(name, &o).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The samples of obstacle `k` (those `boundary_part` gives to it) and its solid.
fn samples(s: &Scene, k: usize) -> (Vec<Vec3>, iisph_core::scene::Solid) {
    let b = s.build().boundary_x;
    (b.into_iter().filter(|&x| s.boundary_part(x) == BoundaryPart::Obstacle(k)).collect(), s.solid(&s.obstacles[k]))
}

/// The mean of probe column `column` over the samples after `from` s of a run of `scene`
/// to `to` s (rayon).
fn mean_probe(scene: Scene, column: &str, from: f64, to: f64) -> f64 {
    let probes = Probes::new(&scene);
    let c = probes.names().iter().position(|x| x == column).unwrap_or_else(|| panic!("no probe column {column}"));
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let (mut sum, mut n) = (0.0, 0);
    while sim.time() < to - 1e-9 {
        sim.step_until(to).unwrap();
        if sim.time() > from {
            sum += sim.sample_probes(&probes)[c];
            n += 1;
        }
    }
    sum / n as f64
}

/// Every sample within the shells of a round solid of radius `r` about `c`: from half a
/// spacing under its surface to `layers - 1/2` spacings under it, give or take `tol`.
fn assert_in_shells(pts: &[Vec3], c: Vec3, r: f32, s: f32, layers: f32, tol: f32) {
    for p in pts {
        let d = p.distance(c);
        assert!(d <= r - 0.5 * s + tol && d >= r - (layers - 0.5) * s - tol, "a sample at {p}, {d} m from the centre, radius {r}");
    }
}

/// The fluid particles `with` leaves out of the bundled scene `name` it was made from.
fn carved(name: &str, with: &Scene) -> f32 {
    (scene(name, &[]).build().fluid_x.len() - with.build().fluid_x.len()) as f32
}

/// Nearest-neighbour distances among `pts`, in units of `s`: (mean, smallest).
fn spacing_of(pts: &[Vec3], s: f32) -> (f32, f32) {
    let d: Vec<f32> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| pts.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, q)| p.distance(*q)).fold(f32::INFINITY, f32::min))
        .collect();
    (d.iter().sum::<f32>() / d.len() as f32 / s, d.iter().cloned().fold(f32::INFINITY, f32::min) / s)
}

/// A sphere in the 3D tank: every sample within its shells (wall_layers spacings under its
/// surface), the outer shell's points about a spacing apart (a spacing squared of surface
/// each, as on a flat wall: the mean nearest-neighbour distance within 10 % of a spacing,
/// measured 0.944; none closer than 0.6), no
/// fluid closer than half a spacing to its surface, and exactly the block's lattice points
/// inside the sphere grown by that half spacing left out.
#[test]
fn a_sphere_is_sampled_on_its_surface_and_carved_out_of_the_water() {
    let base = scene("hydrostatic", &[]);
    let with = scene("hydrostatic", &[("obstacle", r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.7], shape = "sphere"}]"#)]);
    let s = with.simulation.spacing;
    let (pts, solid) = samples(&with, 0);
    let (c, r, layers) = (solid.centre(), solid.radius(), with.domain.wall_layers as f32);
    assert_eq!(solid.shape, Shape::Sphere);
    assert!((r - 0.2).abs() < 1e-5, "radius {r}");
    assert_in_shells(&pts, c, r, s, layers, 1e-4);
    let outer: Vec<Vec3> = pts.iter().copied().filter(|p| (p.distance(c) - (r - 0.5 * s)).abs() < 1e-4).collect();
    let (mean, least) = spacing_of(&outer, s);
    eprintln!(
        "sphere r = {r} m: {} samples, {} on the outer shell, nearest neighbour {mean:.3} s mean, {least:.3} s least",
        pts.len(),
        outer.len()
    );
    assert!((mean - 1.0).abs() < 0.1 && least > 0.6, "outer shell spacing {mean} s mean, {least} s least");
    let fluid = with.build().fluid_x;
    let closest = fluid.iter().map(|x| x.distance(c)).fold(f32::INFINITY, f32::min);
    assert!(closest >= r + 0.5 * s - 1e-4, "a fluid particle {closest} m from the centre");
    // Exactly the lattice points of the block inside the grown sphere are left out.
    let all = base.build().fluid_x;
    let inside = all.iter().filter(|x| x.distance(c) < r + 0.5 * s).count();
    let grown = 4.0 / 3.0 * std::f32::consts::PI * (r + 0.5 * s).powi(3) / s.powi(3);
    eprintln!(
        "{} particles left out, {inside} lattice points in the grown sphere ({grown:.1} its volume in spacings cubed)",
        all.len() - fluid.len()
    );
    assert_eq!(all.len() - fluid.len(), inside);
}

/// A cylinder along x: samples within its side shells and its caps (the caps' inner discs
/// hold samples: without caps they would be empty), the side's outer ring points a spacing
/// apart along the ring (within 10 %).
#[test]
fn a_cylinder_is_sampled_on_its_side_and_caps() {
    let with = scene("hydrostatic", &[("obstacle", r#"[{min = [0.2, 0.3, 0.3], max = [0.8, 0.7, 0.7], shape = "cylinder", axis = "x"}]"#)]);
    let s = with.simulation.spacing;
    let (pts, solid) = samples(&with, 0);
    let (c, r) = (solid.centre(), solid.radius());
    assert!(solid.axis == 0 && (r - 0.2).abs() < 1e-5, "axis {}, radius {r}", solid.axis);
    let radial = |p: &Vec3| ((p.y - c.y).powi(2) + (p.z - c.z).powi(2)).sqrt();
    for p in &pts {
        assert!(radial(p) <= r - 0.5 * s + 1e-4 && p.x >= 0.2 && p.x <= 0.8, "a sample at {p}");
    }
    let caps = pts.iter().filter(|p| p.x < 0.2 + s && radial(p) < r - 2.5 * s).count();
    let ring: Vec<Vec3> =
        pts.iter().copied().filter(|p| (p.x - pts[0].x).abs() < 1e-4 && (radial(p) - (r - 0.5 * s)).abs() < 1e-4).collect();
    let (mean, _) = spacing_of(&ring, s);
    eprintln!("cylinder: {} samples, {caps} in a cap's inner disc, outer ring {} points {mean:.3} s apart", pts.len(), ring.len());
    assert!(caps > 5 && (mean - 1.0).abs() < 0.1, "{caps} cap samples, ring spacing {mean} s");
}

/// Shapes that do not fit their box, or their scene, are refused with one line each.
#[test]
fn bad_shapes_name_the_problem() {
    let err = |name: &str, o: &str| Scene::load(name, &[("obstacle".into(), o.into())]).unwrap_err().to_string();
    let cases = [
        ("hydrostatic", r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.6], shape = "sphere"}]"#, "obstacle 0: a sphere needs a cube box"),
        ("hydrostatic_2d", r#"[{min = [0.3, 0.3], max = [0.7, 0.6], shape = "sphere"}]"#, "a sphere (a disc in 2D) needs a square box"),
        ("hydrostatic_2d", r#"[{min = [0.3, 0.3], max = [0.7, 0.7], shape = "cylinder"}]"#, "a cylinder needs a 3D scene"),
        ("hydrostatic", r#"[{min = [0.3, 1.05, 0.3], max = [0.7, 1.35, 0.7], axis = "x"}]"#, "axis applies to a cylinder only"),
        ("hydrostatic", r#"[{min = [0.2, 0.3, 0.3], max = [0.8, 0.7, 0.6], shape = "cylinder", axis = "x"}]"#, "square across its axis"),
        ("hydrostatic", r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.7], shape = "cylinder", axis = "w"}]"#, "axis must be x, y or z"),
        ("hydrostatic_2d", r#"[{min = [0.3, 0.3], max = [0.36, 0.36], shape = "sphere"}]"#, "under two spacings"),
        ("hydrostatic_2d", r#"[{min = [0.3, 0.3], max = [0.7, 0.7], shape = "cone"}]"#, "unknown variant `cone`"),
        ("hydrostatic_2d", r#"[{min = [0.8, 1.1], max = [1.2, 1.5], shape = "sphere"}]"#, "lies outside the domain"),
    ];
    for (name, o, want) in cases {
        let e = err(name, o);
        assert!(e.contains(want) && !e.contains('\n'), "{o}: {e}");
    }
    let inside = [
        ("obstacle", r#"[{min = [0.0, 0.0], max = [1.0, 1.0], shape = "sphere"}]"#),
        ("fluid", "[{min = [0.45, 0.45], max = [0.55, 0.55]}]"),
    ];
    let o: Vec<(String, String)> = inside.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let e = Scene::load("hydrostatic_2d", &o).unwrap_err().to_string();
    assert!(e.contains("fluid block 0 lies inside obstacle 0: none of its water would be left"), "{e}");
}

/// A fixed disc 0.4 m across, its centre 0.4 m above the floor of the 2D tank at rest (the
/// water carved around it): the fluid pushes it up with rho0 g pi r^2 per metre, its
/// buoyancy, within 5 % with the extrapolated boundary (the flat box reads 1.01,
/// tests/walls.rs); the whole boundary carries the water's weight within 1 %.
#[test]
fn a_submerged_disc_feels_its_buoyancy() {
    let tank = scene(
        "hydrostatic_2d",
        &[
            ("solver.boundary_pressure", "extrapolated"),
            ("obstacle", r#"[{min = [0.3, 0.2], max = [0.7, 0.6], shape = "sphere"}]"#),
            ("probe", r#"[{name = "disc", kind = "force", target = "obstacle.0"}, {name = "all", kind = "force", target = "domain"}]"#),
        ],
    );
    let probes = Probes::new(&tank);
    let names = probes.names().to_vec();
    let water = tank.build().fluid_x.len() as f64 * tank.particle_mass() as f64;
    let mut sim = Simulation::new(tank, Exec::Rayon).unwrap();
    let (mut sums, mut n) = (vec![0.0; names.len()], 0);
    while sim.time() < 4.0 - 1e-9 {
        sim.step_until(4.0).unwrap();
        if sim.time() > 3.0 {
            sums.iter_mut().zip(sim.sample_probes(&probes)).for_each(|(s, v)| *s += v);
            n += 1;
        }
    }
    let v = |c: &str| sums[names.iter().position(|x| x == c).unwrap()] / n as f64;
    let (g, r) = (9.81, 0.2f64);
    let buoyancy = v("disc_pressure_y") / (1000.0 * g * std::f64::consts::PI * r * r);
    let carried = -(v("all_pressure_y") + v("disc_pressure_y")) / (water * g);
    eprintln!(
        "disc: {:.2} N/m up, {buoyancy:.4} of rho0 g pi r^2; {:.2} N/m across; the boundary carries {carried:.4} of the weight",
        v("disc_pressure_y"),
        v("disc_pressure_x")
    );
    assert!((carried - 1.0).abs() < 0.01, "the boundary carries {carried} of the water's weight");
    assert!((buoyancy - 1.0).abs() < 0.05, "buoyancy {buoyancy} of rho0 g pi r^2");
}

/// An icosphere of radius 1 about the origin (the icosahedron split `levels` times, its
/// vertices pushed onto the sphere): vertices and counter-clockwise triangles.
fn icosphere(levels: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vec3::from(*p).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut split = |a: u32, b: u32, v: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                v.len() as u32 - 1
            })
        };
        f = f
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (split(a, b, &mut v), split(b, c, &mut v), split(c, a, &mut v));
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    (v, f)
}

fn write_obj(path: &std::path::Path, v: &[Vec3], f: &[[u32; 3]]) {
    let mut text = String::new();
    v.iter().for_each(|p| text += &format!("v {} {} {}\n", p.x, p.y, p.z));
    f.iter().for_each(|t| text += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    std::fs::write(path, text).unwrap();
}

fn mesh_obstacle(path: &std::path::Path, lo: f32, hi: f32) -> String {
    format!(r#"[{{min = [{lo}, {lo}, {lo}], max = [{hi}, {hi}, {hi}], shape = "mesh", mesh = "{}"}}]"#, path.display())
}

/// A sphere read from an OBJ (an icosphere of 1 280 triangles) in the box of the built-in
/// sphere: its samples lie within the same shells, at least as many and as dense (1 to 1.4
/// per spacing squared on the outer layer, measured 1.22: random sequential adsorption
/// needs more points than the built-in's Fibonacci lattice to leave no larger holes), none
/// closer than 0.6 spacings and no point of the outer layer's sphere 0.85 spacings or more
/// from a sample (measured 0.80, the lattice's 0.76);
/// it carves the same water out of the tank (within 1 % of the particles the built-in
/// sphere leaves out); the same mesh as binary STL gives the same samples.
#[test]
fn a_mesh_sphere_is_sampled_and_carved_as_the_built_in_sphere() {
    let dir = tempfile::tempdir().unwrap();
    let (v, f) = icosphere(3);
    let obj = dir.path().join("sphere.obj");
    write_obj(&obj, &v, &f);
    let built_in = scene("hydrostatic", &[("obstacle", r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.7], shape = "sphere"}]"#)]);
    let meshed = scene("hydrostatic", &[("obstacle", &mesh_obstacle(&obj, 0.3, 0.7))]);
    let s = meshed.simulation.spacing;
    let (pts, solid) = samples(&meshed, 0);
    let (ref_pts, _) = samples(&built_in, 0);
    let (c, r, layers) = (solid.centre(), 0.2f32, meshed.domain.wall_layers as f32);
    assert_eq!(solid.shape, Shape::Mesh);
    // The icosphere's faces lie up to r (1 - cos 4.6 deg) = 0.0007 m inside the sphere.
    assert_in_shells(&pts, c, r, s, layers, 1e-3);
    let outer: Vec<Vec3> = pts.iter().copied().filter(|p| p.distance(c) > r - s).collect();
    let (mean, least) = spacing_of(&outer, s);
    // Holes: the farthest any point of the outer layer's sphere is from a sample.
    let shell = r - 0.5 * s;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let largest_hole = |layer: &[Vec3]| {
        (0..4000)
            .map(|i| {
                let y = 1.0 - 2.0 * (i as f32 + 0.5) / 4000.0;
                let ring = (1.0 - y * y).sqrt();
                let q = c + shell * Vec3::new(ring * (golden * i as f32).cos(), y, ring * (golden * i as f32).sin());
                layer.iter().map(|p| p.distance(q)).fold(f32::INFINITY, f32::min)
            })
            .fold(0.0f32, f32::max)
            / s
    };
    let hole = largest_hole(&outer);
    let ref_outer: Vec<Vec3> = ref_pts.iter().copied().filter(|p| p.distance(c) > r - s).collect();
    let ref_hole = largest_hole(&ref_outer);
    let density = outer.len() as f32 * s * s / (4.0 * std::f32::consts::PI * shell * shell);
    let ratio = pts.len() as f32 / ref_pts.len() as f32;
    eprintln!(
        "mesh sphere: {} samples ({ratio:.3} of the built-in's {}), outer layer {} points ({density:.3} per s^2), nearest neighbour {mean:.3} s mean, {least:.3} s least, largest hole {hole:.3} s (the built-in's {ref_hole:.3} s)",
        pts.len(),
        ref_pts.len(),
        outer.len()
    );
    assert!(
        ratio > 1.0 && ratio < 1.4 && density > 1.0 && density < 1.4,
        "{} samples against {}, {density} per s^2",
        pts.len(),
        ref_pts.len()
    );
    assert!(least > 0.6 && hole < 0.85, "outer layer: {least} s least apart, a hole {hole} s from every sample");
    let (by_mesh, by_sphere) = (carved("hydrostatic", &meshed), carved("hydrostatic", &built_in));
    eprintln!("carved: {by_mesh} particles (built-in sphere {by_sphere})");
    assert!((by_mesh / by_sphere - 1.0).abs() < 0.01, "the mesh carves {by_mesh} particles, the sphere {by_sphere}");
    // The same triangles as binary STL: the same samples.
    let stl = dir.path().join("sphere.stl");
    let tris: Vec<stl_io::Triangle> = f
        .iter()
        .map(|t| {
            let p = t.map(|i| v[i as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
            stl_io::Triangle { normal: stl_io::Normal::new(n.to_array()), vertices: p.map(|q| stl_io::Vertex::new(q.to_array())) }
        })
        .collect();
    stl_io::write_stl(&mut std::fs::File::create(&stl).unwrap(), tris.iter()).unwrap();
    let (stl_pts, _) = samples(&scene("hydrostatic", &[("obstacle", &mesh_obstacle(&stl, 0.3, 0.7))]), 0);
    assert_eq!(stl_pts.len(), pts.len());
    assert!(stl_pts.iter().zip(&pts).all(|(a, b)| a.distance(*b) < 1e-5), "the STL's samples differ from the OBJ's");
}

/// A mesh that is not closed, wound inconsistently, missing, of another format, in a 2D
/// scene, or a mesh key without shape = "mesh": one line each, naming the problem.
#[test]
fn bad_meshes_are_refused_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let (v, mut f) = icosphere(1);
    let closed = dir.path().join("closed.obj");
    write_obj(&closed, &v, &f);
    let flipped = dir.path().join("flipped.obj");
    f[3].swap(1, 2);
    write_obj(&flipped, &v, &f);
    let open = dir.path().join("open.obj");
    write_obj(&open, &v, &f[4..]);
    std::fs::write(dir.path().join("part.ply"), "ply\n").unwrap();
    let err = |name: &str, o: String| Scene::load(name, &[("obstacle".into(), o)]).unwrap_err().to_string();
    let cases = [
        (mesh_obstacle(&open, 0.3, 0.7), "not closed"),
        (mesh_obstacle(&flipped, 0.3, 0.7), "not wound consistently"),
        (mesh_obstacle(&dir.path().join("nowhere.obj"), 0.3, 0.7), "nowhere.obj"),
        (mesh_obstacle(&dir.path().join("part.ply"), 0.3, 0.7), "must be an .obj or .stl file"),
        (r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.7], shape = "mesh"}]"#.to_string(), "go together"),
        (format!(r#"[{{min = [0.3, 1.05, 0.3], max = [0.7, 1.35, 0.7], mesh = "{}"}}]"#, closed.display()), "go together"),
        (mesh_obstacle(&closed, 0.3, 0.38), "at least two spacings"),
    ];
    for (o, want) in cases {
        let e = err("hydrostatic", o.clone());
        assert!(e.contains("obstacle 0") && e.contains(want) && !e.contains('\n'), "{o}: {e}");
    }
    let o = format!(r#"[{{min = [0.3, 0.3], max = [0.7, 0.7], shape = "mesh", mesh = "{}"}}]"#, closed.display());
    let e = err("hydrostatic_2d", o);
    assert!(e.contains("a mesh needs a 3D scene"), "{e}");
    // A relative path is found beside the scene file.
    let scene_file = dir.path().join("tank.toml");
    let text = scene("hydrostatic", &[]).to_toml().replace("obstacle = []\n", "")
        + "\n[[obstacle]]\nmin = [0.3, 0.3, 0.3]\nmax = [0.7, 0.7, 0.7]\nshape = \"mesh\"\nmesh = \"closed.obj\"\n";
    std::fs::write(&scene_file, text).unwrap();
    let loaded = Scene::load(scene_file.to_str().unwrap(), &[]).unwrap();
    assert!(loaded.solid(&loaded.obstacles[0]).mesh.is_some());
}

/// A fixed sphere read from an OBJ, submerged in the 3D tank at rest (extrapolated
/// boundary): pushed up with rho0 g V of the mesh's own volume within 3 % (issue 27's
/// goal), and with the same fraction of it as the built-in sphere in the same place is of
/// its own, within 1 % (measured 0.9926 and 0.9941).
#[test]
fn a_submerged_mesh_sphere_feels_its_buoyancy() {
    let dir = tempfile::tempdir().unwrap();
    let (v, f) = icosphere(3);
    let obj = dir.path().join("sphere.obj");
    write_obj(&obj, &v, &f);
    let volume: f64 =
        f.iter().map(|t| (v[t[0] as usize].dot(v[t[1] as usize].cross(v[t[2] as usize])) as f64) / 6.0).sum::<f64>() * 0.2f64.powi(3);
    let lift = |o: &str| {
        let tank = scene(
            "hydrostatic",
            &[
                ("solver.boundary_pressure", "extrapolated"),
                ("obstacle", o),
                ("probe", r#"[{name = "ball", kind = "force", target = "obstacle.0"}]"#),
            ],
        );
        mean_probe(tank, "ball_pressure_y", 1.5, 2.0)
    };
    let mesh = lift(&mesh_obstacle(&obj, 0.3, 0.7));
    let sphere = lift(r#"[{min = [0.3, 0.3, 0.3], max = [0.7, 0.7, 0.7], shape = "sphere"}]"#);
    let buoyancy = mesh / (1000.0 * 9.81 * volume);
    let sphere_buoyancy = sphere / (1000.0 * 9.81 * 4.0 / 3.0 * std::f64::consts::PI * 0.2f64.powi(3));
    eprintln!(
        "mesh sphere: {mesh:.2} N up, {buoyancy:.4} of rho0 g V ({volume:.5} m^3); built-in sphere {sphere:.2} N, {sphere_buoyancy:.4}"
    );
    assert!((buoyancy - 1.0).abs() < 0.03, "buoyancy {buoyancy} of rho0 g V");
    assert!(
        (buoyancy - sphere_buoyancy).abs() < 0.01,
        "the mesh sphere reads {buoyancy} of its rho0 g V, the built-in one {sphere_buoyancy}"
    );
}

/// A regular 64-gon (a disc read as a polygon) in the 2D tank, in the disc's square: as
/// many samples as the built-in disc's (within 10 %; measured 38 and 38), all inside it
/// and within its layers, the same water carved out (within 2 %), and its buoyancy with
/// the extrapolated boundary within 5 % of rho0 g A (A the 64-gon's own area), as the
/// disc's is. Measured 0.951, and 0.971 with the 64-gon turned half an edge: at a radius
/// of four spacings the reading moves a few per cent with the samples' arrangement (the
/// disc reads 0.997).
#[test]
fn a_polygon_is_sampled_carved_and_buoyed_as_the_disc() {
    let corners: Vec<String> = (0..64)
        .map(|i| {
            let a = 2.0 * std::f64::consts::PI * i as f64 / 64.0;
            format!("[{}, {}]", a.cos(), a.sin())
        })
        .collect();
    let polygon = format!(r#"[{{min = [0.3, 0.2], max = [0.7, 0.6], shape = "polygon", corners = [{}]}}]"#, corners.join(", "));
    let disc = r#"[{min = [0.3, 0.2], max = [0.7, 0.6], shape = "sphere"}]"#;
    let with_poly = scene("hydrostatic_2d", &[("obstacle", &polygon)]);
    let with_disc = scene("hydrostatic_2d", &[("obstacle", disc)]);
    let s = with_poly.simulation.spacing;
    let (pts, solid) = samples(&with_poly, 0);
    let (ref_pts, _) = samples(&with_disc, 0);
    let (c, r, layers) = (solid.centre(), 0.2f32, with_poly.domain.wall_layers as f32);
    assert_eq!(solid.shape, Shape::Polygon);
    // The 64-gon's edges lie up to r (1 - cos(pi / 64)) = 0.00024 m inside the circle.
    assert_in_shells(&pts, c, r, s, layers, 1e-3);
    assert!(pts.iter().all(|p| p.z == 0.0), "a sample off the plane");
    let (carved, ref_carved) = (carved("hydrostatic_2d", &with_poly), carved("hydrostatic_2d", &with_disc));
    eprintln!("64-gon: {} samples (disc {}), carves {carved} particles (disc {ref_carved})", pts.len(), ref_pts.len());
    assert!((pts.len() as f32 / ref_pts.len() as f32 - 1.0).abs() < 0.1, "{} samples against the disc's {}", pts.len(), ref_pts.len());
    assert!((carved / ref_carved - 1.0).abs() < 0.02, "carves {carved}, the disc {ref_carved}");
    let tank = scene(
        "hydrostatic_2d",
        &[
            ("solver.boundary_pressure", "extrapolated"),
            ("obstacle", &polygon),
            ("probe", r#"[{name = "poly", kind = "force", target = "obstacle.0"}]"#),
        ],
    );
    let up = mean_probe(tank, "poly_pressure_y", 3.0, 4.0);
    let area = 0.5 * 64.0 * 0.2f64.powi(2) * (2.0 * std::f64::consts::PI / 64.0).sin();
    let buoyancy = up / (1000.0 * 9.81 * area);
    eprintln!("64-gon: {up:.2} N/m up, {buoyancy:.4} of rho0 g A");
    assert!((buoyancy - 1.0).abs() < 0.05, "buoyancy {buoyancy} of rho0 g A");
}

/// An L-shaped (concave) polygon: every sample inside it and within its layers of an edge
/// (depths 0.25 to 1.5 spacings with two layers; up to 1.5 sqrt 2 at the concave corner,
/// where the moved corner is a layer's depth from both edges' lines but farther from the
/// corner itself); no water inside it or closer than half a spacing to it.
#[test]
fn a_concave_polygon_holds_its_samples_and_no_water() {
    let o = r#"[{min = [0.2, 0.2], max = [0.8, 0.8], shape = "polygon", corners = [[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]]}]"#;
    let with = scene("hydrostatic_2d", &[("obstacle", o)]);
    let s = with.simulation.spacing;
    let (pts, solid) = samples(&with, 0);
    let layers = with.domain.wall_layers as f32;
    let l = [[0.2, 0.2], [0.8, 0.2], [0.8, 0.4], [0.4, 0.4], [0.4, 0.8], [0.2, 0.8]].map(|c: [f32; 2]| Vec3::new(c[0], c[1], 0.0));
    let to_edge = |p: Vec3| {
        (0..6)
            .map(|i| {
                let (a, b) = (l[i], l[(i + 1) % 6]);
                let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
                (p - a - t * (b - a)).length()
            })
            .fold(f32::INFINITY, f32::min)
    };
    assert!(pts.len() > 20, "{} samples", pts.len());
    for p in &pts {
        let d = to_edge(*p);
        let most = (layers - 0.5) * s * if p.distance(Vec3::new(0.4, 0.4, 0.0)) < 2.5 * s { 2f32.sqrt() } else { 1.0 };
        assert!(solid.holds(*p, 0.0) && d >= 0.25 * s - 1e-4 && d <= most + 1e-4, "a sample at {p}, {d} m from the L's edges");
    }
    for x in with.build().fluid_x {
        assert!(!solid.holds(x, 0.5 * s - 1e-4), "water at {x}, inside the L or within half a spacing of it");
    }
}

/// Polygons that cannot be used: one line each, naming the problem.
#[test]
fn bad_polygons_are_refused_with_one_line() {
    let err = |name: &str, o: &str| Scene::load(name, &[("obstacle".into(), o.into())]).unwrap_err().to_string();
    let cases = [
        (
            "hydrostatic_2d",
            r#"[{min = [0.3, 1.05], max = [0.7, 1.35], shape = "polygon", corners = [[0, 0], [1, 1], [1, 0], [0, 1]]}]"#,
            "edges 0 and 2 of the polygon cross",
        ),
        (
            "hydrostatic_2d",
            r#"[{min = [0.3, 1.05], max = [0.7, 1.35], shape = "polygon", corners = [[0, 0], [1, 1]]}]"#,
            "at least three corners",
        ),
        (
            "hydrostatic_2d",
            r#"[{min = [0.3, 1.05], max = [0.7, 1.35], shape = "polygon", corners = [[0, 0], [1, 0], [1, 0], [0, 1]]}]"#,
            "are the same point",
        ),
        ("hydrostatic_2d", r#"[{min = [0.3, 1.05], max = [0.7, 1.35], shape = "polygon"}]"#, "go together"),
        ("hydrostatic_2d", r#"[{min = [0.3, 1.05], max = [0.7, 1.35], corners = [[0, 0], [1, 0], [0, 1]]}]"#, "go together"),
        (
            "hydrostatic",
            r#"[{min = [0.3, 1.05, 0.3], max = [0.7, 1.35, 0.7], shape = "polygon", corners = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}]"#,
            "a polygon needs a 2D scene",
        ),
    ];
    for (name, o, want) in cases {
        let e = err(name, o);
        assert!(e.contains("obstacle 0") && e.contains(want) && !e.contains('\n'), "{o}: {e}");
    }
}
