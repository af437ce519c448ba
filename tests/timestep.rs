//! Time steps that hold (iisph_core::timestep): every bundled scene, on fixed and adaptive
//! steps, on every backend, run to end times off the step grid, must exit cleanly with a
//! state that passes checks made here from the particles themselves.

use glam::Vec3;
use iisph_core::scene::BUNDLED;
use iisph_core::timestep::plan_step;
use iisph_core::Scene;
use iisph_solver::{Backend, Solver, SolverError};

fn load(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::load(name, &o).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The scene on `backend`, or None where the GPU is asked for and there is none (unless
/// IISPH_REQUIRE_GPU is set, as in CI).
fn solver(backend: Backend, scene: &Scene, what: &str) -> Option<Solver> {
    match Solver::new(backend, scene.clone()) {
        Ok((sim, _)) => Some(sim),
        Err(SolverError::NoGpu(e)) if std::env::var_os("IISPH_REQUIRE_GPU").is_none() => {
            eprintln!("{what}: no GPU adapter here ({e})");
            None
        }
        Err(e) => panic!("{what}: {e}"),
    }
}

/// A small deterministic generator (xorshift64*), so that the "fuzzed" end times are the
/// same on every run and a failure can be reproduced.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The planner, fuzzed: for random wanted steps, start times and end times, the steps it
/// plans end exactly at the end time, none is longer than the wanted step, and none is
/// shorter than half of it unless the whole interval is.
#[test]
fn planned_steps_end_exactly_and_are_never_slivers() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    for case in 0..20_000 {
        let dt = (1e-5 + 1e-2 * rng.next()) as f32;
        let t0 = 10.0 * rng.next();
        let span = dt as f64 * (0.01 + 40.0 * rng.next());
        let t_end = t0 + span;
        let (mut t, mut steps) = (t0, 0u32);
        loop {
            let (step, ends) = plan_step(dt, t, t_end, 0.0);
            assert!(step <= dt, "case {case}: a step of {step} > wanted {dt}");
            if span >= dt as f64 * 0.999_999 {
                assert!(step >= 0.5 * dt * (1.0 - 1e-5), "case {case}: dt {dt}, t {t0}..{t_end}: a step of {step}");
            }
            t = ends.unwrap_or(t + step as f64);
            steps += 1;
            if ends.is_some() {
                break;
            }
            assert!(steps < 100, "case {case}: no end");
        }
        assert_eq!(t, t_end, "case {case}");
    }
}

/// The scenes as the torture runs them: small (a few thousand particles, so that all of
/// them on three backends fit the test budget) but with every impact of the full scene.
fn small(name: &str) -> Vec<(&'static str, &'static str)> {
    match name {
        "hydrostatic" => vec![("simulation.spacing", "0.1")],
        "dam_break_mm" => vec![("simulation.spacing", "0.04"), ("simulation.time_step", "0.002"), ("simulation.steps_per_frame", "5")],
        // Its probes' sensors are one spacing wide: a smaller scale would shrink them
        // below a spacing, which is refused.
        "dam_break_pressure_2d" => vec![],
        _ if name.ends_with("_2d") => vec![],
        _ => vec![("simulation.scale", "0.4")],
    }
}

/// What a run must satisfy at its end and at every step, checked from the particles and
/// the statistics: exit without error at exactly the end time; the measured mean
/// compression at most 2 eta at every step (IISPH); no particle faster than 5 sqrt(2 g H)
/// plus the initial speeds (half the scene's default speed limit: a step checked only by
/// the guard could reach that limit); no particle inside a wall (between the face the
/// fluid touches, less half a spacing, and the outer layer of the wall, below its top).
fn torture(name: &str, adaptive: bool, backend: Backend, until: f64) {
    let mut overrides = small(name);
    let a = if adaptive { "true" } else { "false" };
    overrides.push(("simulation.adaptive_time_step", a));
    let scene = load(name, &overrides);
    let what = format!("{name} adaptive={adaptive} {backend:?} until {until}");
    let eta = scene.solver.eta;
    let iisph = scene.solver.method == iisph_core::Method::Iisph;
    let g = Vec3::from(scene.simulation.gravity).length();
    let (lo, hi) = scene.domain_box();
    let v0 = scene.fluids.iter().map(|f| Vec3::from(f.velocity).length()).fold(0.0, f32::max);
    let bound = 5.0 * (2.0 * g * (hi.y - lo.y)).sqrt() + v0;
    let Some(mut sim) = solver(backend, &scene, &what) else { return };
    let (mut worst, mut fastest, mut rejected) = (0.0f32, 0.0f32, 0);
    while sim.time() < until {
        let st = sim.step_until(until).unwrap_or_else(|e| panic!("{what}: {e}"));
        worst = worst.max(st.avg_density_error);
        fastest = fastest.max(st.max_speed);
        rejected += st.rejected;
        if iisph {
            assert!(st.avg_density_error <= 2.0 * eta, "{what}: step {}: measured compression {}", st.step, st.avg_density_error);
        }
        assert!(st.max_speed <= bound, "{what}: step {}: {} m/s > {bound} m/s", st.step, st.max_speed);
    }
    assert_eq!(sim.time(), until, "{what}");
    let x = sim.fields().unwrap().x;
    let s = scene.simulation.spacing;
    let layers = scene.domain.wall_layers as f32;
    let (face_lo, face_hi) = (lo, hi);
    let planar = scene.is_planar();
    let inside_wall = |p: &Vec3| {
        let below_top = p.y <= hi.y;
        let slab = |v: f32, face: f32, outward: f32| {
            let d = (v - face) * outward;
            d > 0.0 && d <= layers * s
        };
        let mut walls = vec![slab(p.y, face_lo.y, -1.0), slab(p.x, face_lo.x, -1.0), slab(p.x, face_hi.x, 1.0)];
        if !planar {
            walls.extend([slab(p.z, face_lo.z, -1.0), slab(p.z, face_hi.z, 1.0)]);
        }
        let within = |v: f32, a: f32, b: f32| v >= a - layers * s && v <= b + layers * s;
        below_top && walls.iter().any(|&w| w) && within(p.x, lo.x, hi.x) && (planar || within(p.z, lo.z, hi.z))
    };
    let in_walls = x.iter().filter(|p| inside_wall(p)).count();
    eprintln!(
        "{what}: {} steps, worst compression {:.4} %, fastest {fastest:.2} m/s (bound {bound:.1}), {rejected} retaken, {in_walls} in walls",
        sim.steps(),
        100.0 * worst
    );
    assert_eq!(in_walls, 0, "{what}: {in_walls} particles inside a wall");
}

/// Every bundled scene on fixed and adaptive steps, on seq and rayon, to an end time off
/// the step grid that passes each scene's first impact (drawn from 0.45-0.75 s).
#[test]
fn every_scene_holds_on_cpu_backends() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for (name, _) in BUNDLED {
        for adaptive in [false, true] {
            let until = 0.45 + 0.3 * rng.next();
            for backend in [Backend::Seq, Backend::Rayon] {
                torture(name, adaptive, backend, until);
            }
        }
    }
}

