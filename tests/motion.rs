//! Obstacles on a prescribed path (`[obstacle.motion]`, `scene/motion.rs`): the boundary
//! particles are where the path puts them after every step (retaken steps included), a
//! piston pushes the water without compressing it (its velocity is in the source term), a
//! spinning disc drags the water round only through its friction (its velocity is in the
//! wall friction), seq and rayon stay bitwise equal, a checkpoint resumes bitwise, a force
//! probe reads the moving obstacle, and bad motions are refused with one line.

use glam::Vec3;
use iisph_core::checkpoint::Checkpoint;
use iisph_core::{Exec, Scene, Simulation};

/// A 2D tank 1 m wide with 0.3 m of water right of a piston 6 cm thick at x = 0.04 m.
fn piston(motion: &str, overrides: &[(&str, &str)]) -> Scene {
    let text = format!(
        r#"
[simulation]
dimensions = 2
spacing = 0.02
time_step = 0.002
frames = 10
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0]
max = [1.0, 0.6]

[[fluid]]
min = [0.1, 0.0]
max = [1.0, 0.3]

[[obstacle]]
min = [0.04, 0.0]
max = [0.1, 0.55]
[obstacle.motion]
{motion}
"#
    );
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::from_toml("piston", &text, &o).unwrap_or_else(|e| panic!("{e}"))
}

/// Pushes 0.1 m in 0.5 s, then holds: `0.05 (1 - cos(pi t / 0.5))` in 10 linear pieces
/// (up to 0.31 m/s).
const PUSH: &str = r#"type = "keyframes"
times = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
offsets = [[0.0, 0.0], [0.00245, 0.0], [0.00955, 0.0], [0.02061, 0.0], [0.03455, 0.0], [0.05, 0.0],
           [0.06545, 0.0], [0.07939, 0.0], [0.09045, 0.0], [0.09755, 0.0], [0.1, 0.0]]"#;

/// The moving particles of `sim` are the scene's moving particles as built, moved by the
/// obstacle's pose at the simulation's time (as sets: the solver keeps them key-sorted).
fn assert_placed(sim: &Simulation) {
    let scene = sim.scene();
    let built = scene.build().moving_x;
    let pose = scene.path_of(0).expect("obstacle 0 moves").pose(sim.time());
    let (x, _) = sim.boundary();
    let mut now: Vec<[u32; 3]> = x[x.len() - built.len()..].iter().map(|p| p.to_array().map(f32::to_bits)).collect();
    let mut want: Vec<[u32; 3]> = built.iter().map(|&p| pose.apply(p).to_array().map(f32::to_bits)).collect();
    now.sort();
    want.sort();
    assert_eq!(now, want, "the moving particles are not at the pose of t = {}", sim.time());
}

