//! A tank at rest, settled: the largest and rms speeds over time, as a CSV on stdout. The
//! run steps to each frame's end, as `iisph run` does (on adaptive steps the frame ends
//! shape the steps).
//!
//!     cargo run --release -p iisph-core --example settle -- hydrostatic_2d 3.0 [KEY=VALUE ...]
use iisph_core::{Exec, Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("hydrostatic_2d");
    let t_end: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let overrides: Vec<(String, String)> =
        args.iter().skip(2).filter_map(|kv| kv.split_once('=').map(|(k, v)| (k.to_string(), v.to_string()))).collect();
    let scene = Scene::load(name, &overrides).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    println!("t,max_speed,rms_speed,iterations,avg_density_error");
    let (mut next, mut frame) = (0.0, 1);
    while sim.time() < t_end {
        while sim.time() >= sim.scene().frame_end_time(frame) - 1e-9 {
            frame += 1;
        }
        let st = sim.step_until(sim.scene().frame_end_time(frame).min(t_end)).unwrap_or_else(|e| panic!("{e}"));
        if sim.time() >= next {
            let v = sim.velocities();
            let rms = (v.iter().map(|v| v.length_squared() as f64).sum::<f64>() / v.len() as f64).sqrt();
            println!("{:.3},{:.4},{:.4},{},{:.3e}", sim.time(), st.max_speed, rms, st.iterations, st.avg_density_error);
            next += 0.1;
        }
    }
}
