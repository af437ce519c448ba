//! Probes on cases with a known answer: the level and the wall pressure of tanks at rest
//! (3D and 2D), and the front of a block moving at a set speed.

use iisph_core::probes::{Probes, State};
use iisph_core::{Exec, Scene, Simulation};

fn scene(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::load(name, &o).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The probes' values for positions `x` at rest (rho0, no pressure), for probes that read
/// positions.
fn sample_at_rest(probes: &Probes, x: &[glam::Vec3]) -> Vec<f64> {
    let (v, rho, p) = (vec![glam::Vec3::ZERO; x.len()], vec![1000.0; x.len()], vec![0.0; x.len()]);
    probes.sample(&State { time: 0.0, x, v: &v, rho: &rho, p: &p, boundary_p: &[], integrated: None })
}

/// Steps `sim` for `seconds` and returns the probes' mean over the last `average` seconds
/// (single steps scatter around the equilibrium: the solve stops at eta).
fn settled(sim: &mut Simulation, probes: &Probes, seconds: f64, average: f64) -> Vec<f64> {
    let mut sums = vec![0.0; probes.names().len()];
    let mut n = 0;
    while sim.time() < seconds {
        sim.step().unwrap();
        if sim.time() > seconds - average {
            let v = sim.sample_probes(probes);
            sums.iter_mut().zip(v).for_each(|(s, v)| *s += v);
            n += 1;
        }
    }
    sums.iter().map(|s| s / n as f64).collect()
}

/// A tank at rest, 1 m deep. At the start (the lattice at rest) the level gauge reads the
/// depth within 0.1 %. Once settled (1.5 s) it reads the water's surface over the gauge,
/// which the top of the particles within a support radius of its line gives
/// independently (within a fifth of a spacing; the cubic lattice rearranges into a closer
/// packing at the same SPH density, and the surface sinks by 1.2 % in 3D, measured); the
/// floor sensor reads rho0 g L and the side-wall sensor at half depth rho0 g (L - 0.5 m),
/// L the level, within 5 % (the hydrostatic test's bound on the pressure field).
fn tank_at_rest(name: &str, probes: &str) {
    let scene = scene(name, &[("probe", probes), ("simulation.frames", "1")]);
    let (s, h) = (scene.simulation.spacing, scene.support_radius());
    let planar = scene.is_planar();
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let start = sim.sample_probes(&probes);
    assert!((start[0] - 1.0).abs() < 1e-3, "level {} m at the start, 1 m deep", start[0]);
    assert_eq!((start[1], start[2]), (0.0, 0.0), "no pressure before the first step");
    let v = settled(&mut sim, &probes, 1.5, 0.3);
    let (level, floor, wall) = (v[0], v[1], v[2]);
    let x = sim.positions();
    let over = |p: &&glam::Vec3| (p.x - 0.5).powi(2) + if planar { 0.0 } else { (p.z - 0.5).powi(2) } < h * h;
    let top = (x.iter().filter(over).map(|p| p.y).fold(0.0f32, f32::max) + 0.5 * s) as f64;
    eprintln!("{name}: level {level:.4} m (top of the particles {top:.4}), floor {floor:.0} Pa, wall {wall:.0} Pa");
    assert!((level - top).abs() < 0.2 * s as f64, "level {level} m, surface {top} m");
    let rho_g = 1000.0 * 9.81;
    assert!((floor / (rho_g * level) - 1.0).abs() < 0.05, "floor pressure {floor} Pa, rho g L = {}", rho_g * level);
    assert!((wall / (rho_g * (level - 0.5)) - 1.0).abs() < 0.05, "wall pressure {wall} Pa at half depth");
}

#[test]
fn probes_of_a_tank_at_rest() {
    tank_at_rest(
        "hydrostatic",
        r#"[{name = "level", kind = "level", position = [0.5, 0.0, 0.5]},
            {name = "floor", kind = "pressure", position = [0.5, 0.0, 0.5], size = 0.2},
            {name = "wall", kind = "pressure", position = [0.0, 0.5, 0.5], size = 0.2}]"#,
    );
}

