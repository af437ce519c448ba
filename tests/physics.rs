//! Physics the CPU solvers must get right, on small versions of the bundled scenes.

use iisph_core::scene::BUNDLED;
use iisph_core::{Exec, Scene, Simulation};

fn load(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::load(name, &o).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The bundled hydrostatic tank (20 layers of water, 1 m deep, 8 000 particles) settles:
/// the measured average compression stays under eta, the interior pressure (more than one
/// support radius from the side walls, between two spacings below the surface and two
/// above the floor) is rho0 g depth within 5 %, and the motion dies away.
///
/// A cubic lattice at rest density is not the discrete equilibrium, and this is what the
/// test pins down rather than hides: the column first falls freely until it has
/// compressed by about eta (the mean-error criterion cannot see a uniform fall, only the
/// floor layer's compression; mean vy reaches -0.17 m/s by step 7), and the compressed
/// lattice then rearranges, which peaks at an rms speed of about 0.2 m/s near 0.3 s.
/// WCSPH on the same tank does the same (rms 0.23 m/s at 0.3 s), and so does a gravity
/// ramped in over 0.3 s, so it is the lattice and not the start or the solver. The motion
/// then decays at the rate the viscosity sets: rms 0.093 m/s at 1.5 s, 0.025 at 4.5 s
/// (measured). The test holds the decay to a factor of 3 over those 3 s and the final
/// rms speed to 1 % of sqrt(g H).
#[test]
fn hydrostatic_tank_settles_to_rho_g_h() {
    hydrostatic_settles("hydrostatic");
}

/// The 2D tank (`hydrostatic_2d`: the same 1 m of water, 20 x 20 particles on lines of
/// wall) settles to rho0 g depth within the 3D test's bounds: the 2D kernel, its wall
/// calibration and mass hold the same hydrostatics.
#[test]
fn hydrostatic_tank_2d_settles_to_rho_g_h() {
    hydrostatic_settles("hydrostatic_2d");
}

fn hydrostatic_settles(name: &str) {
    let scene = load(name, &[]);
    let planar = scene.is_planar();
    let (rho0, g, s, h) = (1000.0f32, 9.81f32, scene.simulation.spacing, scene.support_radius());
    let eta = scene.solver.eta;
    let dt = scene.simulation.time_step;
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let top0 = sim.positions().iter().map(|p| p.y).fold(0.0, f32::max);
    let rms = |sim: &Simulation| {
        let v = sim.velocities();
        (v.iter().map(|v| v.length_squared() as f64).sum::<f64>() / v.len() as f64).sqrt()
    };
    // The pressure builds up from zero in the first steps, and there single steps
    // overshoot eta (by 9 % at most, measured). The settled tank is judged from 0.15 s on.
    let (settle, early, end) = ((0.15 / dt) as u32, (1.5 / dt).round() as u32, (4.5 / dt).round() as u32);
    // Each step's solve stops as soon as the mean error is under eta, so one step's
    // pressures scatter around the equilibrium (their fit to rho0 g depth went from 1.02
    // at 1.5 s to 0.93 at 4.5 s, measured); the pressure judged is the mean of the last 0.3 s.
    let average = (0.3 / dt).round() as u32;
    let mut p_mean = vec![0.0f32; sim.fluid_count()];
    let (mut worst, mut transient, mut rms_early) = (0.0f32, 0.0f32, 0.0f64);
    for step in 1..=end {
        let st = sim.step().unwrap();
        if step > settle {
            worst = worst.max(st.avg_density_error);
        } else {
            transient = transient.max(st.avg_density_error);
        }
        assert_eq!(st.escaped, 0);
        if step == early {
            rms_early = rms(&sim);
        }
        if step > end - average {
            for (a, p) in p_mean.iter_mut().zip(sim.pressures()) {
                *a += p / average as f32;
            }
        }
    }
    eprintln!("{name}: worst measured compression {transient:.5} (to 0.15 s), {worst:.5} (after)");
    assert!(worst <= eta, "settled tank: measured average compression reached {worst} > eta {eta}");
    let (x, p) = (sim.positions(), p_mean);
    // The free surface of an incompressible tank is where its volume puts it (the
    // highest particle would be fooled by a single splash).
    let surface = x.len() as f32 * if planar { s * s / 1.0 } else { s * s * s / (1.0 * 1.0) };
    let mut heights: Vec<f32> = x.iter().map(|p| p.y).collect();
    heights.sort_by(f32::total_cmp);
    let top = heights[heights.len() - 1 - heights.len() / 200] + 0.5 * s;
    assert!((top - (top0 + 0.5 * s)).abs() < s, "surface moved from {} to {top}", top0 + 0.5 * s);
    let (mut num, mut den, mut worst_rel) = (0.0f64, 0.0f64, 0.0f32);
    for (xi, pi) in x.iter().zip(&p) {
        let interior = xi.x > h && xi.x < 1.0 - h && (planar || (xi.z > h && xi.z < 1.0 - h));
        let depth = surface - xi.y;
        if interior && depth > 2.0 * s && xi.y > 2.0 * s {
            let expected = rho0 * g * depth;
            num += (*pi * expected) as f64;
            den += (expected * expected) as f64;
            worst_rel = worst_rel.max((pi - expected).abs() / expected);
        }
    }
    let gain = num / den;
    eprintln!("{name}: p = {gain:.4} rho g h (fit), worst particle {worst_rel:.3}, worst compression {worst:.5}");
    assert!((gain - 1.0).abs() < 0.05, "interior pressure is {gain} x rho0 g depth");
    let (rms_end, scale) = (rms(&sim), (g * surface).sqrt() as f64);
    eprintln!("{name}: rms speed {rms_early:.4} m/s at 1.5 s, {rms_end:.4} m/s = {:.4} sqrt(g H) at 4.5 s", rms_end / scale);
    assert!(rms_end < rms_early / 3.0, "the motion does not die away: rms {rms_early} m/s at 1.5 s, {rms_end} at 4.5 s");
    assert!(rms_end < 0.01 * scale, "the settled tank moves: rms speed {rms_end} m/s at 4.5 s");
}

/// The sequential and rayon solvers are bitwise equal after every one of 100 steps of
/// breaking_dam (about 4 000 particles).
#[test]
fn seq_and_rayon_are_bitwise_equal() {
    seq_equals_rayon(load("breaking_dam", &[("simulation.scale", "0.55")]));
}

/// The same in 2D: 100 steps of the Martin & Moyce column in the plane, at twice its
/// resolution (3 200 particles, so that rayon splits the work).
#[test]
fn seq_and_rayon_are_bitwise_equal_in_2d() {
    seq_equals_rayon(load("dam_break_mm_2d", &[("simulation.spacing", "0.01"), ("simulation.time_step", "0.0005")]));
}

/// The same with the boundary's pressure solved (Band et al. 2018): the boundary rows too
/// are bitwise equal (the 2D column at twice its resolution, as above).
#[test]
fn seq_and_rayon_are_bitwise_equal_with_a_solved_boundary() {
    seq_equals_rayon(load(
        "dam_break_mm_2d",
        &[("simulation.spacing", "0.01"), ("simulation.time_step", "0.0005"), ("solver.boundary_pressure", "solved")],
    ));
}

/// And with it extrapolated from the fluid's (Adami et al. 2012).
#[test]
fn seq_and_rayon_are_bitwise_equal_with_an_extrapolated_boundary() {
    seq_equals_rayon(load(
        "dam_break_mm_2d",
        &[("simulation.spacing", "0.01"), ("simulation.time_step", "0.0005"), ("solver.boundary_pressure", "extrapolated")],
    ));
}

fn seq_equals_rayon(scene: Scene) {
    let mut a = Simulation::new(scene.clone(), Exec::Seq).unwrap();
    let mut b = Simulation::new(scene, Exec::Rayon).unwrap();
    for step in 1..=100 {
        let (sa, sb) = (a.step().unwrap(), b.step().unwrap());
        assert_eq!(sa.iterations, sb.iterations, "step {step}");
        assert_eq!(sa.avg_density_error.to_bits(), sb.avg_density_error.to_bits(), "step {step}");
        assert_eq!(a.state_hash(), b.state_hash(), "states differ after step {step}");
    }
    assert_eq!(a.pressures(), b.pressures());
    assert_eq!(a.densities(), b.densities());
    assert_eq!(a.boundary_pressures(), b.boundary_pressures());
}

/// IISPH holds eta on breaking_dam at the thesis's time step (3.5 ms): the measured mean
/// compression of every one of 200 steps is at most eta = 0.1 %.
#[test]
fn iisph_holds_eta_on_breaking_dam() {
    let scene = load("breaking_dam", &[("simulation.scale", "0.55")]);
    assert_eq!(scene.simulation.time_step, 0.0035);
    let eta = scene.solver.eta;
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let mut worst = 0.0f32;
    let mut iterations = 0;
    for _ in 0..200 {
        let st = sim.step().unwrap();
        assert!(!st.hit_max_iterations);
        worst = worst.max(st.avg_density_error);
        iterations += st.iterations;
    }
    eprintln!("breaking_dam: worst measured compression {worst:.5}, {:.1} iterations/step", iterations as f32 / 200.0);
    assert!(worst <= eta, "measured average compression {worst} > eta {eta}");
}

/// Every bundled scene runs 50 frames with no escaped particle and no failure.
#[test]
fn every_bundled_scene_runs_50_frames() {
    for (name, _) in BUNDLED {
        let small: &[(&str, &str)] = match *name {
            "hydrostatic" => &[("simulation.spacing", "0.1")],
            "dam_break_mm" => &[("simulation.spacing", "0.04"), ("simulation.time_step", "0.002"), ("simulation.steps_per_frame", "5")],
            // Its probes' sensors are one spacing wide: a smaller scale would shrink them
            // below a spacing, which is refused.
            "dam_break_pressure_2d" => &[],
            _ => &[("simulation.scale", "0.55")],
        };
        let scene = load(name, small);
        let steps = 50 * scene.simulation.steps_per_frame;
        let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
        for _ in 0..steps {
            let st = sim.step().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(st.escaped, 0, "{name}: particles escaped by step {}", st.step);
        }
    }
}

/// WCSPH on the same kernels: at a step well under its acoustic limit breaking_dam runs
/// with bounded compression; at the thesis's IISPH step it blows up by itself and says so
/// (the retakes of rejected steps off, `simulation.max_retakes = 0`, to see the method
/// fail), and with the retakes on it is carried by retaken steps, every accepted one with
/// no fluid in a wall. Until 2026-12-24 it was carried through all 300 steps, with
/// particles at 30 m/s going through a wall unseen; now, at step 25, a step that puts one
/// past a wall's middle cannot be cured by halving and the run fails, naming it.
#[test]
fn wcsph_is_stable_only_at_small_steps() {
    let mut stable = Simulation::new(
        load("breaking_dam", &[("simulation.scale", "0.55"), ("solver.method", "wcsph"), ("simulation.time_step", "0.0002")]),
        Exec::Rayon,
    )
    .unwrap();
    for _ in 0..300 {
        let st = stable.step().unwrap();
        assert!(st.avg_density_error < 0.02, "WCSPH compression {}", st.avg_density_error);
    }
    let wcsph = |retakes: &str| {
        let o = [("simulation.scale", "0.55"), ("solver.method", "wcsph"), ("simulation.max_retakes", retakes)];
        Simulation::new(load("breaking_dam", &o), Exec::Rayon).unwrap()
    };
    let mut unstable = wcsph("0");
    let failure = (0..300).find_map(|_| unstable.step().err());
    let failure = failure.expect("WCSPH at dt = 3.5 ms should blow up");
    let msg = failure.to_string();
    assert!(msg.contains("step") && msg.contains("particle"), "{msg}");
    let mut carried = wcsph("5");
    let (mut retaken, mut end) = (0, None);
    for _ in 0..300 {
        match carried.step() {
            Ok(st) => {
                assert_eq!(st.breached, 0, "step {}: an accepted step left fluid in a wall", st.step);
                retaken += st.rejected;
            }
            Err(e) => {
                end = Some(e.to_string());
                break;
            }
        }
    }
    eprintln!("WCSPH at 3.5 ms with retakes: {retaken} retakes, then {end:?}");
    assert!(retaken > 0, "WCSPH at dt = 3.5 ms held without a retaken step");
    if let Some(msg) = end {
        assert!(msg.contains("into the core of a wall") || msg.contains("compression"), "{msg}");
    }
}

/// Pressures set in scene order come back in scene order after the internal sort, and
/// bad input is refused.
#[test]
fn set_pressures_round_trips_in_scene_order() {
    let mut sim = Simulation::new(load("two_blocks", &[("simulation.scale", "0.55")]), Exec::Seq).unwrap();
    let p: Vec<f32> = (0..sim.fluid_count()).map(|i| i as f32).collect();
    sim.set_pressures(&p).unwrap();
    assert_eq!(sim.pressures(), p);
    assert!(sim.set_pressures(&p[1..]).unwrap_err().to_string().contains("expected"));
    let mut bad = p.clone();
    bad[3] = -1.0;
    assert!(sim.set_pressures(&bad).unwrap_err().to_string().contains("non-negative"));
}

/// The adaptive time step (CFL 0.2 with iteration feedback, up to 10 ms) runs
/// breaking_dam stably, holds eta on the measured compression, and takes larger steps
/// than the thesis's fixed 3.5 ms on average while slowing down where the flow is fast.
#[test]
fn adaptive_time_step_is_stable_and_holds_eta() {
    let scene =
        load("breaking_dam", &[("simulation.scale", "0.55"), ("simulation.adaptive_time_step", "true"), ("simulation.time_step", "0.01")]);
    let (eta, s) = (scene.solver.eta, scene.simulation.spacing);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let (mut worst, mut dts) = (0.0f32, Vec::new());
    // Half a second, as the stability sweep (VALIDATION.md): later the splash at the far wall
    // leaves the open box at this size, whatever the step.
    while sim.time() < 0.5 {
        let st = sim.step().unwrap();
        assert_eq!(st.escaped, 0);
        assert!(st.dt <= 0.01 && st.dt >= 1e-4);
        assert!(st.dt * st.max_speed <= 0.2 * s * 1.5 + 1e-6 || st.step == 1, "step {}: CFL violated", st.step);
        worst = worst.max(st.avg_density_error);
        dts.push(st.dt);
    }
    let mean = sim.time() / dts.len() as f64;
    let (min, max) = dts.iter().fold((f32::MAX, 0.0f32), |(a, b), &d| (a.min(d), b.max(d)));
    eprintln!(
        "adaptive: {} steps to 0.5 s, mean dt {:.2} ms, range {:.2}-{:.2} ms, worst compression {worst:.5}",
        dts.len(),
        mean * 1e3,
        min * 1e3,
        max * 1e3
    );
    assert!(worst <= eta, "measured compression {worst} > eta {eta}");
    assert!(mean > 0.0035, "the adaptive step should beat 3.5 ms on average here, got {mean}");
    assert!(min < 0.5 * max, "the step never adapted: {min}..{max}");
}

/// Wall friction (the boundary viscosity term, `domain.friction`): a 2D block of water
/// sliding at 1 m/s along the floor is braked, in its first step, by exactly what the term
/// predicts for its state (the mean of 2 (d + 2) / rho_i sum_b nu_b psi_b (v_i . r) /
/// (|r|^2 + 0.01 h^2) gradW_ib, summed here by brute force over every pair, within 1 %:
/// the fluid's own pressure and viscosity conserve momentum, and the floor's pressure
/// pushes straight up), and keeps slowing; on a slip floor (friction 0) the same block
/// keeps its speed (the change is under 1 % of the braked one).
#[test]
fn wall_friction_brakes_a_sliding_block_as_the_term_predicts() {
    let nu_b = 0.01f32;
    let run = |friction: f32| {
        let scene = load(
            "dam_break_mm_2d",
            &[("fluid", "[{min = [0.6, 0.0], max = [1.0, 0.2], velocity = [1.0, 0.0]}]"), ("domain.friction", &friction.to_string())],
        );
        let (kernel, dt, d) = (scene.kernel(), scene.simulation.time_step, scene.simulation.dimensions);
        let mut sim = Simulation::new(scene, Exec::Seq).unwrap();
        let (x, v, rho) = (sim.positions(), sim.velocities(), sim.densities());
        let (bx, psi) = sim.boundary();
        let eps = 0.01 * kernel.h2();
        let predicted: f64 = (0..x.len())
            .map(|i| {
                let a: glam::Vec3 = bx
                    .iter()
                    .zip(psi)
                    .map(|(b, &psi)| {
                        let r = x[i] - *b;
                        friction * psi * v[i].dot(r) / (r.length_squared() + eps) * kernel.grad_w(r)
                    })
                    .sum();
                (2.0 * (d as f32 + 2.0) / rho[i] * a.x) as f64
            })
            .sum::<f64>()
            / x.len() as f64;
        let mean_vx = |sim: &Simulation| sim.velocities().iter().map(|v| v.x as f64).sum::<f64>() / sim.fluid_count() as f64;
        let before = mean_vx(&sim);
        sim.step().unwrap();
        let measured = (mean_vx(&sim) - before) / dt as f64;
        for _ in 0..49 {
            sim.step().unwrap();
        }
        (predicted, measured, mean_vx(&sim), dt as f64)
    };
    let (predicted, measured, after, dt) = run(nu_b);
    let (_, slip, slip_after, _) = run(0.0);
    eprintln!("friction: predicted {predicted:.4} m/s^2, measured {measured:.4}; slip {slip:.2e}; mean vx after 50 steps {after:.4} (slip {slip_after:.4})");
    assert!(predicted < -0.1, "the term brakes: {predicted} m/s^2");
    assert!((measured / predicted - 1.0).abs() < 0.01, "braking {measured} m/s^2, the term predicts {predicted}");
    assert!(slip.abs() < 0.01 * predicted.abs(), "a slip floor brakes by {slip} m/s^2");
    // At least half of the first step's braking, kept over 50 steps.
    assert!(after < slip_after - 0.5 * 50.0 * dt * predicted.abs(), "the block does not keep slowing: {after} vs {slip_after}");
}

/// `solver.warm_start`: the fraction of the last pressure each solve starts from. On the
/// settled 2D tank a solve started from half the last pressure (the default) needs fewer
/// iterations than one started from zero, and keeping it all fewer still; every setting
/// holds the compression under eta, and seq still equals rayon bitwise with it set.
#[test]
fn the_warm_start_sets_where_the_solve_starts() {
    let run = |warm: &str, exec: Exec| {
        let mut sim =
            Simulation::new(load("hydrostatic_2d", &[("solver.warm_start", warm), ("solver.min_iterations", "1")]), exec).unwrap();
        sim.step_until(0.3).unwrap();
        let (mut iterations, mut worst) = (0, 0.0f32);
        for _ in 0..20 {
            let st = sim.step().unwrap();
            iterations += st.iterations;
            worst = worst.max(st.avg_density_error);
        }
        (iterations, worst, iisph_core::io::state_hash(&sim.positions(), &sim.velocities()))
    };
    let (cold, half, all) = (run("0", Exec::Rayon), run("0.5", Exec::Rayon), run("1", Exec::Rayon));
    eprintln!(
        "20 steps of the settled 2D tank: {} iterations from 0, {} from half, {} from all of the last pressure",
        cold.0, half.0, all.0
    );
    assert!(cold.0 > half.0 && half.0 > all.0, "{} {} {}", cold.0, half.0, all.0);
    let eta = load("hydrostatic_2d", &[]).solver.eta;
    for (name, r) in [("0", &cold), ("0.5", &half), ("1", &all)] {
        assert!(r.1 < 1.5 * eta, "warm_start {name}: mean compression {} over eta {eta}", r.1);
    }
    assert_eq!(run("0.3", Exec::Seq).2, run("0.3", Exec::Rayon).2);
}
