//! Peer comparison: the same dam break stepped by salva3d's IISPH (rayon) and by our
//! sequential and rayon solvers, in one run. `cargo bench --manifest-path benches/peers/Cargo.toml`.
//!
//! What is the same for both: the fluid particles (positions and velocities of our
//! `breaking_dam` at scale 0.93, about 19 000 particles, after 60 steps of our solver, so
//! the collapse is under way), the boundary particles (ours; salva computes their volumes
//! itself, with the same Akinci 1/sum(W) rule), the spacing (salva's particle radius is
//! half of it), the support radius (2 spacings; salva's cubic spline with that radius is
//! ours), the particle mass (rho0 s^3: salva's default volume of 0.8 (2r)^3 is replaced),
//! the time step (3.5 ms), gravity, the relaxation omega = 0.5, the halved warm start, at
//! least two iterations, and no viscosity (salva's XSPH and our Laplacian are different
//! models, so both run without). Each run starts from that state with zero pressures and
//! takes [`STEPS`] steps.
//!
//! Accuracy: salva's `max_density_error` is meant to bound the mean relative density
//! error, the quantity our eta bounds, so it is set to eta. Both stop on their own
//! estimate, so the bench measures what they reach: the final positions of each are put
//! into one of our simulations and its mean compression max(rho/rho0 - 1, 0) is read
//! (the same kernel and boundary sum for both). Salva's loop is also run with a fixed
//! number of iterations (min = max), and the fewest that measure no worse than ours are
//! the equal-accuracy comparison.
//!
//! Iterations: salva does not report them (its timers are stubs in 0.11). On one rayon
//! thread salva is deterministic, so the bench checks whether its natural run equals the
//! run with exactly `max_iterations` iterations, that is whether its own stop ever fired.
//!
//! Criterion times each configuration; the table printed at the end is made of
//! criterion's medians, so one `cargo bench --manifest-path benches/peers/Cargo.toml` shows it. The ratios are also
//! measured from [`PAIRS`] interleaved pairs of runs (the VM's speed drifts between
//! criterion's sample groups).

use std::time::Duration;

use criterion::{BatchSize, Criterion, SamplingMode};
use glam::Vec3;
use iisph_core::{Exec, Scene, Simulation};
use nalgebra::Vector3;
use salva3d::object::interaction_groups::InteractionGroups;
use salva3d::object::{Boundary, Fluid};
use salva3d::solver::IISPHSolver;
use salva3d::LiquidWorld;

const SCALE: &str = "0.93";
const STEPS: usize = 5;
const SETTLE_STEPS: usize = 60;
/// Interleaved timing pairs for the ratios.
const PAIRS: usize = 9;

/// The shared starting state.
struct Start {
    scene: Scene,
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    boundary: Vec<Vec3>,
}

impl Start {
    fn new() -> Self {
        let overrides = [("simulation.scale", SCALE), ("simulation.artificial_viscosity", "0")];
        let overrides: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let scene = Scene::load("breaking_dam", &overrides).expect("bundled scene");
        let mut sim = Simulation::new(scene.clone(), Exec::Rayon).expect("scene sets up");
        for _ in 0..SETTLE_STEPS {
            sim.step().expect("settling step");
        }
        let boundary = sim.boundary().0.to_vec();
        Start { x: sim.positions(), v: sim.velocities(), boundary, scene }
    }

    /// Our solver at the start state with zero pressures.
    fn ours(&self, exec: Exec) -> Simulation {
        let mut sim = Simulation::new(self.scene.clone(), exec).expect("scene sets up");
        sim.set_state(&self.x, &self.v).expect("same particle count");
        sim
    }

    /// A salva world at the start state. `iterations`: `None` stops on the tolerance,
    /// `Some(k)` runs exactly k iterations a step.
    fn salva(&self, tolerance: f32, iterations: Option<usize>) -> LiquidWorld {
        let s = self.scene.simulation.spacing;
        let support = self.scene.support_radius();
        let radius = s / 2.0;
        let mut solver = IISPHSolver::<salva3d::kernel::CubicSplineKernel, salva3d::kernel::CubicSplineKernel>::new();
        solver.max_density_error = tolerance;
        match iterations {
            None => {
                // Salva breaks when `i >= min_pressure_iter` after iteration i (from 0):
                // min 1 is at least two iterations, as our `min_iterations = 2`.
                solver.min_pressure_iter = 1;
                solver.max_pressure_iter = self.scene.solver.max_iterations as usize;
            }
            Some(k) => {
                solver.min_pressure_iter = k;
                solver.max_pressure_iter = k;
            }
        }
        let mut world = LiquidWorld::new(solver, radius, support / (2.0 * radius), 1.0);
        let to_na = |p: &Vec3| Vector3::new(p.x, p.y, p.z);
        let mut fluid =
            Fluid::new(self.x.iter().map(to_na).collect(), radius, self.scene.simulation.rest_density, InteractionGroups::default());
        fluid.velocities = self.v.iter().map(to_na).collect();
        fluid.volumes.iter_mut().for_each(|vol| *vol = s * s * s);
        world.add_fluid(fluid);
        world.add_boundary(Boundary::new(self.boundary.iter().map(to_na).collect(), InteractionGroups::default()));
        world
    }