/// The same on the GPU (lavapipe in CI), on the 2D scenes and two 3D ones, to shorter odd
/// end times (lavapipe is slow).
#[test]
fn scenes_hold_on_the_gpu() {
    let mut rng = Rng(0xdead_beef_cafe_f00d);
    for name in ["hydrostatic_2d", "dam_break_mm_2d", "breaking_dam", "simple"] {
        for adaptive in [false, true] {
            let until = if name == "simple" { 0.33 + 0.1 * rng.next() } else { 0.05 + 0.2 * rng.next() };
            torture(name, adaptive, Backend::Gpu, until);
        }
    }
}

/// A step that moves its fastest particle more than a spacing is rejected and retaken with
/// half the step, on every backend, and the run goes on from the restored state: a block
/// thrown at 6 m/s with a 20 ms step moves 0.12 m (1.3 spacings) in its first step, which
/// is retaken as two of 10 ms. seq and rayon stay bitwise equal through the retake; the GPU
/// (restored through the host, in a new particle order) stays within the GPU-CPU
/// tolerance of the other tests (1e-3 spacings rms here). The retaken step removes the
/// fraction dt / wanted of the existing compression, not all of it: four times the pressure
/// in half the time failed the solved boundary's 3D tank at rest after four retakes.
#[test]
fn a_rejected_step_is_retaken_on_every_backend() {
    let o = [("simulation.scale", "0.4"), ("simulation.time_step", "0.02"), ("fluid.0.velocity", "[6.0, 0.0, 0.0]")];
    let scene = load("breaking_dam", &o);
    let mut states = Vec::new();
    for backend in [Backend::Seq, Backend::Rayon, Backend::Gpu] {
        let Some(mut sim) = solver(backend, &scene, &format!("{backend:?}")) else { continue };
        let first = sim.step().unwrap();
        assert!(first.rejected >= 1, "{backend:?}: the 1.3-spacing step was not retaken: {first:?}");
        assert!(first.dt <= 0.01, "{backend:?}: the retaken step is {} s", first.dt);
        assert_eq!(first.relax, first.dt / 0.02, "{backend:?}: the retaken step's relaxation");
        let mut t = first.dt as f64;
        for _ in 0..4 {
            t += sim.step().unwrap().dt as f64;
        }
        assert!((sim.time() - t).abs() < 1e-9, "{backend:?}: the clock {} is not the sum of the steps {t}", sim.time());
        states.push((backend, sim.fields().unwrap().x, sim.state_hash().unwrap()));
    }
    assert_eq!(states[0].2, states[1].2, "seq and rayon differ after a retaken step");
    if let Some((_, gpu, _)) = states.get(2) {
        let s = scene.simulation.spacing as f64;
        let rms = (states[0].1.iter().zip(gpu).map(|(a, b)| (*a - *b).length_squared() as f64).sum::<f64>() / gpu.len() as f64).sqrt();
        eprintln!("GPU vs CPU after a retaken step: rms {:.2e} spacings", rms / s);
        assert!(rms < 1e-3 * s, "GPU and CPU differ by {:.2e} spacings rms after a retaken step", rms / s);
    }
}