#[test]
fn probes_of_a_tank_at_rest_in_2d() {
    tank_at_rest(
        "hydrostatic_2d",
        r#"[{name = "level", kind = "level", position = [0.5, 0.0]},
            {name = "floor", kind = "pressure", position = [0.5, 0.0], size = 0.2},
            {name = "wall", kind = "pressure", position = [1.0, 0.5], size = 0.2}]"#,
    );
}

/// A block of water with no gravity, moving at 1.5 m/s along x in the middle of the
/// box: its front is its leading edge (the block's largest x plus half a spacing, exactly),
/// which moves at v (within a spacing over 0.45 m: the block relaxes, its lattice being
/// 0.09 % over rest density in 2D, and its edge moved 0.46 spacings ahead, measured); a
/// droplet well ahead of it does not count, and a level gauge ahead of it reads a dry floor.
#[test]
fn front_moves_at_the_set_speed() {
    let scene = scene(
        "dam_break_mm_2d",
        &[
            ("simulation.gravity", "[0.0, 0.0]"),
            ("fluid", "[{min = [0.2, 0.2], max = [0.6, 0.6], velocity = [1.5, 0.0]}, {min = [1.6, 0.3], max = [1.62, 0.32]}]"),
            ("probe", r#"[{name = "front", kind = "front"}, {name = "dry", kind = "level", position = [1.2, 0.0]}]"#),
        ],
    );
    let s = scene.simulation.spacing as f64;
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Seq).unwrap();
    let v0 = sim.sample_probes(&probes);
    assert!((v0[0] - 0.6).abs() < 1e-5, "front at the start {}", v0[0]);
    while sim.time() < 0.3 - 1e-9 {
        sim.step().unwrap();
    }
    let v = sim.sample_probes(&probes);
    let expected = 0.6 + 1.5 * sim.time();
    eprintln!("front {} m at t = {} s, expected {expected}; dry gauge {}", v[0], sim.time(), v[1]);
    let edge = sim.positions().iter().map(|p| p.x).filter(|&x| x < 1.5).fold(0.0f32, f32::max) + 0.5 * s as f32;
    assert_eq!(v[0], edge as f64, "the front is the block's edge");
    assert!((v[0] - expected).abs() < s, "front {} m, expected {expected} m", v[0]);
    assert_eq!(v[1], 0.0, "a gauge over a dry floor reads {} m", v[1]);
}