    fn gravity(&self) -> Vector3<f32> {
        let g = self.scene.simulation.gravity;
        Vector3::new(g[0], g[1], g[2])
    }

    /// Our measured mean compression of a state (scene order).
    fn measured_error(&self, x: &[Vec3], v: &[Vec3]) -> f32 {
        let mut probe = Simulation::new(self.scene.clone(), Exec::Rayon).expect("scene sets up");
        probe.set_state(x, v).expect("same particle count");
        probe.last_stats().avg_density_error
    }
}

/// Steps a copy of our solver from the start; returns (mean iterations, measured error).
fn probe_ours(start: &Start, exec: Exec) -> (f64, f32) {
    let mut sim = start.ours(exec);
    let iterations: u32 = (0..STEPS).map(|_| sim.step().expect("step").iterations).sum();
    (iterations as f64 / STEPS as f64, sim.last_stats().avg_density_error)
}

/// Steps salva from the start; returns its final state.
fn step_salva(start: &Start, tolerance: f32, iterations: Option<usize>) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut world = start.salva(tolerance, iterations);
    let (g, dt) = (start.gravity(), start.scene.simulation.time_step);
    (0..STEPS).for_each(|_| world.step(dt, &g));
    let fluid = world.fluids().values().next().expect("one fluid");
    let back = |a: &[Vector3<f32>]| a.iter().map(|p| Vec3::new(p.x, p.y, p.z)).collect::<Vec<_>>();
    (back(&fluid.positions), back(&fluid.velocities))
}

/// Criterion's median of one benchmark, ms per step.
fn criterion_median_ms(group: &str, bench: &str) -> f64 {
    let dir = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "target".into());
    let path = format!("{dir}/criterion/{group}/{bench}/new/estimates.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let json: serde_json::Value = serde_json::from_str(&text).expect("criterion's estimates.json");
    json["median"]["point_estimate"].as_f64().expect("median") / 1e6 / STEPS as f64
}