/// A sliver of a step asked for from outside (`step_until` 1e-8 s ahead, as a script that
/// samples at its own times may; the run's own frames never make one) holds, and so do the
/// full steps after it, on every backend: `dam_break_mm_2d` at 0.2 s, the front running
/// along the floor. Without `iisph_core::timestep::warm_start`'s scaling, the sliver's
/// pressure (thousands of times a full step's) started the next solve and threw that
/// step's particles at 37 m/s, retakes and all.
#[test]
fn a_sliver_step_asked_for_from_outside_holds() {
    let scene = load("dam_break_mm_2d", &[]);
    let eta = scene.solver.eta;
    for backend in [Backend::Seq, Backend::Rayon, Backend::Gpu] {
        let what = format!("{backend:?}");
        let Some(mut sim) = solver(backend, &scene, &what) else { continue };
        while sim.time() < 0.2 - 1e-12 {
            sim.step_until(0.2).unwrap_or_else(|e| panic!("{what}: {e}"));
        }
        let sliver = sim.step_until(0.2 + 1e-8).unwrap_or_else(|e| panic!("{what}: the sliver: {e}"));
        assert!(sliver.dt < 2e-8, "{what}: the sliver was {} s", sliver.dt);
        // A checkpoint right after the sliver holds its length (format version 4): the
        // resumed CPU run scales its warm start as the uninterrupted one, to the bit.
        let ck = sim.checkpoint().unwrap();
        let mut fastest = 0.0f32;
        for _ in 0..10 {
            let st = sim.step().unwrap_or_else(|e| panic!("{what}: after the sliver: {e}"));
            assert!(st.avg_density_error <= 2.0 * eta, "{what}: step {}: compression {}", st.step, st.avg_density_error);
            fastest = fastest.max(st.max_speed);
        }
        eprintln!("{what}: fastest {fastest:.2} m/s over the 10 steps after the sliver");
        assert!(fastest < 6.0, "{what}: {fastest} m/s after the sliver");
        if backend != Backend::Gpu {
            let (mut resumed, _) = Solver::from_checkpoint(backend, ck).unwrap();
            for _ in 0..10 {
                resumed.step().unwrap();
            }
            assert_eq!(resumed.state_hash().unwrap(), sim.state_hash().unwrap(), "{what}: resumed after the sliver");
        }
    }
}

/// A 3D tank at rest on adaptive steps, stepped frame by frame as `iisph run` steps it,
/// with frames as long as its largest step (3 ms): it settles as on its fixed step. Its rms
/// speed over 2-3 s stays under 0.07 m/s (0.053 measured; 0.045 over 2-4 s, the fixed
/// step's 0.045), and no
/// step needs 30 iterations. A frame the controller splits in two halves removes all the
/// compression in each (`FULL_STEP` in iisph_core::timestep). Before, each half removed
/// half of it, and the step after them needed 41 iterations: a limit cycle at 0.134 m/s.
/// (A frame end within 15 % of the wanted step is now reached in one step,
/// `timestep::stretched`: see the next test.)
#[test]
fn a_tank_at_rest_settles_on_adaptive_steps_as_long_as_its_frames() {
    let scene = load("hydrostatic", &[("simulation.adaptive_time_step", "true")]);
    let s = settle_by_frames(&scene, 10);
    println!("adaptive tank: rms speed {:.4} m/s over 2-3 s, at most {} iterations a step", s.rms, s.most_iterations);
    assert!(s.rms < 0.07, "the tank stays restless on adaptive steps: {:.4} m/s rms", s.rms);
    assert!(s.most_iterations < 30, "a step needed {} iterations", s.most_iterations);
}

