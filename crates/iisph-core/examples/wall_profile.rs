//! What a 2D tank at rest reads beside its x_min wall, band by band up the wall: the
//! fluid's first column (its mean distance from the wall in spacings and its pressure
//! against rho0 g depth), the first boundary layer's own pressure against rho0 g depth
//! (empty for a mirrored boundary) and the wall's pressure force against rho0 g times the
//! band's share of the depth, averaged over the last `avg` seconds. A CSV on stdout.
//!
//!     cargo run --release -p iisph-core --example wall_profile -- hydrostatic_2d 4.5 0.3 [KEY=VALUE ...]
use iisph_core::{Exec, Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("hydrostatic_2d");
    let t_end: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4.5);
    let avg: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.3);
    let overrides: Vec<(String, String)> =
        args.iter().skip(3).filter_map(|kv| kv.split_once('=').map(|(k, v)| (k.to_string(), v.to_string()))).collect();
    let scene = Scene::load(name, &overrides).unwrap_or_else(|e| panic!("{e}"));
    let s = scene.simulation.spacing as f64;
    let (rho0, g) = (scene.simulation.rest_density as f64, 9.81f64);
    let h = 2.0 * s;
    let bands = 10usize;
    let mut sim = Simulation::new(scene, Exec::Rayon).unwrap();
    // Per band: samples, sum of the first column's x / s, p / (rho0 g depth), p_b / (rho0 g
    // depth), and the x force.
    let mut acc = vec![[0.0f64; 7]; bands];
    let mut level_sum = (0.0, 0usize);
    // The weight's moment g sum m y / W (the wall force of a column in hydrostatic
    // equilibrium, whatever the level), and the floor's x force beside the wall.
    let (mut moment, mut floor_x) = (0.0f64, 0.0f64);
    // The fluid's own pair force across the vertical plane x = W / 2 (against the weight's
    // moment) and across the horizontal plane y = 0.4 m (against the weight above it).
    let (mut across_x, mut across_y, mut above) = (0.0f64, 0.0f64, 0.0f64);
    // Every boundary particle's x force on the fluid's left half (the balance check).
    let mut on_left = 0.0f64;
    // The x force on the fluid's [left, right] half from [x_min wall, floor left of the
    // middle, floor right of it, x_max wall].
    let mut parts = [[0.0f64; 2]; 4];
    // The side walls' upward push on the fluid, and the fluid's weight.
    let (mut lift, mut weight, mut support, mut lift_above) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    // The x force of the corner block under the x_min wall (x < 0, y < 0).
    let mut corner = 0.0f64;
    let width = (sim.scene().domain.max[0] - sim.scene().domain.min[0]) as f64;
    let (mut frame, mut taken) = (1, 0usize);
    while sim.time() < t_end - 1e-9 {
        while sim.time() >= sim.scene().frame_end_time(frame) - 1e-9 {
            frame += 1;
        }
        sim.step_until(sim.scene().frame_end_time(frame).min(t_end)).unwrap_or_else(|e| panic!("{e}"));
        if sim.time() < t_end - avg {
            continue;
        }
        taken += 1;
        let (x, p, rho) = (sim.positions(), sim.pressures(), sim.densities());
        // The level: the mean top of the particles in the middle fifth, plus half a spacing.
        let mid: Vec<f64> = x.iter().filter(|q| (q.x - 0.5).abs() < 0.1).map(|q| q.y as f64).collect();
        let across = (0.2 / s).round();
        let mut ys = mid.clone();
        ys.sort_by(f64::total_cmp);
        let top: f64 = ys.iter().rev().take(across as usize).sum::<f64>() / across;
        let level = top + 0.5 * s;
        level_sum.0 += level;
        level_sum.1 += 1;
        let band_of = |y: f64| ((y / level * bands as f64).floor().max(0.0) as usize).min(bands - 1);
        for (i, q) in x.iter().enumerate() {
            if (q.x as f64) < s {
                let b = band_of(q.y as f64);
                acc[b][0] += 1.0;
                acc[b][1] += q.x as f64 / s;
                acc[b][2] += p[i] as f64 / (rho0 * g * (level - q.y as f64));
            }
        }
        let mass = rho0 * s * s;
        weight += g * mass * x.len() as f64;
        moment += g * mass * x.iter().map(|q| q.y as f64).sum::<f64>() / width;
        let pair = |i: usize, j: usize| -> glam::DVec3 {
            let r = x[i] - x[j];
            if r.length_squared() as f64 >= h * h {
                return glam::DVec3::ZERO;
            }
            let k = iisph_core::kernel::CubicSpline::with_dimensions(h as f32, 2);
            let term = p[i] as f64 / (rho[i] as f64).powi(2) + p[j] as f64 / (rho[j] as f64).powi(2);
            -mass * mass * term * k.grad_w(r).as_dvec3()
        };
        let near = |c: f32, axis: usize| -> (Vec<usize>, Vec<usize>) {
            let side = |lo: bool| (0..x.len()).filter(|&i| (x[i][axis] - c).abs() < h as f32 && (x[i][axis] < c) == lo).collect();
            (side(true), side(false))
        };
        let (l, r) = near(0.5 * width as f32, 0);
        for &i in &r {
            for &j in &l {
                across_x += pair(i, j).x;
            }
        }
        let (l, r) = near(0.4, 1);
        for &i in &r {
            for &j in &l {
                across_y += pair(i, j).y;
            }
        }
        above += g * mass * x.iter().filter(|q| q.y >= 0.4).count() as f64 / width;
        let (bx, psi) = sim.boundary();
        let pb = sim.boundary_pressures();
        let k = iisph_core::kernel::CubicSpline::with_dimensions(h as f32, 2);
        for (j, xb) in bx.iter().enumerate() {
            let pbr = pb.get(j).map_or(0.0, |v| *v as f64) / (rho0 * rho0);
            let part = if xb.y < 0.0 {
                1 + ((xb.x as f64) >= 0.5 * width) as usize
            } else if xb.x < 0.0 {
                0
            } else {
                3
            };
            for (i, q) in x.iter().enumerate() {
                let r = *q - *xb;
                if (r.length_squared() as f64) < h * h {
                    let push = -mass * psi[j] as f64 * (p[i] as f64 / (rho[i] as f64).powi(2) + pbr) * k.grad_w(r).as_dvec3();
                    parts[part][((q.x as f64) >= 0.5 * width) as usize] += push.x;
                    support += push.y;
                    if xb.x < 0.0 && xb.y < 0.0 {
                        corner += push.x;
                    }
                    if part == 0 || part == 3 {
                        lift += push.y;
                        if q.y >= 0.4 {
                            lift_above += push.y;
                        }
                    }
                }
            }
            for (i, q) in x.iter().enumerate().filter(|(_, q)| (q.x as f64) < 0.5 * width) {
                let r = *q - *xb;
                if (r.length_squared() as f64) < h * h {
                    on_left += mass * psi[j] as f64 * (p[i] as f64 / (rho[i] as f64).powi(2) + pbr) * k.grad_w(r).x as f64;
                }
            }
            let on_floor = xb.y < 0.0 && (xb.x as f64) < 0.5 * width;
            if !on_floor && (xb.x >= 0.0 || xb.y < 0.0 || xb.y as f64 > level) {
                continue;
            }
            let b = band_of(xb.y as f64);
            if !on_floor && (xb.x as f64) > -s {
                acc[b][3] += 1.0;
                acc[b][4] += pb.get(j).map_or(f64::NAN, |v| *v as f64) / (rho0 * g * (level - xb.y as f64));
            }
            let pbr = pb.get(j).map_or(0.0, |v| *v as f64) / (rho0 * rho0);
            for (i, q) in x.iter().enumerate() {
                let r = *q - *xb;
                if r.length_squared() as f64 >= h * h {
                    continue;
                }
                let term = p[i] as f64 / (rho[i] as f64).powi(2) + pbr;
                let fx = -mass * psi[j] as f64 * term * k.grad_w(r).x as f64;
                if on_floor {
                    floor_x += fx;
                } else {
                    acc[b][5] += fx;
                }
            }
        }
    }
    let level = level_sum.0 / level_sum.1 as f64;
    println!("band_from,band_to,column_x_over_s,column_p_ratio,wall_pb_ratio,force_ratio");
    let mut total = 0.0;
    for (b, a) in acc.iter().enumerate() {
        let (y0, y1) = (b as f64 / bands as f64 * level, (b + 1) as f64 / bands as f64 * level);
        let share = 0.5 * rho0 * g * ((level - y0).powi(2) - (level - y1).powi(2));
        let force = a[5] / taken as f64;
        total += force;
        println!("{y0:.3},{y1:.3},{:.4},{:.4},{:.4},{:.4}", a[1] / a[0], a[2] / a[0], a[4] / a[3], force / share);
    }
    let (moment, floor_x) = (moment / taken as f64, floor_x / taken as f64);
    println!("# level {level:.4} m, wall force {:.4} of rho0 g L^2 / 2 at that level", total / (0.5 * rho0 * g * level * level));
    println!(
        "# the fluid across x = W/2: {:.4} of the weight's moment; across y = 0.4 m: {:.4} of the weight above",
        across_x / taken as f64 / moment,
        across_y / above
    );
    println!("# the side walls hold up {:.4} of the weight above 0.4 m", lift_above / above);
    println!("# every boundary particle's x push on the left half: {:.4} of the weight's moment", on_left / taken as f64 / moment);
    for (name, f) in ["x_min", "floor left", "floor right", "x_max"].iter().zip(parts) {
        println!("# {name} on the left half {:+.4}, on the right half {:+.4}", f[0] / taken as f64 / moment, f[1] / taken as f64 / moment);
    }
    println!("# the side walls hold up {:.4} of the fluid's weight, the whole boundary {:.4}", lift / weight, support / weight);
    println!(
        "# the corner block under x_min: {:+.4} of the weight's moment; with the wall {:.4}",
        corner / taken as f64 / moment,
        (total + corner / taken as f64) / moment
    );
    println!(
        "# against the weight's moment g sum m y / W ({moment:.2} N/m): wall {:.4}, the floor's half beside it {:+.4}, sum {:.4}",
        total / moment,
        floor_x / moment,
        (total + floor_x) / moment
    );
}
