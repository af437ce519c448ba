//! The walls of a tank at rest, read by force probes, with each boundary model
//! (`solver.boundary_pressure`): what the fluid exerts on the floor, on a side wall and on a
//! submerged box against the hydrostatic values, and the force probe's columns and errors.

use iisph_core::probes::Probes;
use iisph_core::{Exec, Scene, Simulation};

fn scene(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::load(name, &o).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The 2D tank with a fixed box 0.2 m square submerged in it (centre 0.4 m above the floor),
/// the water up to 1 m around it, and force probes on the box, the floor, the left wall and
/// the whole domain, plus a level gauge.
fn box_tank(boundary_pressure: &str) -> Scene {
    scene(
        "hydrostatic_2d",
        &[
            ("solver.boundary_pressure", boundary_pressure),
            ("obstacle", "[{min = [0.4, 0.3], max = [0.6, 0.5]}]"),
            (
                "fluid",
                "[{min = [0, 0], max = [1, 0.3]}, {min = [0, 0.3], max = [0.4, 0.5]}, {min = [0.6, 0.3], max = [1, 0.5]}, \
                 {min = [0, 0.5], max = [1, 1]}]",
            ),
            (
                "probe",
                r#"[{name = "box", kind = "force", target = "obstacle.0"}, {name = "floor", kind = "force", target = "floor"},
                    {name = "left", kind = "force", target = "x_min"}, {name = "all", kind = "force", target = "domain"},
                    {name = "level", kind = "level", position = [0.25, 0.0]}]"#,
            ),
        ],
    )
}

/// Steps the box tank for `seconds`, its gravity moved by `ulps` units in the last place
/// (a member of an ensemble, below), and returns its probes by column name, averaged over
/// the last second (single steps scatter around the equilibrium, and the settling water
/// still breathes at 4.5 s).
fn settle(boundary_pressure: &str, seconds: f64, ulps: i32) -> impl Fn(&str) -> f64 {
    let mut scene = box_tank(boundary_pressure);
    iisph_core::validation::nudge_gravity(&mut scene, ulps);
    let probes = Probes::new(&scene);
    let names = probes.names().to_vec();
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let means = probe_means(&mut sim, &probes, seconds - 1.0, seconds);
    move |c: &str| means[names.iter().position(|x| x == c).unwrap_or_else(|| panic!("no column {c}"))]
}

/// Steps `sim` to `until` seconds and returns each of `probes`' columns averaged over the
/// steps that end after `from`.
fn probe_means(sim: &mut Simulation, probes: &Probes, from: f64, until: f64) -> Vec<f64> {
    let (mut sums, mut n) = (vec![0.0; probes.names().len()], 0);
    while sim.time() < until - 1e-9 {
        sim.step_until(until).unwrap();
        if sim.time() > from {
            sums.iter_mut().zip(sim.sample_probes(probes)).for_each(|(s, v)| *s += v);
            n += 1;
        }
    }
    sums.iter().map(|s| s / n as f64).collect()
}

