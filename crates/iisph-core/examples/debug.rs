use iisph_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(|s| s.as_str()).unwrap_or("hydrostatic");
    let steps: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(400);
    let ov: Vec<(String, String)> = args[3.min(args.len())..].iter().map(|a| scene::parse_override(a).unwrap()).collect();
    let scene = Scene::load(name, &ov).unwrap();
    let mut sim = Simulation::new(scene.clone(), Exec::Rayon).unwrap();
    let t = std::time::Instant::now();
    for s in 0..steps {
        let st = sim.step().unwrap();
        if st.avg_density_error > 0.00095 || s % (steps / 10).max(1) == 0 || s + 1 == steps {
            let v = sim.velocities(); let xx = sim.positions();
            let (im, _) = v.iter().enumerate().fold((0, 0.0f32), |a, (i, v)| if v.length() > a.1 { (i, v.length()) } else { a });
            println!("   fastest {} at {:?} v {:?} rho {} p {}", im, xx[im], v[im], sim.densities()[im], sim.pressures()[im]);
            println!("step {}: it {} est {:.5} meas {:.5} max {:.4} vmax {:.4} {:.1}ms", st.step, st.iterations, st.solver_error, st.avg_density_error, st.max_density_error, st.max_speed, st.physics_ms);
        }
    }
    println!("{:.1} ms/step", t.elapsed().as_secs_f64() * 1e3 / steps as f64);
    let x = sim.positions(); let p = sim.pressures();
    let top = x.iter().map(|p| p.y).fold(0.0, f32::max) + 0.5 * scene.simulation.spacing;
    println!("surface at {top}");
    let g = 9.81; let rho0 = scene.simulation.rest_density;
    let nb = 10; let mut sum = vec![0.0f64; nb]; let mut cnt = vec![0; nb];
    let h = scene.support_radius(); let dmax = scene.domain.max; let vv = sim.velocities(); let rms = (vv.iter().map(|v| v.length_squared() as f64).sum::<f64>() / vv.len() as f64).sqrt(); println!("rms speed {rms:.4}");
    for (xi, pi) in x.iter().zip(&p) { if xi.x < h || xi.z < h || xi.x > dmax[0] - h || xi.z > dmax[2] - h { continue; } let b = ((xi.y / top) * nb as f32) as usize; if b < nb { sum[b] += *pi as f64; cnt[b] += 1; } }
    for b in 0..nb { let y = (b as f32 + 0.5) / nb as f32 * top; let ph = rho0 * g * (top - y); println!("y {y:.3}: p {:.1} hydro {:.1} ratio {:.4}", sum[b] / cnt[b] as f64, ph, sum[b] as f32 / cnt[b] as f32 / ph); }
}