/// While the piston pushes in, every step's densest particle stays within 1 % of rho0 and
/// the water keeps as far from the moving face as it keeps from the same piston held still
/// (the closest particle within a tenth of a spacing of the still run's closest; the water
/// settles onto the walls of the lattice it starts on in both); the water next to the face
/// moves with it. The boundary particles are at the path's pose after every step, on the
/// fixed step and on one of 9 ms whose steps are retaken (their obstacle put back where it
/// was).
#[test]
fn a_piston_pushes_the_water_without_compressing_it() {
    // (densest particle, closest approach to the face in spacings, last gap in metres)
    let run = |scene: Scene| {
        let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
        let moves = sim.scene().has_moving_parts();
        let (mut worst, mut closest, mut gap) = (0.0f32, f32::INFINITY, 0.0);
        while sim.time() < 0.5 - 1e-9 {
            let st = sim.step_until(0.5).unwrap();
            if moves {
                assert_placed(&sim);
            }
            worst = worst.max(st.max_density_error);
            let face = 0.1 + sim.scene().path_of(0).map_or(0.0, |p| p.pose(sim.time()).offset.x);
            gap = sim.positions().iter().map(|p| p.x).fold(f32::INFINITY, f32::min) - face;
            closest = closest.min(gap / 0.02);
        }
        (worst, closest, gap)
    };
    let (worst, closest, gap) = run(piston(PUSH, &[]));
    let mut held = piston(PUSH, &[]);
    held.obstacles[0].motion = None;
    let (worst_held, closest_held, _) = run(held);
    eprintln!(
        "piston: densest particle {:.3} % over rho0 pushing ({:.3} % held), closest {closest:.3} spacings from the face \
         ({closest_held:.3} held), {gap} m at the end",
        100.0 * worst,
        100.0 * worst_held
    );
    assert!(worst < 0.01, "the piston compresses the water {:.2} %", 100.0 * worst);
    assert!(closest > closest_held - 0.1, "the water comes {closest} spacings near the moving face, {closest_held} near the still one");
    // The water stays at the face: the first particles about half a spacing from it.
    assert!(gap < 0.02, "the water left the piston's face: a gap of {gap} m");

    // Steps of 9 ms are retaken (16 of them). At 10 ms the run is refused at step 2 since
    // 2D water starts at rest density (`Scene::particle_mass`): 0.205 % measured against 2
    // eta = 0.200 % after five retakes, which keep most of the compression they inherit.
    let mut coarse = Simulation::new(piston(PUSH, &[("simulation.time_step", "0.009")]), Exec::Rayon).unwrap();
    let mut retaken = 0;
    while coarse.time() < 0.5 - 1e-9 {
        retaken += coarse.step_until(0.5).unwrap().rejected;
        assert_placed(&coarse);
    }
    assert!(retaken > 0, "no step was retaken: the rewind of the obstacle was not tried");
}

/// A disc spinning at 360 degrees a second in a tank of water at rest drags the water next
/// to it round in its own sense when its surface has friction, and leaves it (nearly) at
/// rest without: the disc's velocity enters the wall friction. The mean tangential speed of
/// the water within 3 spacings of its surface, after 0.6 s.
#[test]
fn a_spinning_disc_drags_the_water_round_only_through_its_friction() {
    let spin = |friction: &str| {
        let text = r#"
[simulation]
dimensions = 2
spacing = 0.02
time_step = 0.002
frames = 10
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0]
max = [1.0, 1.1]

[[fluid]]
min = [0.0, 0.0]
max = [1.0, 1.0]

[[obstacle]]
shape = "sphere"
min = [0.35, 0.35]
max = [0.65, 0.65]
[obstacle.motion]
type = "keyframes"
times = [0.0, 10.0]
angles = [0.0, 3600.0]
"#;
        let scene = Scene::from_toml("spin", text, &[("obstacle.0.friction".into(), friction.into())]).unwrap();
        let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
        sim.step_until(0.6).unwrap();
        while sim.time() < 0.6 - 1e-9 {
            sim.step_until(0.6).unwrap();
        }
        let (c, r, surface) = (Vec3::new(0.5, 0.5, 0.0), 0.15, std::f32::consts::TAU * 0.15);
        let (x, v) = (sim.positions(), sim.velocities());
        let near: Vec<f32> = x
            .iter()
            .zip(&v)
            .filter(|(p, _)| (p.distance(c) - r) < 0.06)
            .map(|(p, u)| {
                let d = *p - c;
                (d.x * u.y - d.y * u.x) / d.length()
            })
            .collect();
        assert!(near.len() > 50, "{} particles next to the disc", near.len());
        near.iter().sum::<f32>() / near.len() as f32 / surface
    };
    let (with, without) = (spin("0.05"), spin("0.0"));
    eprintln!("spinning disc: water next to it turns at {with:.3} of the surface speed with friction, {without:.4} without");
    assert!(with > 0.1, "a disc with friction drags the water at {with} of its surface speed");
    assert!(without.abs() < 0.02, "a disc without friction drags the water at {without} of its surface speed");
}

