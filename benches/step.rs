//! One `breaking_dam` time step at about 50 000 fluid particles, sequential and rayon.
//! The dam is run for 60 steps (0.21 s, the collapse under way) and every sample steps a
//! clone of that same state, so both backends time the same work (their states are
//! bitwise equal) and the scene does not drift during the measurement.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use iisph_core::{Exec, Scene, Simulation};

fn bench_step(c: &mut Criterion) {
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "1.26".into())]).expect("bundled scene");
    let mut group = c.benchmark_group("breaking_dam_step");
    group.sample_size(10);
    for (name, exec) in [("seq", Exec::Seq), ("rayon", Exec::Rayon)] {
        let mut sim = Simulation::new(scene.clone(), exec).expect("scene sets up");
        for _ in 0..60 {
            sim.step().expect("settling steps");
        }
        let probe = sim.clone().step().expect("step");
        eprintln!(
            "{name}: {} fluid particles, {} boundary, {} iterations in the timed step",
            sim.fluid_count(),
            sim.boundary_count(),
            probe.iterations
        );
        group.bench_function(name, |b| b.iter_batched(|| sim.clone(), |mut s| s.step().expect("step"), BatchSize::LargeInput));
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
