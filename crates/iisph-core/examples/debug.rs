use iisph_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(|s| s.as_str()).unwrap_or("breaking_dam");
    let scene = Scene::load(name, &[]).unwrap();
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    let rho = sim.densities();
    let x = sim.positions();
    let (mut lo, mut hi) = (f32::MAX, 0f32);
    let mut ihi = 0;
    for (i, &r) in rho.iter().enumerate() { lo = lo.min(r); if r > hi { hi = r; ihi = i; } }
    println!("initial rho min {lo} max {hi} at {:?}", x[ihi]);
    for s in 0..5 {
        let st = sim.step().unwrap();
        let v = sim.velocities();
        let x = sim.positions();
        let p = sim.pressures();
        let (i, vm) = v.iter().enumerate().map(|(i, v)| (i, v.length())).fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        let pmax = p.iter().cloned().fold(0.0, f32::max);
        println!("step {s}: it {} err {:.5} meas {:.5} max {:.4} vmax {vm} at {:?} v {:?} p_i {} pmax {pmax}", st.iterations, st.solver_error, st.avg_density_error, st.max_density_error, x[i], v[i], p[i]);
    }
}