/// seq and rayon stay bitwise equal over 100 steps with a piston swinging (a sine).
#[test]
fn seq_and_rayon_are_bitwise_equal_with_a_moving_obstacle() {
    let scene = piston("type = \"sine\"\namplitude = [0.03, 0.0]\nfrequency = 2.0\nramp = 0.1", &[("simulation.spacing", "0.01")]);
    let mut a = Simulation::new(scene.clone(), Exec::Seq).unwrap();
    let mut b = Simulation::new(scene, Exec::Rayon).unwrap();
    for step in 1..=100 {
        let (sa, sb) = (a.step().unwrap(), b.step().unwrap());
        assert_eq!(sa.iterations, sb.iterations, "step {step}");
        assert_eq!(a.state_hash(), b.state_hash(), "states differ after step {step}");
    }
    assert_eq!(a.pressures(), b.pressures());
}

/// 40 steps, a checkpoint, 60 more: the state of 100 uninterrupted steps, the piston where
/// its path puts it.
#[test]
fn a_run_with_a_moving_obstacle_resumes_bitwise() {
    let scene = piston("type = \"sine\"\namplitude = [0.03, 0.0]\nfrequency = 2.0\nramp = 0.1", &[]);
    let mut whole = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
    let mut first = Simulation::new(scene, Exec::Rayon).unwrap();
    for _ in 0..40 {
        whole.step().unwrap();
        first.step().unwrap();
    }
    let ck = Checkpoint::from_bytes("test", &first.checkpoint().to_bytes()).unwrap();
    let mut second = Simulation::from_checkpoint(ck, Exec::Rayon).unwrap();
    assert_placed(&second);
    for _ in 0..60 {
        whole.step().unwrap();
        second.step().unwrap();
    }
    assert_eq!(second.state_hash(), whole.state_hash());
    assert_placed(&second);
}

/// Each bad motion is refused with one line that names it.
#[test]
fn bad_motions_are_refused_with_one_line() {
    let cases: &[(&str, &str)] = &[
        ("type = \"swing\"", "unknown variant"),
        ("type = \"sine\"\namplitude = [0.01, 0.0]", "needs frequency"),
        ("type = \"sine\"\nfrequency = 1.0", "needs amplitude"),
        ("type = \"sine\"\nfrequency = -1.0\namplitude = [0.01, 0.0]", "positive number of Hz"),
        ("type = \"sine\"\nfrequency = 1.0\namplitude = [0.01, 0.0]\ntimes = [0.0]", "belong to type = \"keyframes\""),
        ("type = \"keyframes\"\ntimes = [0.0, 1.0]", "need offsets"),
        ("type = \"keyframes\"\ntimes = [1.0, 0.5]\noffsets = [[0.0, 0.0], [0.1, 0.0]]", "strictly increasing"),
        ("type = \"keyframes\"\ntimes = [0.0, 1.0]\noffsets = [[0.0, 0.0]]", "1 offsets for 2 times"),
        ("type = \"keyframes\"\ntimes = [0.0, 1.0]\noffsets = [[0.0, 0.0], [2.0, 0.0]]", "outside the domain"),
        ("type = \"sine\"\nfrequency = 1.0\nangle = 10.0\naxis = [1.0, 0.0]", "does not apply in a 2D scene"),
        ("type = \"sine\"\nfrequency = 1.0\namplitude = [0.01, 0.0]\nramp = -1.0", "not negative"),
    ];
    let text = |motion: &str| {
        format!(
            "[simulation]\ndimensions = 2\nspacing = 0.02\ntime_step = 0.002\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 0.6]\n[[fluid]]\nmin = [0.1, 0.0]\n\
             max = [1.0, 0.3]\n[[obstacle]]\nmin = [0.04, 0.0]\nmax = [0.1, 0.55]\n[obstacle.motion]\n{motion}\n"
        )
    };
    for (motion, want) in cases {
        let e = Scene::from_toml("bad", &text(motion), &[]).and_then(|s| s.validate().map(|_| s)).err();
        let line = e.unwrap_or_else(|| panic!("accepted: {motion}")).to_string();
        assert!(line.contains(want) && line.lines().count() == 1, "{motion}: {line}");
    }
    let solved = Scene::from_toml("bad", &text(PUSH), &[("solver.boundary_pressure".into(), "solved".into())]).map(|_| ());
    assert!(solved.unwrap_err().to_string().contains("need solver.boundary_pressure = \"mirrored\" or \"extrapolated\""));
    // The extrapolated still walls with a mirrored piston (its samples keep p_b = 0).
    let extrapolated = Scene::from_toml("ok", &text(PUSH), &[("solver.boundary_pressure".into(), "extrapolated".into())]);
    assert!(extrapolated.is_ok(), "{:?}", extrapolated.err());
    // A sine whose phase puts the piston onto the water at t = 0.
    let onto = Scene::from_toml("bad", &text("type = \"sine\"\nfrequency = 1.0\namplitude = [0.02, 0.0]\nphase = 90.0"), &[]).unwrap();
    let line = Simulation::new(onto, Exec::Seq).err().expect("refused").to_string();
    assert!(line.contains("obstacle 0 starts, at t = 0, within half a spacing of") && line.lines().count() == 1, "{line}");
}