/// Newton's third law through the force probes, every boundary model: at rest the fluid's
/// weight rests on the boundary, so the vertical force on the domain and the box together
/// is the weight of the water, within 0.3 % in every run (measured within 0.08 %). The
/// probes read the fluid as the step's forces found it (`Simulation::integrated`); read
/// after the step, with the particles moved, the solved boundary's forces came out up to
/// 1.1 % short (0.3 % bound: they would fail). The sideways force on the box and the side
/// walls' vertical force are printed, not judged: neither is zero yet.
///
/// Then the buoyancy on the box, which is noisy: the box is four spacings across, and the
/// water settles around it into one of several arrangements. Gravity moved by a few units
/// in the last place (1e-6 of it) moves one run's buoyancy by up to 4 % (the eight runs
/// here, 2026-12-24: solved 0.955-1.015, extrapolated 0.943-1.018, mirrored 0.886-0.985;
/// standard deviations 0.02-0.03). So the test judges the mean of the eight, whose own
/// scatter is about 0.01: with the solved and the extrapolated boundary within 3 % of
/// rho0 g V (measured 0.983 and 0.993), and with the mirrored one more than 5 % low
/// (0.921), since a boundary pressure that the probes or the fluid rows did not see would
/// read as mirrored.
#[test]
fn force_probes_read_the_weight_and_the_buoyancy() {
    let (rho_g, area, water) = (1000.0 * 9.81, 0.04, 1.0 - 0.04);
    let members: Vec<i32> = (-4..4).map(|k| 2 * k).collect();
    let mut buoyancy = Vec::new();
    for model in ["mirrored", "solved", "extrapolated"] {
        let mut each = Vec::new();
        for &ulps in &members {
            let v = settle(model, 4.5, ulps);
            let weight = rho_g * water;
            let down = -(v("all_pressure_y") + v("box_pressure_y"));
            eprintln!(
                "{model} ({ulps:+} ulps): domain + box {down:.1} N/m (weight {weight:.1}), box {:.1} N/m up, {:.2} N/m across \
                 (rho0 g V = {:.1}), left wall {:.1} N/m up, level {:.4}",
                v("box_pressure_y"),
                v("box_pressure_x"),
                rho_g * area,
                v("left_pressure_y"),
                v("level")
            );
            assert!(
                (down / weight - 1.0).abs() < 0.003,
                "{model} ({ulps:+} ulps): the boundary carries {down} N/m of {weight} N/m of water"
            );
            assert_eq!(v("box_friction_y"), 0.0, "slip walls have no friction force");
            each.push(v("box_pressure_y") / (rho_g * area));
        }
        let mean = each.iter().sum::<f64>() / each.len() as f64;
        eprintln!("{model}: buoyancy {mean:.4} rho0 g V, the mean of {each:.3?}");
        buoyancy.push(mean);
    }
    assert!((buoyancy[1] - 1.0).abs() < 0.03, "solved: buoyancy {} rho0 g V", buoyancy[1]);
    assert!((buoyancy[2] - 1.0).abs() < 0.03, "extrapolated: buoyancy {} rho0 g V", buoyancy[2]);
    assert!(buoyancy[0] < 0.95, "mirrored: buoyancy {} rho0 g V (it was measured 8 % low)", buoyancy[0]);
}

