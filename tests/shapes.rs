//! Curved obstacles (`shape = "sphere"`, `"cylinder"`; a disc in 2D): sampled on their own
//! surface about a spacing apart, carved out of the fluid blocks they sit in, refused with
//! one line where their box does not fit the shape, and loaded as a submerged body should
//! be: the buoyancy of a fixed disc in a tank at rest.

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
    for p in &pts {
        let d = p.distance(c);
        assert!(d <= r - 0.5 * s + 1e-4 && d >= r - (layers - 0.5) * s - 1e-4, "a sample {d} m from the centre, radius {r}");
    }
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