/// A force probe on a moving obstacle sums over its particles where its path has them: the
/// piston held on its path (key frames that stay at 0) in the tank at rest carries the
/// water's hydrostatic thrust, rho0 g L^2 / 2 per metre (L the level at the piston, by a
/// gauge), within 3 %, as the same piston standing does; and one swinging at 1 Hz feels
/// the water's push and pull (its pressure force's x swings both ways about the thrust).
#[test]
fn a_force_probe_reads_a_moving_obstacle() {
    let probes = r#"[{name = "piston", kind = "force", target = "obstacle.0"}, {name = "level", kind = "level", position = [0.15, 0.0]}]"#;
    let held = "type = \"keyframes\"\ntimes = [0.0, 10.0]\noffsets = [[0.0, 0.0], [0.0, 0.0]]";
    let thrust = |motion: &str, still: bool| {
        let mut scene = piston(motion, &[("probe", probes)]);
        if still {
            scene.obstacles[0].motion = None;
        }
        let probes = iisph_core::probes::Probes::new(&scene);
        let names = probes.names().to_vec();
        let (fx, level) = (names.iter().position(|n| n == "piston_pressure_x").unwrap(), names.iter().position(|n| n == "level").unwrap());
        let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
        let (mut sum, mut lsum, mut n, mut lo, mut hi) = (0.0, 0.0, 0, f64::INFINITY, f64::NEG_INFINITY);
        while sim.time() < 1.5 - 1e-9 {
            sim.step_until(1.5).unwrap();
            if sim.time() > 1.0 {
                let v = sim.sample_probes(&probes);
                (sum, lsum, n) = (sum + v[fx], lsum + v[level], n + 1);
                (lo, hi) = (lo.min(v[fx]), hi.max(v[fx]));
            }
        }
        (sum / n as f64, lsum / n as f64, lo, hi)
    };
    let (moving, level, _, _) = thrust(held, false);
    let (standing, _, _, _) = thrust(held, true);
    let expected = 1000.0 * 9.81 * level * level / 2.0;
    eprintln!("piston thrust: held on its path {moving:.1} N/m, standing {standing:.1}, rho0 g L^2 / 2 = {expected:.1} (L = {level:.4} m)");
    // The water pushes the piston towards -x.
    assert!((-moving / expected - 1.0).abs() < 0.03, "held on its path: {moving} N/m against {expected}");
    assert!((-standing / expected - 1.0).abs() < 0.03, "standing: {standing} N/m against {expected}");
    let (mean, _, lo, hi) = thrust("type = \"sine\"\namplitude = [0.01, 0.0]\nfrequency = 1.0\nramp = 0.5", false);
    eprintln!("swinging piston: pressure force x from {lo:.1} to {hi:.1} N/m, mean {mean:.1}");
    assert!(lo < mean - 0.1 * expected && hi > mean + 0.1 * expected, "the swinging piston's force does not swing: {lo} to {hi}");
}
