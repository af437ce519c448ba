//! Water in and out (`[[emitter]]`, `[[drain]]`, `iisph_core::scene::Flow`): an emitter
//! delivers rho0 A v (2D line, 3D disc), a drain removes everything that reaches it and
//! nothing else, a tank fed by an emitter and drained over a weir keeps its level, seq
//! and rayon stay bitwise equal while emitting and draining and a checkpoint taken
//! mid-emission resumes bitwise, the output files hold only the live particles with their
//! ids, and bad emitters and drains are refused with one line.

use iisph_core::checkpoint::Checkpoint;
use iisph_core::{validation, Exec, Scene, Simulation};

fn load(text: &str, overrides: &[(&str, &str)]) -> Scene {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Scene::from_toml("flow", text, &o).unwrap_or_else(|e| panic!("{e}"))
}

/// A 2D tank 1 m wide and 0.8 m tall at 0.01 m, a thin layer of water on its floor, a
/// jet (`emitter`, the body of an `[[emitter]]` table) and whatever `rest` adds.
fn tank_2d(emitter: &str, rest: &str) -> String {
    format!(
        r#"
[simulation]
dimensions = 2
spacing = 0.01
time_step = 0.001
adaptive_time_step = true
max_time_step = 0.002
end_time = 2.0
steps_per_frame = 20

[domain]
min = [0.0, 0.0]
max = [1.0, 0.8]

[[fluid]]
min = [0.0, 0.0]
max = [1.0, 0.05]

[[emitter]]
{emitter}
{rest}
"#
    )
}

/// A 2D tank `width` m wide and 0.6 m tall at 0.01 m on adaptive steps to 1 s, one fluid
/// block from `lo` to `hi`, and `rest` (emitters, drains, probes) appended.
fn small_tank(width: f32, lo: [f32; 2], hi: [f32; 2], rest: &str) -> String {
    format!(
        "[simulation]\ndimensions = 2\nspacing = 0.01\ntime_step = 0.001\nadaptive_time_step = true\nend_time = 1.0\n\n\
         [domain]\nmin = [0.0, 0.0]\nmax = [{width}, 0.6]\n\n[[fluid]]\nmin = {lo:?}\nmax = {hi:?}\n{rest}"
    )
}

