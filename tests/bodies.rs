//! Rigid bodies coupled both ways (`[obstacle.body]`, `iisph_core::bodies`): a box of half
//! water's density floats half submerged (2D and 3D), one of 1.2 times sinks to the floor,
//! one released tilted rights itself (2D and 3D), seq and rayon stay bitwise equal with a
//! body in the water, a checkpoint resumes it bitwise, bad bodies are refused with one
//! line, and a fixed submerged disc carries its buoyancy (with the mirrored boundary;
//! tests/shapes.rs has the extrapolated one's and the mesh sphere's).

use iisph_core::checkpoint::Checkpoint;
use iisph_core::probes::Probes;
use iisph_core::{Exec, Scene, Simulation};

/// A 2D tank 1 m wide with 0.3 m of water and a box 0.2 x 0.1 m (its `body` table given)
/// resting on the surface, centred at x = 0.5; level gauges 0.15 m from each wall.
fn tank_2d(body: &str, overrides: &[(&str, &str)]) -> Scene {
    load(&tank_text(body), overrides)
}

fn tank_text(body: &str) -> String {
    format!(
        r#"
[simulation]
dimensions = 2
spacing = 0.01
time_step = 0.002
adaptive_time_step = true
end_time = 1.0
frames = 20
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0]
max = [1.0, 0.8]

[[fluid]]
min = [0.0, 0.0]
max = [1.0, 0.3]

[[obstacle]]
min = [0.4, 0.3]
max = [0.6, 0.4]
[obstacle.body]
{body}

[[probe]]
name = "left"
kind = "level"
position = [0.15, 0.0]

[[probe]]
name = "right"
kind = "level"
position = [0.85, 0.0]
"#
    )
}

fn load(text: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::from_toml("bodies", text, &o).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `scene` to `t_end` and returns, over the samples every 10 ms from `from` on, the
/// means of the body's lowest point (its centre less half its height, `half`) and of the
/// water level (the mean of the scene's level probes).
fn mean_bottom_and_level(scene: Scene, half: f32, from: f64, t_end: f64) -> (f64, f64) {
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let (mut bottom, mut level, mut n) = (0.0, 0.0, 0.0);
    let mut t = 0.0;
    while t < t_end - 1e-9 {
        t += 0.01;
        while sim.time() < t - 1e-12 {
            sim.step_until(t).unwrap_or_else(|e| panic!("{e}"));
        }
        if t >= from {
            let b = sim.bodies()[0];
            let gauges = sim.sample_probes(&probes);
            bottom += (b.centre.y - half) as f64;
            level += gauges.iter().sum::<f64>() / gauges.len() as f64;
            n += 1.0;
        }
    }
    (bottom / n, level / n)
}

/// A box 0.4 x 0.2 m of half water's density settles with half its height, 0.1 m (10
/// spacings), under the water level: the draft (mean level less mean bottom over 2-6 s,
/// through the heave's oscillation) within 3 %.
#[test]
fn a_box_of_half_water_density_floats_half_submerged_2d() {
    let scene = tank_2d("density = 500", &[("obstacle.0.min", "[0.3, 0.3]"), ("obstacle.0.max", "[0.7, 0.5]")]);
    let (bottom, level) = mean_bottom_and_level(scene, 0.1, 2.0, 6.0);
    let draft = level - bottom;
    println!("2D: bottom {bottom:.4} m, level {level:.4} m, draft {draft:.4} m (0.1)");
    assert!((draft - 0.1).abs() < 0.03 * 0.1, "draft {draft:.4} m, not 0.1 m within 3 %");
}

/// A 3D tank 0.9 m square with 0.3 m of water at a spacing of 0.025 m and a box (its
/// `body` table given) 0.3 x 0.2 x 0.3 m resting on the surface at the middle, level
/// gauges near two corners.
fn tank_3d(body: &str, overrides: &[(&str, &str)]) -> Scene {
    let text = format!(
        r#"
[simulation]
spacing = 0.025
time_step = 0.004
adaptive_time_step = true
end_time = 1.0
frames = 20
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0, 0.0]
max = [0.9, 0.8, 0.9]

[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.9, 0.3, 0.9]

[[obstacle]]
min = [0.3, 0.3, 0.3]
max = [0.6, 0.5, 0.6]
[obstacle.body]
{body}

[[probe]]
name = "corner"
kind = "level"
position = [0.125, 0.0, 0.125]

[[probe]]
name = "other_corner"
kind = "level"
position = [0.775, 0.0, 0.775]
"#
    );
    load(&text, overrides)
}