/// A force probe's columns: pressure and friction force, then their torques, in 2D (x, y;
/// z) and 3D (x, y, z); the torque of a symmetric load about the target's centre vanishes.
#[test]
fn force_probe_columns() {
    let o = [("probe", r#"[{name = "f", kind = "force", target = "floor"}]"#)];
    let names = |name: &str| Probes::new(&scene(name, &o)).names().to_vec();
    let planar: Vec<&str> =
        vec!["f_pressure_x", "f_pressure_y", "f_friction_x", "f_friction_y", "f_torque_pressure_z", "f_torque_friction_z"];
    assert_eq!(names("hydrostatic_2d"), planar);
    let solid = names("hydrostatic");
    assert_eq!(solid.len(), 12);
    assert_eq!((solid[0].as_str(), solid[5].as_str(), solid[11].as_str()), ("f_pressure_x", "f_friction_z", "f_torque_friction_z"));
    // The lattice at rest in the tank: the floor's load is symmetric about its centre.
    let s = scene("hydrostatic_2d", &o);
    let probes = Probes::new(&s);
    let mut sim = Simulation::new(s, Exec::Seq).unwrap();
    sim.step().unwrap();
    let v = sim.sample_probes(&probes);
    assert!(v[1] < 0.0, "the floor is pushed down: {v:?}");
    assert!(v[4].abs() < 1e-3 * -v[1], "torque {} N m/m of a symmetric load {} N/m", v[4], v[1]);
}

/// Bad force probes are refused with one line naming the probe and the problem.
#[test]
fn bad_force_probes_name_the_problem() {
    let err = |p: &str| Scene::load("hydrostatic_2d", &[("probe".into(), p.into())]).unwrap_err().to_string();
    let cases = [
        (r#"[{name = "a", kind = "force"}]"#, "probe `a` (force): needs a target"),
        (r#"[{name = "a", kind = "force", target = "roof"}]"#, "target must be obstacle.N, domain, floor, x_min, x_max; got `roof`"),
        (r#"[{name = "a", kind = "force", target = "z_min"}]"#, "got `z_min`"),
        (r#"[{name = "a", kind = "force", target = "obstacle.0"}]"#, "the scene has 0 obstacles"),
        (r#"[{name = "a", kind = "force", target = "floor", size = 0.1}]"#, "size does not apply"),
        (r#"[{name = "a", kind = "level", position = [0.5, 0.0], target = "floor"}]"#, "target does not apply"),
        (r#"[{name = "a", kind = "force", target = "floor"}, {name = "a_pressure_x", kind = "front"}]"#, "is a column of force probe `a`"),
    ];
    for (p, want) in cases {
        let e = err(p);
        assert!(e.contains(want), "{p}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let e =
        Scene::load("hydrostatic_2d", &[("solver.method".into(), "wcsph".into()), ("solver.boundary_pressure".into(), "solved".into())])
            .unwrap_err()
            .to_string();
    assert!(e.contains("needs solver.method = \"iisph\""), "{e}");
    let e = Scene::load("hydrostatic_2d", &[("solver.boundary_pressure".into(), "copied".into())]).unwrap_err().to_string();
    assert!(e.contains("unknown variant `copied`"), "{e}");
}

/// The densities (kg/m^3) of a tank's water as built, `rho` in scene order, in three places:
/// its interior (more than 2.5 spacings from the walls and the floor, under 0.5 m), beside
/// the floor and beside the x_min wall (the first row or column, 2.5 spacings from the
/// other walls); none is empty.
fn by_place(scene: &Scene, rho: &[f32]) -> [(&'static str, Vec<f64>); 3] {
    let (x, sp) = (scene.build().fluid_x, scene.simulation.spacing);
    let away = |c: f32| c > 2.5 * sp && c < 1.0 - 2.5 * sp;
    let z_away = |q: glam::Vec3| scene.is_planar() || away(q.z);
    let picks: [(&'static str, &dyn Fn(glam::Vec3) -> bool); 3] = [
        ("interior", &|q| away(q.x) && q.y > 2.5 * sp && q.y < 0.5 && z_away(q)),
        ("beside the floor", &|q| away(q.x) && q.y < sp && z_away(q)),
        ("beside the wall", &|q| q.x < sp && q.y > 2.5 * sp && q.y < 0.5 && z_away(q)),
    ];
    picks.map(|(what, pick)| {
        let v: Vec<f64> = x.iter().zip(rho).filter(|(q, _)| pick(**q)).map(|(_, r)| *r as f64).collect();
        assert!(!v.is_empty(), "{}: no particle {what}", scene.name);
        (what, v)
    })
}

/// `domain.wall_sampling` keeps a wall what it is to the water: at the lattice start of the
/// tanks (the densities of the first step, computed before anything moves), the water beside
/// the floor and beside a side wall reads the interior's density within 0.3 %, with the walls
/// sampled 1, 2 and 3 times a spacing, in 2D and 3D. Would fail if the finer walls were
/// thinner or thicker than `wall_layers` spacings, off the water's plane in 2D, or their
/// volumes calibrated on the wrong lattice.
#[test]
fn finer_walls_give_the_water_beside_them_its_rest_density() {
    for (name, s) in [("hydrostatic_2d", "0.05"), ("hydrostatic", "0.1")] {
        for r in ["1", "2", "3"] {
            let scene = scene(name, &[("domain.wall_sampling", r), ("simulation.spacing", s)]);
            let mut sim = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
            sim.step().unwrap();
            let [interior, floor, wall] = by_place(&scene, &sim.densities()).map(|(_, v)| v.iter().sum::<f64>() / v.len() as f64);
            eprintln!("{name}, wall_sampling {r}: interior {interior:.2}, beside the floor {floor:.2}, beside the wall {wall:.2} kg/m^3");
            for (what, v) in [("floor", floor), ("wall", wall)] {
                assert!((v / interior - 1.0).abs() < 0.003, "{name}, wall_sampling {r}: beside the {what} {v:.2} against {interior:.2}");
            }
        }
    }
}

/// Water on the lattice starts at its rest density, in its interior and beside the floor and
/// a wall, in 2D and 3D (within 0.002 %): the particle mass is rho0 s^d over the kernel's
/// lattice sum and the walls' volumes are scaled alike (`Scene::particle_mass`). With mass
/// rho0 s^2 every 2D block started 0.086 % compressed, so that an eta under 0.045 % could
/// not pass the first step of the wave flume (measured 0.083 % after it, over 2 eta).
#[test]
fn water_on_the_lattice_starts_at_its_rest_density() {
    for (name, s) in [("hydrostatic_2d", "0.05"), ("hydrostatic", "0.1")] {
        for r in ["1", "2"] {
            let scene = scene(name, &[("domain.wall_sampling", r), ("simulation.spacing", s)]);
            let rho0 = scene.simulation.rest_density as f64;
            let sim = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
            for (what, v) in by_place(&scene, &sim.densities()) {
                let worst = v.iter().map(|d| (d / rho0 - 1.0).abs()).fold(0.0, f64::max);
                assert!(worst < 2e-5, "{name}, wall_sampling {r}: {what} up to {worst:.2e} off rho0");
            }
        }
    }
}

/// Walls that do not damp a wave: the first sloshing mode of a 2D tank (1 m long, water
/// 0.25 m deep, its surface started at rest as 2 cm cos(pi x / L), one fluid block per
/// column of the lattice; spacing 1 cm, 2 ms steps) keeps at least 0.83 of its height from
/// its first period to its second (0.908 measured; 0.86 on the finer walls' first layout,
/// a quarter spacing under the face) with the extrapolated boundary on walls sampled twice
/// a spacing (the wave flume's setting; linear theory: no loss). The mirrored
/// boundary on the water's lattice, the old default, keeps under 0.78 (0.73; VALIDATION.md section
/// 6: fitted over four periods, 0.92 and 0.74 per period, SPlisHSPlasH 0.68-0.81). The
/// signal is the end gauges' difference, (eta(0.05 L) - eta(0.95 L)) / (2 cos(0.05 pi)),
/// and the height per period its rms over the period.
#[test]
fn a_standing_wave_keeps_its_height_on_fine_extrapolated_walls() {
    let (s, length, depth, a, dt) = (0.01f64, 1.0f64, 0.25f64, 0.02f64, 0.002f64);
    let kd = std::f64::consts::PI / length * depth;
    let period = 2.0 * std::f64::consts::PI / (9.81 * std::f64::consts::PI / length * kd.tanh()).sqrt();
    let columns = (length / s).round() as usize;
    let mut text = format!(
        "[simulation]\ndimensions = 2\nspacing = {s}\ntime_step = {dt}\nartificial_viscosity = 0.0001\n[domain]\nmin = [0.0, 0.0]\n\
         max = [{length}, 0.5]\n"
    );
    for i in 0..columns {
        let xc = (i as f64 + 0.5) * s;
        let top = ((depth + a * (std::f64::consts::PI * xc / length).cos()) / s).round() * s;
        text += &format!("[[fluid]]\nmin = [{}, 0.0]\nmax = [{}, {top}]\n", i as f64 * s, (i + 1) as f64 * s);
    }
    for (n, x) in [("left", 0.05 * length), ("right", 0.95 * length)] {
        text += &format!("[[probe]]\nname = \"{n}\"\nkind = \"level\"\nposition = [{x}, 0.0]\n");
    }
    let kept = |model: &str, sampling: &str| {
        let o = [("solver.boundary_pressure".to_string(), model.to_string()), ("domain.wall_sampling".to_string(), sampling.to_string())];
        let scene = Scene::from_toml("standing wave", &text, &o).unwrap();
        let probes = Probes::new(&scene);
        let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
        let scale = 2.0 * (0.05 * std::f64::consts::PI).cos();
        let mut signal = Vec::new();
        while sim.time() < 2.1 * period {
            sim.step().unwrap();
            let v = sim.sample_probes(&probes);
            signal.push((v[0] - v[1]) / scale);
        }
        // The height over each of the first two periods: the rms of the signal over the
        // period (robust to the other modes the stepped lattice start excites; a damped
        // cosine's rms over a period is its mid-period height over sqrt 2).
        let steps = (period / dt).round() as usize;
        let rms = |n: usize| (signal[n * steps..(n + 1) * steps].iter().map(|v| v * v).sum::<f64>() / steps as f64).sqrt();
        let (first, second) = (rms(0), rms(1));
        let per_period = second / first;
        eprintln!(
            "{model}, wall_sampling {sampling}: rms height {:.1} mm over the first period, {:.1} mm over the second: {per_period:.3}",
            1e3 * first,
            1e3 * second
        );
        per_period
    };
    let fine = kept("extrapolated", "2");
    let old = kept("mirrored", "1");
    assert!(fine >= 0.83, "the wave keeps {fine:.3} of its height per period on fine extrapolated walls");
    assert!(old < 0.78, "test contrast: the mirrored walls on the water's lattice keep {old:.3} per period");
}

/// Finer walls hold an impact as the water's lattice does: `simple` to 0.8 s (the block
/// lands at 4.9 m/s and throws sheets up the walls at 20-35 m/s) with the walls sampled
/// twice a spacing loses no water and leaves none in a wall. With the finer wall's first
/// layer at a quarter spacing under its face (until 2026-12-24) it was as soft as the
/// continuum: 2 533 particles went through the walls and the floor and the run exited 0;
/// now every such step is retaken (`StepStats::breached`), so the run would fail instead.
#[test]
fn finer_walls_hold_the_simple_impact() {
    let scene = scene("simple", &[("domain.wall_sampling", "2"), ("simulation.end_time", "0.8")]);
    let mut sim = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
    let zone = scene.breach_zone();
    while sim.time() < 0.8 - 1e-9 {
        let st = sim.step_until(0.8).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((st.lost, st.breached), (0, 0), "at {:.3} s", sim.time());
    }
    let x = sim.positions();
    let (lo, hi) = scene.domain_box();
    let past = x.iter().filter(|p| p.y < hi.y && !(p.cmpge(lo).all() && p.cmple(hi).all())).count();
    eprintln!("simple on walls sampled twice a spacing: {past} particles outside the box below the wall tops, none in a wall");
    assert_eq!(x.iter().filter(|&&p| zone.holds(p)).count(), 0);
}

/// A pressure probe reads the same pressure whatever the walls' sampling: the 2D tank at
/// rest (20 layers, extrapolated walls, 2 s), its floor read at x = 0.5 m by a sensor two
/// spacings across, on walls sampled once, twice and three times a spacing, against the
/// water's weight over the floor `rho0 g L` (L the volume level, 1 m). The sensor divides
/// the push on the particles behind it by the face their first layer stands for. It used
/// to count a spacing of face per particle, so on walls sampled twice it read half the
/// pressure or a quarter (when the second layer, a spacing deep, fell inside its "first
/// layer" by rounding); both would fail here. Measured within 0.5 % at every sampling.
#[test]
fn pressure_probes_read_the_same_on_finer_walls() {
    for sampling in ["1", "2", "3"] {
        let s = scene(
            "hydrostatic_2d",
            &[
                ("solver.boundary_pressure", "extrapolated"),
                ("domain.wall_sampling", sampling),
                ("probe", r#"[{name = "floor", kind = "pressure", position = [0.5, 0.0], size = 0.1}]"#),
            ],
        );
        let (mass, probes) = (s.particle_mass() as f64, Probes::new(&s));
        let mut sim = Simulation::new(s, Exec::Rayon).unwrap();
        let weight = mass * sim.fluid_count() as f64 * 9.81;
        let ratio = probe_means(&mut sim, &probes, 1.5, 2.0)[0] / weight;
        println!("wall_sampling {sampling}: floor pressure {ratio:.4} of rho0 g L");
        assert!((ratio - 1.0).abs() < 0.02, "wall_sampling {sampling}: the floor sensor reads {ratio:.4} of rho0 g L");
    }
}

/// A pressure probe on a box's far face, the box's height not a whole number of spacings,
/// on walls sampled twice: the box is built 0.25 m tall for its 0.23 (a spacing is 0.05 m),
/// the probe's face rounds to the spacing and the box's shell to the finer pitch, so the
/// shell's top layer lies a whole spacing under the face. The probe took its first layer
/// to end three quarters of a spacing deep, found none and read inf; its first layer is
/// now the shallowest behind the face. The 2D tank at rest around the box, 4.5 s, the
/// box's top read against rho0 g (L - 0.55 m), L the volume level with the box's area
/// over the 1 m floor. Measured 1.050 (extrapolated, 3.5-4.5 s).
#[test]
fn a_pressure_probe_reads_a_boxs_rounded_face() {
    let s = scene(
        "hydrostatic_2d",
        &[
            ("solver.boundary_pressure", "extrapolated"),
            ("domain.wall_sampling", "2"),
            ("obstacle", "[{min = [0.2, 0.3], max = [0.8, 0.53]}]"),
            (
                "fluid",
                "[{min = [0, 0], max = [1, 0.3]}, {min = [0, 0.3], max = [0.2, 0.55]}, {min = [0.8, 0.3], max = [1, 0.55]}, \
                 {min = [0, 0.55], max = [1, 1]}]",
            ),
            ("probe", r#"[{name = "top", kind = "pressure", position = [0.5, 0.55], size = 0.1}]"#),
        ],
    );
    let (mass, probes) = (s.particle_mass() as f64, Probes::new(&s));
    let mut sim = Simulation::new(s, Exec::Rayon).unwrap();
    let level = mass * sim.fluid_count() as f64 / 1000.0 + 0.6 * 0.25;
    let ratio = probe_means(&mut sim, &probes, 3.5, 4.5)[0] / (1000.0 * 9.81 * (level - 0.55));
    println!("the box's top reads {ratio:.4} of rho0 g (L - 0.55 m), L = {level:.4} m");
    assert!(ratio.is_finite() && (ratio - 1.0).abs() < 0.1, "the box's top reads {ratio:.4} of rho0 g (L - 0.55 m)");
}