/// What [`settle_by_frames`] measured over 2-3 s.
struct Settled {
    /// The mean of the rms speed sampled at frame ends, m/s.
    rms: f64,
    most_iterations: u32,
    /// Steps under 3/4 of `simulation.time_step` over the whole run.
    short_steps: u32,
}

/// `scene` on rayon stepped frame by frame to 3 s, as `iisph run` steps it, its rms speed
/// sampled at every `every`-th frame end after 2 s.
fn settle_by_frames(scene: &Scene, every: u32) -> Settled {
    let mut sim = solver(Backend::Rayon, scene, &scene.name).expect("a CPU backend");
    let (mut frame, mut rms, mut samples) = (1, 0.0, 0);
    let (mut most_iterations, mut short_steps) = (0, 0);
    while sim.time() < 3.0 - 1e-9 {
        let st = sim.step_until(scene.frame_end_time(frame)).unwrap_or_else(|e| panic!("{e}"));
        short_steps += (st.dt < 0.75 * scene.simulation.time_step) as u32;
        if sim.time() >= scene.frame_end_time(frame) - 1e-9 {
            frame += 1;
        }
        if sim.time() > 2.0 {
            most_iterations = most_iterations.max(st.iterations);
            if frame % every == 0 {
                let v = sim.fields().unwrap().v;
                rms += (v.iter().map(|v| v.length_squared() as f64).sum::<f64>() / v.len() as f64).sqrt();
                samples += 1;
            }
        }
    }
    Settled { rms: rms / samples as f64, most_iterations, short_steps }
}

/// The walls' cores (`Scene::breach_zone`, where a step is retaken) are counted alike on
/// every backend: the 2D tank's water with its first column set into its left wall (two
/// spacings thick), at rest (the counts come from the search that follows `set_state`),
/// row by row 0.4 spacings into the wall (pressed against it: not counted), 1.4 (its
/// core: counted) and as far but above the wall top (water splashing over it).
#[test]
fn water_in_a_walls_core_is_counted_on_every_backend() {
    let scene = load("hydrostatic_2d", &[]);
    let s = scene.simulation.spacing;
    let zone = scene.breach_zone();
    let mut counts = Vec::new();
    for backend in [Backend::Seq, Backend::Rayon, Backend::Gpu] {
        let Some(mut sim) = solver(backend, &scene, &format!("{backend:?}")) else { continue };
        let f = sim.fields().unwrap();
        let (mut x, v) = (f.x, f.v);
        for p in x.iter_mut().filter(|p| p.x < s) {
            let row = (p.y / s) as u32;
            p.x -= if row.is_multiple_of(3) { 0.9 * s } else { 1.9 * s };
            if row % 3 == 2 {
                p.y += scene.domain.max[1];
            }
        }
        let expected = x.iter().filter(|&&p| zone.holds(p)).count() as u32;
        assert_eq!(expected, 7, "the core holds every third row of the first column");
        sim.set_state(&x, &v).unwrap();
        counts.push((backend, sim.last_stats().breached));
        assert_eq!(sim.last_stats().breached, expected, "{backend:?}");
    }
    eprintln!("breached: {counts:?}");
}

/// The 2D tank at rest on adaptive steps with the extrapolated boundary on walls sampled
/// twice a spacing settles: rms speed under 0.1 m/s over 2-3 s (0.042 measured). When a
/// frame the iteration feedback's 0.9 left a little short of was split into two halves,
/// each removing all the compression, the full step after them started from four times
/// the pressure it needed, and the tank stayed restless at 0.45 m/s; its frame ends within
/// 15 % of the wanted step are now reached in one step (`timestep::stretched`).
#[test]
fn a_2d_tank_on_fine_extrapolated_walls_settles_on_adaptive_steps() {
    let o = [("simulation.adaptive_time_step", "true"), ("solver.boundary_pressure", "extrapolated"), ("domain.wall_sampling", "2")];
    let s = settle_by_frames(&load("hydrostatic_2d", &o), 1);
    eprintln!("2D tank, fine extrapolated walls, adaptive: rms {:.4} m/s over 2-3 s; {} steps under 3/4 of a frame", s.rms, s.short_steps);
    assert!(s.rms < 0.1, "the tank stays restless: {:.4} m/s rms", s.rms);
}