/// The same in 3D: a box 0.3 x 0.2 x 0.3 m of half water's density in a tank 0.9 m square,
/// at a spacing of 0.025 m: draft 0.1 m within 3 %.
#[test]
fn a_box_of_half_water_density_floats_half_submerged_3d() {
    let (bottom, level) = mean_bottom_and_level(tank_3d("density = 500", &[]), 0.1, 1.5, 4.0);
    let draft = level - bottom;
    println!("3D: bottom {bottom:.4} m, level {level:.4} m, draft {draft:.4} m (0.1)");
    assert!((draft - 0.1).abs() < 0.03 * 0.1, "draft {draft:.4} m, not 0.1 m within 3 %");
}

/// A box of 1.2 times water's density sinks through the water and comes to rest at the
/// floor: its bottom ends within 3 spacings of the floor (a film of one or two fluid
/// particles stays under it, held by the pressure of its excess weight; measured 2.7
/// spacings), at rest, and no longer sinking over its last second.
#[test]
fn a_box_denser_than_water_sinks_to_the_floor() {
    let mut sim = Simulation::new(tank_2d("density = 1200", &[]), Exec::Rayon).unwrap();
    let mut bottom = Vec::new();
    for k in 1..=8 {
        let t = 0.5 * k as f64;
        while sim.time() < t {
            sim.step_until(t).unwrap_or_else(|e| panic!("{e}"));
        }
        bottom.push(sim.bodies()[0].centre.y - 0.05);
    }
    let b = sim.bodies()[0];
    println!("sunk: bottom {bottom:.4?} m, speed {:.4} m/s", b.velocity.length());
    assert!(bottom[0] < 0.29 && bottom[1] < bottom[0], "it does not sink: {bottom:?}");
    let last = bottom[7];
    assert!(last < 0.03, "its bottom rests {last:.4} m above the floor, more than 3 spacings");
    assert!((bottom[5] - last).abs() < 0.002, "still moving over the last second: {bottom:?}");
    assert!(b.velocity.length() < 0.05, "still moving at {} m/s", b.velocity.length());
}

/// A flat box (0.2 x 0.1 m) of half water's density dropped 1 cm onto the water turned by
/// 30 degrees comes to float flat: its angle within 3 degrees of level after 4 s, while
/// without the water's torque (dropped untilted) it would stay at whatever angle it had.
#[test]
fn a_box_released_tilted_rights_itself() {
    // Lifted so that its lowest corner clears the water: half the diagonal's reach.
    let scene = tank_2d("density = 500\nangle = 30", &[("obstacle.0.min", "[0.4, 0.37]"), ("obstacle.0.max", "[0.6, 0.47]")]);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let angle = |sim: &Simulation| {
        let (axis, a) = sim.bodies()[0].rotation.to_axis_angle();
        (a * axis.z.signum()).to_degrees()
    };
    assert!((angle(&sim) - 30.0).abs() < 1e-3);
    while sim.time() < 4.0 {
        sim.step_until(4.0).unwrap_or_else(|e| panic!("{e}"));
    }
    // A flat box is level at any multiple of 180 degrees.
    let off = ((angle(&sim) + 90.0).rem_euclid(180.0) - 90.0).abs();
    println!("righted: angle {:.2} deg, {off:.2} from level", angle(&sim));
    assert!(off < 3.0, "{:.2} degrees from level after 4 s", off);
}

/// Seq and rayon take the same steps with a body in the water, bitwise, and a checkpoint
/// taken mid-run resumes bitwise (the body away from every wall and contact).
#[test]
fn seq_and_rayon_agree_and_a_checkpoint_resumes_with_a_body() {
    let scene = tank_2d("density = 500", &[("simulation.spacing", "0.02")]);
    let run = |exec: Exec| {
        let mut sim = Simulation::new(scene.clone(), exec).unwrap();
        for _ in 0..40 {
            sim.step().unwrap();
        }
        sim
    };
    let (seq, mut par) = (run(Exec::Seq), run(Exec::Rayon));
    assert_eq!(seq.state_hash(), par.state_hash());
    assert_eq!(seq.bodies(), par.bodies());
    let mut resumed =
        Simulation::from_checkpoint(Checkpoint::from_bytes("mid", &par.checkpoint().to_bytes()).unwrap(), Exec::Rayon).unwrap();
    for _ in 0..30 {
        par.step().unwrap();
        resumed.step().unwrap();
    }
    assert_eq!(par.state_hash(), resumed.state_hash());
    // The running mean force is not in the checkpoint: compared from a fresh start.
    par.mark_bodies();
    resumed.mark_bodies();
    assert_eq!(par.bodies(), resumed.bodies());
}