fn main() {
    let start = Start::new();
    let eta = start.scene.solver.eta;
    let max_iterations = start.scene.solver.max_iterations as usize;
    eprintln!(
        "breaking_dam at scale {SCALE}: {} fluid, {} boundary particles, dt {} s, eta {} %, {STEPS} steps from step {SETTLE_STEPS}, {} rayon threads",
        start.x.len(),
        start.boundary.len(),
        start.scene.simulation.time_step,
        100.0 * eta,
        rayon::current_num_threads()
    );

    // Accuracy first (untimed runs).
    let (seq_iterations, seq_error) = probe_ours(&start, Exec::Seq);
    let (rayon_iterations, ours_error) = probe_ours(&start, Exec::Rayon);
    let salva_error = |tolerance, iterations| {
        let (x, v) = step_salva(&start, tolerance, iterations);
        start.measured_error(&x, &v)
    };
    let natural_error = salva_error(eta, None);
    // Does salva's own stop ever fire? On one thread salva is deterministic, so its
    // natural run equals the run with exactly max_iterations iterations iff it never
    // stopped early.
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    let runs_to_cap = one_thread.install(|| step_salva(&start, eta, None) == step_salva(&start, eta, Some(max_iterations)));
    // Salva's equal-accuracy iteration count: the fewest fixed iterations a step whose
    // measured error is no worse than ours.
    let candidates = [2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 48, 64, 100];
    let equal = candidates.iter().map(|&k| (k, salva_error(eta, Some(k)))).find(|&(_, e)| e <= ours_error);

    // Timing.
    let group_name = format!("breaking_dam_{STEPS}_steps");
    let mut c = Criterion::default().configure_from_args().sample_size(10).measurement_time(Duration::from_secs(8));
    let mut group = c.benchmark_group(&group_name);
    group.sampling_mode(SamplingMode::Flat);
    for (name, exec) in [("iisph_seq", Exec::Seq), ("iisph_rayon", Exec::Rayon)] {
        group.bench_function(name, |b| {
            b.iter_batched(
                || start.ours(exec),
                |mut sim| {
                    for _ in 0..STEPS {
                        sim.step().expect("step");
                    }
                },
                BatchSize::PerIteration,
            )
        });
    }
    let (g, dt) = (start.gravity(), start.scene.simulation.time_step);
    let mut salva_configs = vec![("salva3d_rayon_tolerance_eta".to_string(), None)];
    if let Some((k, _)) = equal {
        salva_configs.push((format!("salva3d_rayon_{k}_iterations"), Some(k)));
    }
    for (name, iterations) in &salva_configs {
        group.bench_function(name.as_str(), |b| {
            b.iter_batched(
                || start.salva(eta, *iterations),
                |mut world| (0..STEPS).for_each(|_| world.step(dt, &g)),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();

    // The VM's speed drifts between criterion's groups of samples (seq, then rayon, ...),
    // so the ratios are also taken from interleaved pairs: median of PAIRS ratios.
    let time = |f: &mut dyn FnMut()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_secs_f64()
    };
    let ours = |exec| {
        let mut sim = start.ours(exec);
        move || {
            for _ in 0..STEPS {
                sim.step().expect("step");
            }
        }
    };
    let salva_run = |k| {
        let mut world = start.salva(eta, k);
        move || (0..STEPS).for_each(|_| world.step(dt, &g))
    };
    let pair_ratio = |a: &dyn Fn() -> Box<dyn FnMut()>, b: &dyn Fn() -> Box<dyn FnMut()>| {
        let mut ratios: Vec<f64> = (0..PAIRS).map(|_| time(&mut *a()) / time(&mut *b())).collect();
        ratios.sort_by(f64::total_cmp);
        ratios[PAIRS / 2]
    };
    let seq_over_rayon = pair_ratio(&|| Box::new(ours(Exec::Seq)), &|| Box::new(ours(Exec::Rayon)));
    let salva_over_rayon = equal.map(|(k, _)| pair_ratio(&|| Box::new(salva_run(Some(k))), &|| Box::new(ours(Exec::Rayon))));

    let ms = |bench: &str| criterion_median_ms(&group_name, bench);
    let (seq_ms, rayon_ms) = (ms("iisph_seq"), ms("iisph_rayon"));
    println!(
        "\nbreaking_dam, {} fluid particles, {STEPS} steps of {} s from the same state, eta {} % (criterion medians):",
        start.x.len(),
        start.scene.simulation.time_step,
        100.0 * eta
    );
    println!("{:<44} {:>9} {:>11} {:>17}", "solver", "ms/step", "iterations", "measured error %");
    let row =
        |name: &str, ms: f64, iterations: String, error: f32| println!("{name:<44} {ms:>9.1} {iterations:>11} {:>17.4}", 100.0 * error);
    row("iisph seq", seq_ms, format!("{seq_iterations:.2}"), seq_error);
    row("iisph rayon", rayon_ms, format!("{rayon_iterations:.2}"), ours_error);
    let natural_ms = ms(&salva_configs[0].0);
    let natural_iterations = if runs_to_cap { format!("{max_iterations} (cap)") } else { "below cap".into() };
    row("salva3d rayon, max_density_error = eta", natural_ms, natural_iterations, natural_error);
    if let Some((k, error)) = equal {
        row(&format!("salva3d rayon, exactly {k} iterations"), ms(&salva_configs[1].0), k.to_string(), error);
    }
    println!(
        "rayon vs seq (ours): {:.2}x (criterion medians), {seq_over_rayon:.2}x (median of {PAIRS} interleaved pairs)",
        seq_ms / rayon_ms
    );
    println!("ours (rayon) vs salva3d at the same max_density_error: {:.2}x faster", natural_ms / rayon_ms);
    match (equal, salva_over_rayon) {
        (Some(_), Some(r)) => println!(
            "ours (rayon) vs salva3d at equal measured error: {:.2}x faster (criterion medians), {r:.2}x (median of {PAIRS} interleaved pairs)",
            ms(&salva_configs[1].0) / rayon_ms
        ),
        _ => println!("salva3d measured worse than ours at every fixed iteration count up to 100"),
    }
    if runs_to_cap {
        println!("salva3d's own stop never fired: its loop ran to max_pressure_iter = {max_iterations} in every step (see BENCHMARKS.md)");
    }
    c.final_summary();
}
