//! One `breaking_dam` time step at about 50 000 fluid particles, sequential and rayon.
//! The scene is settled for 20 steps first (the first steps of a dam at rest need only
//! the minimum pressure iterations and would flatter the numbers).

use criterion::{criterion_group, criterion_main, Criterion};
use iisph_core::{Exec, Scene, Simulation};

fn bench_step(c: &mut Criterion) {
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "1.26".into())]).expect("bundled scene");
    let mut group = c.benchmark_group("breaking_dam_step");
    group.sample_size(10);
    for (name, exec) in [("seq", Exec::Seq), ("rayon", Exec::Rayon)] {
        let mut sim = Simulation::new(scene.clone(), exec).expect("scene sets up");
        for _ in 0..20 {
            sim.step().expect("settling steps");
        }
        eprintln!("{name}: {} fluid particles, {} boundary", sim.fluid_count(), sim.boundary_count());
        group.bench_function(name, |b| b.iter(|| sim.step().expect("step")));
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