/// Bad bodies are refused with one line that names the problem.
#[test]
fn bad_bodies_are_refused() {
    let cases = [
        ("mass = 5.0\ndensity = 500.0", "exactly one of density"),
        ("velocity = [0.0, 0.0]", "exactly one of density"),
        ("density = -1.0", "positive"),
        ("density = 500.0\naxis = [1.0, 0.0, 0.0]", "2D scene"),
        ("density = 500.0\nspin = 1.0", "spin"),
        ("density = 500.0\nvelocity = [0.0, 1.0, 2.0]", "3 components"),
        ("density = 500.0\n[obstacle.motion]\ntype = \"sine\"\nfrequency = 1.0\namplitude = [0.01, 0.0]", "both a motion and a body"),
    ];
    for (body, want) in cases {
        let err = Scene::from_toml("bad", &tank_text(body), &[]).map(|_| ()).unwrap_err().to_string();
        assert!(err.contains(want) && !err.contains('\n'), "{body}: {err}");
    }
    // Turned onto the water at t = 0.
    let on_water = tank_2d("density = 500\nangle = 30", &[]);
    let err = Simulation::new(on_water, Exec::Seq).map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("obstacle 0") && err.contains("clear of the water"), "{err}");
    // Thrown at 100 m/s: its particles' speed is the step's largest, over the speed limit
    // (the water alone would have let it run through the tank).
    let mut thrown = Simulation::new(tank_2d("density = 500\nvelocity = [100.0, 0.0]", &[]), Exec::Seq).unwrap();
    let err = thrown.step().map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("moving wall") && err.contains("100.00 m/s"), "{err}");
    // A force probe on a body.
    let probe = "\n[[probe]]\nname = \"f\"\nkind = \"force\"\ntarget = \"obstacle.0\"\n";
    let err = Scene::from_toml("bad", &(tank_text("density = 500") + probe), &[]).map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("bodies.csv"), "{err}");
}

/// The force on a fixed, fully submerged body is its buoyancy: a `force` probe on a still
/// disc (2D, radius 0.1 m = 10 spacings) under 0.2 m of water reads rho0 g pi r^2 per metre
/// upward within 3 %, the mean over 1.5-3 s at rest. (The step-to-step force scatters by
/// more than the buoyancy itself, so only a long mean is the buoyancy. In 3D, a sphere of
/// 5 spacings' radius at 0.02 m reads 3.9 % under, one of 8 spacings 2.6 % under (VALIDATION.md
/// section 7); neither is asserted here: a 3D run takes minutes.)
#[test]
fn a_fixed_submerged_disc_carries_its_buoyancy() {
    let (spacing, r) = (0.01f32, 0.1f32);
    let text = format!(
        r#"
[simulation]
dimensions = 2
spacing = {spacing}
time_step = 0.004
adaptive_time_step = true
end_time = 3.0
frames = 30
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0]
max = [0.6, 0.8]

[[fluid]]
min = [0.0, 0.0]
max = [0.6, 0.5]

[[obstacle]]
shape = "sphere"
min = [{lo}, {ylo}]
max = [{hi}, {yhi}]

[[probe]]
name = "disc"
kind = "force"
target = "obstacle.0"
"#,
        lo = 0.3 - r,
        hi = 0.3 + r,
        ylo = 0.2 - r,
        yhi = 0.2 + r,
    );
    let scene = load(&text, &[]);
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let (mut fy, mut n) = (0.0, 0.0);
    while sim.time() < 3.0 {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        if sim.time() > 1.5 {
            // The pressure and friction parts' y components (x, y each).
            let v = sim.sample_probes(&probes);
            fy += v[1] + v[3];
            n += 1.0;
        }
    }
    let fy = fy / n;
    let want = 1000.0 * 9.81 * std::f64::consts::PI * (r as f64).powi(2);
    println!("the disc carries {fy:.2} N/m upward, buoyancy {want:.2} N/m ({:+.2} %)", 100.0 * (fy / want - 1.0));
    assert!((fy / want - 1.0).abs() < 0.03, "{fy:.2} N/m upward, buoyancy {want:.2} N/m");
}

/// The same in 3D: a flat box (0.3 x 0.15 x 0.3 m) of half water's density released
/// turned by 25 degrees about z, just clear of the water, floats level within 3 degrees
/// after 3 s (its up axis within 3 degrees of y).
#[test]
fn a_box_released_tilted_rights_itself_3d() {
    let flat = [("obstacle.0.min", "[0.3, 0.375, 0.3]"), ("obstacle.0.max", "[0.6, 0.525, 0.6]")];
    let mut sim = Simulation::new(tank_3d("density = 500\nangle = 25", &flat), Exec::Rayon).unwrap();
    while sim.time() < 3.0 {
        sim.step_until(3.0).unwrap_or_else(|e| panic!("{e}"));
    }
    let up = sim.bodies()[0].rotation * glam::Vec3::Y;
    // A flat box is level with either face up.
    let off = up.y.abs().clamp(0.0, 1.0).acos().to_degrees();
    println!("3D righted: up axis {up:?}, {off:.2} degrees from vertical");
    assert!(off < 3.0, "{off:.2} degrees from level after 3 s");
}
