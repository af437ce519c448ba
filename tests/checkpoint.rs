//! Checkpoints resume bitwise, refuse bad files, and failures are caught where they start.

use iisph_core::checkpoint::Checkpoint;
use iisph_core::{Error, Exec, Scene, Simulation, SimulationFailure};

fn scene() -> Scene {
    Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap()
}

/// 40 steps, a checkpoint through bytes, 60 more: the same state hash, pressures and
/// densities as 100 uninterrupted steps, for seq and rayon (and across the two).
#[test]
fn resumed_runs_equal_uninterrupted_runs() {
    let mut whole = Simulation::new(scene(), Exec::Seq).unwrap();
    for _ in 0..100 {
        whole.step().unwrap();
    }
    for (save, resume) in [(Exec::Seq, Exec::Seq), (Exec::Rayon, Exec::Rayon), (Exec::Rayon, Exec::Seq)] {
        let mut first = Simulation::new(scene(), save).unwrap();
        for _ in 0..40 {
            first.step().unwrap();
        }
        let bytes = first.checkpoint().to_bytes();
        let ck = Checkpoint::from_bytes("test", &bytes).unwrap();
        assert_eq!(ck, first.checkpoint());
        let mut second = Simulation::from_checkpoint(ck, resume).unwrap();
        assert_eq!(second.steps(), 40);
        for _ in 0..60 {
            second.step().unwrap();
        }
        assert_eq!(second.state_hash(), whole.state_hash(), "{save:?} -> {resume:?}");
        assert_eq!(second.pressures(), whole.pressures());
        assert_eq!(second.densities(), whole.densities());
    }
}

/// With the adaptive time step the resumed run is bitwise the uninterrupted one too: the
/// checkpoint holds the step the next step takes (its CFL bound and iteration feedback
/// come from the step before the checkpoint), for seq and rayon.
#[test]
fn adaptive_resume_equals_the_uninterrupted_run() {
    let scene = || {
        // Up to 8 ms: the iteration feedback and the CFL bound both act.
        let mut s = scene();
        s.simulation.adaptive_time_step = true;
        s.simulation.time_step = 0.008;
        s
    };
    let mut whole = Simulation::new(scene(), Exec::Seq).unwrap();
    let mut dts = Vec::new();
    for _ in 0..60 {
        dts.push(whole.step().unwrap().dt);
    }
    assert!(dts.iter().any(|&dt| dt != dts[0]), "the adaptive step never changed: {dts:?}");
    eprintln!("dt around the checkpoint: {:?}", &dts[23..27]);
    for exec in [Exec::Seq, Exec::Rayon] {
        let mut first = Simulation::new(scene(), exec).unwrap();
        for _ in 0..25 {
            first.step().unwrap();
        }
        let ck = Checkpoint::from_bytes("test", &first.checkpoint().to_bytes()).unwrap();
        let mut second = Simulation::from_checkpoint(ck, exec).unwrap();
        let resumed: Vec<f32> = (0..35).map(|_| second.step().unwrap().dt).collect();
        assert_eq!(resumed, dts[25..], "{exec:?}: the time steps after the resume");
        assert_eq!(second.state_hash(), whole.state_hash(), "{exec:?}");
        assert_eq!(second.time(), whole.time(), "{exec:?}");
    }
}

/// A truncated, corrupt, foreign, future-version or inconsistent file is refused with a
/// line naming what is wrong; a written file reads back equal.
#[test]
fn bad_checkpoints_are_refused() {
    let mut sim = Simulation::new(scene(), Exec::Rayon).unwrap();
    sim.step().unwrap();
    let good = sim.checkpoint().to_bytes();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.iisph");
    sim.checkpoint().write(&path).unwrap();
    assert_eq!(Checkpoint::read(&path).unwrap(), sim.checkpoint());
    assert!(!dir.path().join("a.iisph.tmp").exists());

    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x40;
    let mut version = good.clone();
    version[8] = 9;
    let mut extra = good.clone();
    extra.push(0);
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty", vec![], "not a checkpoint"),
        ("foreign", b"\x89PNG\r\n\x1a\n0000000000000000".to_vec(), "not a checkpoint"),
        ("truncated header", good[..12].to_vec(), "truncated in the header"),
        ("truncated", good[..good.len() - 100].to_vec(), "truncated in the payload"),
        ("corrupt", flipped, "checksum mismatch"),
        ("version", version, "format version 9"),
        ("trailing", extra, "after the checksum"),
    ];
    for (name, bytes, expected) in cases {
        match Checkpoint::from_bytes(name, &bytes) {
            Err(Error::Scene(m)) => {
                assert!(m.contains("not a usable iisph checkpoint") && m.contains(expected), "{name}: {m}");
                assert!(!m.contains('\n'), "{name}: one line: {m}");
            }
            other => panic!("{name}: expected a refusal, got {other:?}"),
        }
    }
    // A consistent file whose scene makes a different number of particles.
    let mut ck = sim.checkpoint();
    ck.scene.simulation.scale = 0.6;
    let bytes = ck.to_bytes();
    let e = Simulation::from_checkpoint(Checkpoint::from_bytes("other", &bytes).unwrap(), Exec::Seq).err().unwrap();
    assert!(e.to_string().contains("particles but its scene makes"), "{e}");
}

/// A NaN put into one particle's velocity is caught in the next step, which names that
/// step and that particle; the state stays as it was before the step.
#[test]
fn an_injected_nan_is_caught_at_the_step_it_appears() {
    let mut sim = Simulation::new(scene(), Exec::Rayon).unwrap();
    for _ in 0..10 {
        sim.step().unwrap();
    }
    sim.inject_nan_velocity(1234);
    match sim.step() {
        Err(SimulationFailure::NonFinite { step, particle, field, .. }) => {
            assert_eq!((step, particle, field), (11, 1234, "velocity"));
        }
        other => panic!("expected a NaN failure, got {other:?}"),
    }
    assert_eq!(sim.steps(), 10);
    let x = sim.positions();
    assert!(x.iter().all(|p| p.is_finite()), "the positions before the step are kept");
}