/// Runs `sim` to time `t` (steps that end on it exactly).
fn run_to(sim: &mut Simulation, t: f64) {
    while sim.time() < t - 1e-12 {
        sim.step_until(t).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// `validation/inflow/jet_2d.toml`: a 2D jet 0.1 m wide leaving downward at 1 m/s from 0.6
/// m up: 0.12 m under the nozzle, over 0.3-0.8 s, the mass crossing per second (per metre
/// of depth) is rho0 A v = 100 kg/s within 2 %. Each layer is one spacing behind the last
/// whatever the step, so the jet holds its density: a layer placed short of that would be
/// pushed back, one placed past it would leave a gap.
#[test]
fn an_emitter_delivers_rho0_a_v_2d() {
    let scene = load(validation::JET_2D, &[]);
    let sim = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
    // Its particles' mass per second: rho0 A v over the kernel's lattice sum, as every
    // particle's mass is (`Scene::particle_mass`: the jet's layers are at rest density).
    let rate = sim.flow().emitters[0].mass_rate(sim.scene());
    let lattice = scene.kernel().lattice_sum(scene.simulation.spacing, 2) as f64;
    assert!((rate - 100.0 / lattice).abs() < 1e-3, "the emitter's own rate {rate}");
    let flux = validation::mass_flux(scene, 0.48, 0.3, 0.8, Exec::Rayon).unwrap();
    println!("2D jet: {flux:.2} kg/s/m through the plane, rho0 A v = 100");
    assert!((flux / 100.0 - 1.0).abs() < 0.02, "{flux:.2} kg/s/m, not 100 within 2 %");
}

/// `validation/inflow/disc_3d.toml`: a 3D jet from a disc of radius 0.1 m (5 spacings at
/// 0.02 m) leaving downward at 1 m/s: the mass crossing 0.15 m under it per second is rho0
/// pi r^2 v = 31.4 kg/s within 2 %.
#[test]
fn an_emitter_delivers_rho0_a_v_3d() {
    let nominal = 1000.0 * std::f64::consts::PI * 0.01;
    let flux = validation::mass_flux(load(validation::DISC_3D, &[]), 0.45, 0.3, 0.7, Exec::Rayon).unwrap();
    println!("3D disc jet: {flux:.2} kg/s through the plane, rho0 pi r^2 v = {nominal:.2}");
    assert!((flux / nominal - 1.0).abs() < 0.02, "{flux:.2} kg/s, not {nominal:.2} within 2 %");
}

/// A block of water dropped onto a drain that covers the floor: by 0.6 s every particle has
/// reached it and been removed, counted as drained (not lost), none is left in the drain
/// box as fluid, a drained particle stays where it entered, and the probes no longer see it.
#[test]
fn a_drain_removes_what_reaches_it() {
    let text = small_tank(
        0.5,
        [0.1, 0.2],
        [0.4, 0.3],
        r#"
[[drain]]
min = [0.0, 0.0]
max = [0.5, 0.05]

[[probe]]
name = "front"
kind = "front"
"#,
    );
    let scene = load(&text, &[]);
    let probes = iisph_core::probes::Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let n = sim.fluid_count() as u32;
    run_to(&mut sim, 0.2);
    let (mid, at_mid) = (sim.last_stats().drained, sim.positions());
    run_to(&mut sim, 0.6);
    let s = sim.last_stats();
    println!("drained {mid} by 0.2 s, {} of {n} by 0.6 s, lost {}", s.drained, s.lost);
    assert!(mid > 0 && mid < n, "by 0.2 s some, not all, should have drained: {mid}");
    assert_eq!((s.drained, s.lost), (n, 0), "every particle drained, none lost");
    // The drained particles of 0.2 s did not move since.
    let now = sim.positions();
    let still = at_mid.iter().zip(&now).filter(|(a, b)| a.y < 0.05 && a == b).count() as u32;
    assert!(still >= mid, "{still} of the {mid} drained by 0.2 s stayed where they entered");
    // The drained are out of the probes' sight: with no water left there is no front (NaN),
    // not one at the edge of the row they left in the drain.
    let front = sim.sample_probes(&probes)[0];
    assert!(front.is_nan(), "the front reads {front} m of drained particles");
}

/// `validation/inflow/weir_2d.toml`: a tank fed by a jet and drained over a weir (a drain
/// along the right wall above 0.2 m) keeps its level: the mean level over 2-3.5 s and over
/// 3.5-5 s agree within half a spacing, and over 2-5 s the particles drained are those
/// emitted within 5 % (without the drain the level would rise 4.5 mm a second).
#[test]
fn a_tank_fed_and_drained_at_the_same_rate_keeps_its_level() {
    let run = validation::weir_run(load(validation::WEIR_2D, &[]), 2.0, 5.0, Exec::Rayon).unwrap();
    let (a, b, e, d) = (run.mean_first, run.mean_second, run.emitted as f64, run.drained as f64);
    println!("mean level {a:.4} (2-3.5 s), {b:.4} m (3.5-5 s); over 2-5 s {e} emitted, {d} drained");
    assert!((a - b).abs() < 0.005, "the level moved: {a:.4} m, then {b:.4} m");
    assert!((d / e - 1.0).abs() < 0.05, "drained {d} vs emitted {e}");
}

/// Seq and rayon take the same steps while an emitter fills and a drain empties, bitwise;
/// a checkpoint taken mid-emission resumes bitwise, and resumes for longer than its run.
#[test]
fn seq_and_rayon_agree_and_a_checkpoint_resumes_while_emitting() {
    let rest = "[[drain]]\nmin = [0.8, 0.0]\nmax = [1.0, 0.03]\n";
    let scene = load(
        &tank_2d("centre = [0.3, 0.3]\ndirection = [1.0, -1.0]\nspeed = 2.0\nwidth = 0.06", rest),
        &[("simulation.spacing", "0.02"), ("emitter.0.start", "0.02")],
    );
    let run = |exec: Exec| {
        let mut sim = Simulation::new(scene.clone(), exec).unwrap();
        run_to(&mut sim, 0.2);
        sim
    };
    let (seq, mut par) = (run(Exec::Seq), run(Exec::Rayon));
    assert_eq!(seq.state_hash(), par.state_hash());
    assert!(par.born_count() > par.flow().initial as usize, "nothing emitted by 0.2 s");
    let mut resumed =
        Simulation::from_checkpoint(Checkpoint::from_bytes("mid", &par.checkpoint().to_bytes()).unwrap(), Exec::Rayon).unwrap();
    run_to(&mut par, 0.5);
    run_to(&mut resumed, 0.5);
    assert_eq!((par.born_count(), par.last_stats().drained), (resumed.born_count(), resumed.last_stats().drained));
    assert!(par.last_stats().drained > 0, "nothing drained by 0.5 s");
    assert_eq!(par.state_hash(), resumed.state_hash());
    // Resumed for longer (as `--resume --until` sets the end time): the emitter's default
    // end was written into the scene at the start, so the capacity is the same.
    let mut longer = par.checkpoint();
    longer.scene.simulation.end_time = Some(4.0);
    let again = Simulation::from_checkpoint(longer, Exec::Rayon).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((again.fluid_count(), again.born_count()), (par.fluid_count(), par.born_count()));
}

/// The PLY and VTK files of a scene with an emitter and a drain hold the live particles
/// alone, each with its id: not the unborn, parked under the grid, nor the drained.
#[test]
fn output_files_hold_only_the_live_particles() {
    let rest = "[[drain]]\nmin = [0.0, 0.0]\nmax = [0.3, 0.03]\n";
    let scene = load(&tank_2d("centre = [0.5, 0.4]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.05", rest), &[]);
    let (mut sim, _) = iisph_solver::Solver::new(iisph_solver::Backend::Rayon, scene).unwrap();
    while sim.time() < 0.3 {
        sim.step().unwrap();
    }
    let x = sim.fields().unwrap().x;
    let live = sim.live(&x).unwrap();
    let n_live = live.iter().filter(|&&l| l).count();
    let s = sim.last_stats();
    assert_eq!(n_live + s.drained as usize + s.lost as usize, sim.born_count(), "live + drained + lost = born");
    assert!(s.drained > 0 && sim.born_count() < sim.fluid_count(), "the case drains and still has unborn particles");
    let dir = std::env::temp_dir().join(format!("iisph-flow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ply = dir.join("f.ply");
    sim.write_ply(&ply).unwrap();
    let bytes = std::fs::read(&ply).unwrap();
    let header = String::from_utf8_lossy(&bytes[..bytes.windows(10).position(|w| w == b"end_header").unwrap()]).to_string();
    assert!(header.contains(&format!("element vertex {n_live}\n")), "{header}");
    // The ids written are those of the live particles, in order.
    let body = &bytes[bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11..];
    let ids: Vec<u32> = body.chunks_exact(36).map(|r| u32::from_le_bytes([r[0], r[1], r[2], r[3]])).collect();
    let want: Vec<u32> = (0..x.len() as u32).filter(|&i| live[i as usize]).collect();
    assert_eq!(ids, want);
    let vtu = dir.join("f.vtu");
    sim.write_vtu(&vtu).unwrap();
    let text = String::from_utf8_lossy(&std::fs::read(&vtu).unwrap()).to_string();
    assert!(text.contains(&format!("NumberOfPoints=\"{n_live}\"")), "{}", &text[..text.len().min(600)]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Bad emitters and drains are refused with one line that names the problem.
#[test]
fn bad_emitters_and_drains_are_refused() {
    let ok = "centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1";
    let cases: &[(&str, &str, &str)] = &[
        ("centre = [0.3, 0.6]\ndirection = [0.0, 0.0]\nspeed = 1.0\nwidth = 0.1", "", "direction a non-zero vector"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 0.0\nwidth = 0.1", "", "speed must be a positive"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1\nheight = 0.1", "", "a 2D emitter is a line"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0", "", "give width (a line) or radius"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1\nradius = 0.05", "", "give width"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nradius = 0.004", "", "at least half a spacing"),
        ("centre = [0.98, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1", "", "outside the domain"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1\nstart = 1.0\nend = 0.5", "", "start < end"),
        ("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.1\nspeed_x = 1.0", "", "speed_x"),
        (ok, "[[drain]]\nmin = [0.2, 0.5]\nmax = [0.4, 0.7]", "inside a drain"),
        (
            "centre = [0.02, 0.03]\ndirection = [1.0, 0.0]\nspeed = 0.5\nwidth = 0.02",
            "",
            "lies in fluid block 0: an emitter must leave into air",
        ),
        (ok, "[[obstacle]]\nmin = [0.2, 0.55]\nmax = [0.4, 0.65]", "lies in obstacle 0"),
        (ok, "[[drain]]\nmin = [0.5, 0.5]\nmax = [0.4, 0.7]", "drain 0: max"),
    ];
    for (emitter, rest, want) in cases {
        let err = Scene::from_toml("bad", &tank_2d(emitter, rest), &[]).map(|_| ()).unwrap_err().to_string();
        assert!(err.contains(want) && !err.contains('\n'), "{emitter} / {rest}: {err}");
    }
    // A size off the lattice is built as whole spacings, with a warning that says so.
    let off =
        Scene::from_toml("off", &tank_2d("centre = [0.3, 0.6]\ndirection = [0.0, -1.0]\nspeed = 1.0\nwidth = 0.104", ""), &[]).unwrap();
    let w = off.geometry_warnings().join("; ");
    assert!(w.contains("emitter 0: width 0.104 m is built as 0.1 m (10 spacings), 3.85 % less flow"), "{w}");
    assert_eq!(Simulation::new(off, Exec::Seq).unwrap().flow().emitters[0].points.len(), 10);
    let nine = "[[drain]]\nmin = [0.0, 0.0]\nmax = [0.05, 0.05]\n".repeat(9);
    let err = Scene::from_toml("bad", &tank_2d(ok, &nine), &[]).map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("at most 8"), "{err}");
}

/// A nozzle the rising water covers (0.1 m^2/s into a tank 0.3 m wide, 3 cm over the
/// water) fails when its layers land on water, with a message that names the emitter's
/// particle as the cause, not the flow alone.
#[test]
fn a_covered_nozzle_fails_naming_the_emitter() {
    let text = small_tank(
        0.3,
        [0.0, 0.0],
        [0.3, 0.1],
        r#"
[[emitter]]
centre = [0.15, 0.13]
direction = [0.0, -1.0]
speed = 1.0
width = 0.1
"#,
    );
    let mut sim = Simulation::new(load(&text, &[]), Exec::Rayon).unwrap();
    let err = loop {
        match sim.step() {
            Ok(_) if sim.time() < 1.0 => continue,
            Ok(_) => panic!("the covered nozzle ran to the end"),
            Err(e) => break e.to_string(),
        }
    };
    assert!(err.contains("an emitter placed: has the water covered its nozzle?") && !err.contains('\n'), "{err}");
}
