//! The facade's backend choice, with and without the `gpu` feature (`scripts/test-all`
//! runs this file both ways): the CPU backends agree bitwise whatever the build, and a
//! build without the GPU refuses `gpu` with one line and runs `auto` on rayon, saying so.

use iisph_core::Scene;
use iisph_solver::{Backend, Solver, SolverError};

fn small() -> Scene {
    let o = [("simulation.scale".to_string(), "0.3".to_string())];
    Scene::load("dam_break_mm_2d", &o).unwrap()
}

#[test]
fn seq_and_rayon_agree_bitwise_through_the_facade() {
    let mut hashes = Vec::new();
    for backend in [Backend::Seq, Backend::Rayon] {
        let (mut sim, note) = Solver::new(backend, small()).unwrap();
        assert_eq!(note, None, "{backend:?} needs no note");
        for _ in 0..5 {
            sim.step().unwrap();
        }
        assert_eq!(sim.steps(), 5);
        hashes.push((sim.backend_name(), sim.state_hash().unwrap()));
    }
    assert_eq!(hashes[0].1, hashes[1].1, "{hashes:?}");
    assert_eq!((hashes[0].0, hashes[1].0), ("seq", "rayon"));
}

#[cfg(not(feature = "gpu"))]
#[test]
fn without_the_gpu_feature_gpu_is_refused_and_auto_takes_rayon() {
    let refused = Solver::new(Backend::Gpu, small()).err().expect("`gpu` must be refused in a build without the GPU");
    let SolverError::NoGpu(why) = &refused else { panic!("{refused}") };
    assert!(why.contains("`gpu` feature is off") && !why.contains('\n'), "{why}");
    let (sim, note) = Solver::new(Backend::Auto, small()).unwrap();
    assert_eq!(sim.backend_name(), "rayon");
    let note = note.expect("auto says why it took rayon");
    assert!(note.ends_with("; using rayon"), "{note}");
}

#[cfg(feature = "gpu")]
#[test]
fn with_the_gpu_feature_a_cpu_only_scene_sends_auto_to_rayon() {
    let o = [("solver.boundary_pressure".to_string(), "solved".to_string())];
    let scene = Scene::load("hydrostatic_2d", &o).unwrap();
    let (sim, note) = Solver::new(Backend::Auto, scene.clone()).unwrap();
    assert_eq!(sim.backend_name(), "rayon");
    assert!(note.is_some_and(|n| n.ends_with("; using rayon")));
    match Solver::new(Backend::Gpu, scene) {
        Err(SolverError::NoGpu(_)) => eprintln!("no GPU adapter here"),
        Err(e) => assert!(e.to_string().contains("solved"), "{e}"),
        Ok(_) => panic!("a solved boundary must not run on the GPU"),
    }
}