/// Bad probes are refused with one line naming the probe and the problem.
#[test]
fn bad_probes_name_the_problem() {
    let err = |p: &str| Scene::load("hydrostatic_2d", &[("probe".into(), p.into())]).unwrap_err().to_string();
    let cases = [
        (r#"[{name = "a", kind = "level"}]"#, "probe `a` (level): needs a position"),
        (r#"[{name = "a", kind = "pressure", position = [0.5, 0.5], size = 0.2}]"#, "from the nearest wall or obstacle face"),
        (r#"[{name = "a", kind = "pressure", position = [0.5, 0.0], size = 0.01}]"#, "size must be at least one spacing"),
        (r#"[{name = "a", kind = "front", axis = "z"}]"#, "axis must be one of x, y"),
        (r#"[{name = "a", kind = "front", size = 1.0}]"#, "size does not apply"),
        (r#"[{name = "a,b", kind = "front"}]"#, "must be letters, digits"),
        (r#"[{name = "a", kind = "front"}, {name = "a", kind = "front"}]"#, "two probes have this name"),
        (r#"[{name = "a", kind = "front", interval = 0.0}]"#, "interval must be a positive"),
        (r#"[{name = "a", kind = "level", position = [5.0, 0.0]}]"#, "outside the domain"),
        (r#"[{name = "a", kind = "gauge"}]"#, "unknown variant `gauge`"),
        (r#"[{name = "a", kind = "kinetic", position = [0.5, 0.5]}]"#, "probe `a` (kinetic): position does not apply"),
        (r#"[{name = "a", kind = "force", target = "floor", min = [0.0, -1.0]}]"#, "give both min and max"),
        (r#"[{name = "a", kind = "force", target = "floor", min = [0.5, -1.0], max = [0.2, 1.0]}]"#, "must be below max"),
        (r#"[{name = "a", kind = "level", position = [0.5, 0.0], min = [0.0, 0.0], max = [1.0, 1.0]}]"#, "min does not apply"),
    ];
    for (p, want) in cases {
        let e = err(p);
        assert!(e.contains(want) && !e.contains('\n'), "{p}: {e}");
    }
}

/// The front rule's two robustness cases, on fixed states (no step): a chain of three
/// particles sliding single file to 5 spacings ahead of a block is not the front (it was:
/// every gap in it is under a support radius), and a slug cut off by a gap of two support
/// radii that holds 10 % of the water is (it was not).
#[test]
fn front_ignores_a_single_file_chain_and_keeps_a_cut_off_slug() {
    let base = scene("dam_break_mm_2d", &[("simulation.gravity", "[0.0, 0.0]")]);
    let s = base.simulation.spacing;
    let h = base.support_radius();
    let probes = Probes::new(&scene("dam_break_mm_2d", &[("probe", r#"[{name = "front", kind = "front"}]"#)]));
    // A 20 x 20 block from x = 0 to 20 s.
    let block: Vec<glam::Vec3> =
        (0..400).map(|k| glam::Vec3::new((k % 20) as f32 * s + 0.5 * s, (k / 20) as f32 * s + 0.5 * s, 0.0)).collect();
    let edge = 20.0 * s;
    let mut chain = block.clone();
    // At 1.7, 3.4 and 5.1 spacings past the block's edge: gaps of 1.7 spacings < h.
    chain.extend((1..=3).map(|k| glam::Vec3::new(edge - 0.5 * s + 1.7 * k as f32 * s, 0.5 * s, 0.0)));
    let front = sample_at_rest(&probes, &chain)[0];
    assert!((front - edge as f64).abs() < 0.51 * s as f64, "the chain was taken for the front: {front} (block edge {edge})");
    // A slug of 4 x 10 particles beyond a gap of 2 h.
    let mut slug = block.clone();
    let start = edge + 2.0 * h;
    slug.extend((0..40).map(|k| glam::Vec3::new(start + (k % 4) as f32 * s + 0.5 * s, (k / 4) as f32 * s + 0.5 * s, 0.0)));
    let front = sample_at_rest(&probes, &slug)[0];
    let far = (start + 4.0 * s) as f64;
    assert!((front - far).abs() < 0.51 * s as f64, "the slug beyond a small gap was cut off: {front} (slug edge {far})");
}

/// A pressure probe next to an obstacle's convex edge is refused with one line that says
/// why; one mid-face, and one in the concave corner where the obstacle meets the floor,
/// are accepted.
#[test]
fn pressure_probes_at_a_convex_obstacle_edge_are_refused() {
    let with = |probe: &str| {
        let o = [
            ("fluid".to_string(), "[{min = [0.0, 0.0], max = [0.25, 0.3]}]".to_string()),
            ("obstacle".to_string(), "[{min = [0.4, 0.0], max = [0.9, 0.4]}]".to_string()),
            ("probe".to_string(), probe.to_string()),
        ];
        Scene::load("hydrostatic_2d", &o)
    };
    // The obstacle's left face x = 0.4 from y = 0 (the floor: concave) to 0.4 (convex).
    let near_top = with(r#"[{name = "p", kind = "pressure", position = [0.4, 0.36], size = 0.05}]"#).unwrap_err().to_string();
    assert!(near_top.contains("convex edge") && !near_top.contains('\n'), "{near_top}");
    let on_top = with(r#"[{name = "p", kind = "pressure", position = [0.42, 0.4], size = 0.05}]"#).unwrap_err().to_string();
    assert!(on_top.contains("convex edge"), "{on_top}");
    with(r#"[{name = "p", kind = "pressure", position = [0.4, 0.2], size = 0.05}]"#).unwrap();
    with(r#"[{name = "p", kind = "pressure", position = [0.4, 0.03], size = 0.05}]"#).unwrap();
    with(r#"[{name = "p", kind = "pressure", position = [0.65, 0.4], size = 0.05}]"#).unwrap();
}

/// A `kinetic` probe on a block in free fall (the `simple` scene, half size, before it
/// lands): 0 at rest, then the block's `M (g t)^2 / 2` within 1 % (every particle falls
/// at g t; the block's inner pressure moves its particles little), from the probe's own
/// code and against a sum made here.
#[test]
fn kinetic_energy_of_a_falling_block() {
    let probe = r#"[{ name = "energy", kind = "kinetic" }]"#;
    let scene = scene("simple", &[("probe", probe), ("simulation.scale", "0.5")]);
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    assert_eq!(probes.names(), ["energy"]);
    assert_eq!(sim.sample_probes(&probes), [0.0], "at rest");
    let t = 0.2;
    sim.step_until(t).unwrap();
    while sim.time() < t {
        sim.step_until(t).unwrap();
    }
    let energy = sim.sample_probes(&probes)[0];
    let mass = sim.scene().particle_mass() as f64 * sim.fluid_count() as f64;
    let free_fall = 0.5 * mass * (9.81 * t).powi(2);
    eprintln!("falling block at {t} s: kinetic energy {energy:.3} J, free fall {free_fall:.3} J");
    assert!((energy / free_fall - 1.0).abs() < 0.01, "{energy} J against {free_fall} J");
}

/// A force probe's region (`min`, `max`) sums the target's boundary particles inside it:
/// a tank floor's two halves add up to the whole floor's force (to rounding), the half
/// beside a wall carries more than its share of the horizontal load (the corner pushes it
/// toward the wall, the other half's mirror image), and a region off every particle of
/// the target is refused by `iisph run` with one line (tests/cli.rs has the CLI).
#[test]
fn force_regions_split_a_wall_and_add_up() {
    let probes = r#"[{name = "floor", kind = "force", target = "floor"},
        {name = "left", kind = "force", target = "floor", min = [-1.0, -1.0], max = [0.5, 1.0]},
        {name = "right", kind = "force", target = "floor", min = [0.5, -1.0], max = [2.0, 1.0]},
        {name = "none", kind = "force", target = "floor", min = [0.2, 0.5], max = [0.3, 0.6]}]"#;
    let scene = scene("hydrostatic_2d", &[("probe", probes)]);
    let probes = Probes::new(&scene);
    assert_eq!(probes.empty_regions(), ["none".to_string()]);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    for _ in 0..50 {
        sim.step().unwrap();
    }
    let v = sim.sample_probes(&probes);
    let col = |name: &str| probes.names().iter().position(|c| c == name).unwrap_or_else(|| panic!("{name}"));
    for axis in ["x", "y"] {
        let (whole, left, right) = (
            v[col(&format!("floor_pressure_{axis}"))],
            v[col(&format!("left_pressure_{axis}"))],
            v[col(&format!("right_pressure_{axis}"))],
        );
        assert!((left + right - whole).abs() <= 1e-9 * whole.abs().max(1.0), "{axis}: {left} + {right} against {whole}");
    }
    let (left_x, right_x) = (v[col("left_pressure_x")], v[col("right_pressure_x")]);
    println!("floor halves: x {left_x:.2} and {right_x:.2} N/m; y {:.1} and {:.1}", v[col("left_pressure_y")], v[col("right_pressure_y")]);
    assert!(left_x < 0.0 && right_x > 0.0, "the halves beside the walls are pushed toward them: {left_x}, {right_x}");
    assert_eq!(v[col("none_pressure_y")], 0.0);
}
