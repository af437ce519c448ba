//! `hydrostatic`: tanks at rest in 3D and 2D, every boundary model: pressure against
//! depth, the walls sample by sample, the wall forces and a submerged box's buoyancy.

use super::*;

/// One settled tank of [`hydrostatic`].
struct Tank {
    /// (depth, the pressure's mean over the last 0.3 s) per particle.
    pressure: Vec<(f64, f64)>,
    surface: f64,
    /// The least-squares fit of the interior pressure to rho0 g depth.
    gain: f64,
    /// (time, average density error %), (time, largest speed), (time, rms speed).
    curves: [Vec<(f64, f64)>; 3],
    last: iisph_core::StepStats,
    /// What the walls read, each as a ratio to its hydrostatic value, with its goal (the
    /// largest deviation from 1 allowed; none for a reading shown beside a verdict's):
    /// (quantity, ratio, goal).
    walls: Vec<(String, f64, Option<f64>)>,
}

/// The submerged box of the buoyancy tank (2D, m): a fixed obstacle 0.2 m square, its
/// centre 0.4 m above the floor, in the 1 m tank with the water around it up to 1 m.
const BUOYANCY_BOX: [[f32; 2]; 2] = [[0.4, 0.3], [0.6, 0.5]];

/// `name` (the 3D or the 2D tank) with `boundary_pressure` and, `with_box`, the submerged
/// [`BUOYANCY_BOX`], at `spacing`, settled for `t_end` seconds; appends its rows to the time
/// series `series` and the pressure table `csv`. Its walls are read over the last 0.3 s
/// against the water's volume level L ([`Weight`]), by probes: the floor at x = 0.25,
/// 0.5, 0.75 m and both side walls at y = 0.2, 0.4, 0.6, 0.8 m (sensors two spacings
/// across) against rho0 g depth, the force on each side wall against rho0 g L^2 / 2 per
/// metre of wall, the mean pressure of the fluid in each wall's column (the particles
/// within a spacing of it) against rho0 g depth, and the box's buoyancy against rho0 g V.
fn settle_tank(
    name: &str,
    spacing: f32,
    t_end: f64,
    boundary_pressure: &str,
    with_box: bool,
    series: &mut String,
    csv: &mut String,
) -> Result<Tank, CliError> {
    let scene = tank_scene(name, spacing, boundary_pressure, with_box)?;
    let planar = scene.is_planar();
    let probes = iisph_core::probes::Probes::new(&scene);
    let (rho0, g, dt) = (scene.simulation.rest_density as f64, 9.81f64, scene.simulation.time_step as f64);
    let mass = scene.particle_mass() as f64;
    let mut sim = Simulation::new(scene, Exec::Rayon)?;
    let steps = (t_end / dt).round() as u64;
    let average = (0.3 / dt).round() as u64;
    let mut p_mean = vec![0.0f32; sim.fluid_count()];
    let mut probe_mean = vec![0.0f64; probes.names().len()];
    // Per wall (x_min, x_max): its column's particles as (sum of p, count, sum of y).
    let mut column = [(0.0f64, 0.0f64, 0.0f64); 2];
    let mut curves: [Vec<(f64, f64)>; 3] = Default::default();
    let label = format!("{name}{}, {boundary_pressure}", if with_box { " + box" } else { "" });
    for k in 1..=steps {
        let st = sim.step()?;
        if k > steps - average {
            let (x, p) = (sim.positions(), sim.pressures());
            for (a, p) in p_mean.iter_mut().zip(&p) {
                *a += p / average as f32;
            }
            for (a, v) in probe_mean.iter_mut().zip(sim.sample_probes(&probes)) {
                *a += v / average as f64;
            }
            for (q, p) in x.iter().zip(&p) {
                let wall = if q.x < spacing {
                    0
                } else if q.x > 1.0 - spacing {
                    1
                } else {
                    continue;
                };
                if planar || (q.z > 2.0 * spacing && q.z < 1.0 - 2.0 * spacing) {
                    column[wall].0 += *p as f64;
                    column[wall].1 += 1.0;
                    column[wall].2 += q.y as f64;
                }
            }
        }
        if k % 10 == 0 {
            let vv = sim.velocities();
            let rms = (vv.iter().map(|q| q.length_squared() as f64).sum::<f64>() / vv.len() as f64).sqrt();
            let t = sim.time();
            let _ =
                writeln!(series, "{label},{t:.4},{:.6e},{:.6e},{:.5},{rms:.5}", st.avg_density_error, st.max_density_error, st.max_speed);
            curves[0].push((t, 100.0 * st.avg_density_error as f64));
            curves[1].push((t, st.max_speed as f64));
            curves[2].push((t, rms));
        }
    }
    let value = |n: &str| probes.names().iter().position(|c| c == n).map_or(f64::NAN, |k| probe_mean[k]);
    let x = sim.positions();
    // The tank's floor is 1 m across (2D: 1 m wide, per metre): the level is the water's
    // volume at rest density over it, plus the submerged box's.
    let displaced = if with_box { box_area() } else { 0.0 };
    let weight = Weight {
        level: mass * x.len() as f64 / rho0 + displaced,
        gauge: value("level"),
        moment: (!with_box).then(|| g * mass * x.iter().map(|q| q.y as f64).sum::<f64>()),
    };
    let level = weight.level;
    let walls = wall_readings(&value, &column, &weight);
    let (mut pressure, mut num, mut den) = (Vec::new(), 0.0f64, 0.0f64);
    let inside = |c: f32| c > 2.0 * spacing && c < 1.0 - 2.0 * spacing;
    for (q, p) in x.iter().zip(&p_mean) {
        let depth = level - q.y as f64;
        let (p, hydro) = (*p as f64, rho0 * g * depth);
        let _ = writeln!(csv, "{label},{depth:.4},{p:.2},{hydro:.2}");
        pressure.push((depth, p));
        if inside(q.x) && (planar || inside(q.z)) && depth > 2.0 * spacing as f64 && q.y > 2.0 * spacing {
            num += p * hydro;
            den += hydro * hydro;
        }
    }
    Ok(Tank { pressure, surface: level, gain: num / den.max(1e-30), curves, last: sim.last_stats(), walls })
}

/// The tank `name` of [`settle_tank`], with its probes and, `with_box`, the box.
fn tank_scene(name: &str, spacing: f32, boundary_pressure: &str, with_box: bool) -> Result<Scene, CliError> {
    let mut o = vec![("simulation.spacing", spacing.to_string()), ("solver.boundary_pressure", boundary_pressure.to_string())];
    let size = 2.0 * spacing;
    let mid = if name.ends_with("_2d") { "" } else { ", 0.5" };
    let mut probes = vec![format!(r#"{{name = "level", kind = "level", position = [0.25, 0.0{mid}]}}"#)];
    for x in [0.25, 0.5, 0.75] {
        probes.push(format!(r#"{{name = "floor_{x}", kind = "pressure", position = [{x}, 0.0{mid}], size = {size}}}"#));
    }
    for (wall, x) in [("x_min", 0.0), ("x_max", 1.0)] {
        for y in [0.2, 0.4, 0.6, 0.8] {
            probes.push(format!(r#"{{name = "{wall}_{y}", kind = "pressure", position = [{x}, {y}{mid}], size = {size}}}"#));
        }
        probes.push(format!(r#"{{name = "{wall}", kind = "force", target = "{wall}"}}"#));
        // The floor's boundary particles behind the wall's plane: the corner block under it.
        let (lo, hi) = if x == 0.0 { (-1.0, 0.0) } else { (1.0, 2.0) };
        let (zlo, zhi) = if mid.is_empty() { ("", "") } else { (", -1.0", ", 2.0") };
        probes.push(format!(
            r#"{{name = "{wall}_corner", kind = "force", target = "floor", min = [{lo}, -1.0{zlo}], max = [{hi}, 0.0{zhi}]}}"#
        ));
    }
    let [[bx0, by0], [bx1, by1]] = BUOYANCY_BOX;
    if with_box {
        probes.push(r#"{name = "box", kind = "force", target = "obstacle.0"}"#.into());
        o.push(("obstacle", format!("[{{min = [{bx0}, {by0}], max = [{bx1}, {by1}]}}]")));
        let block = |a: [f32; 2], b: [f32; 2]| format!("{{min = [{}, {}], max = [{}, {}]}}", a[0], a[1], b[0], b[1]);
        let blocks =
            [block([0.0, 0.0], [1.0, by0]), block([0.0, by0], [bx0, by1]), block([bx1, by0], [1.0, by1]), block([0.0, by1], [1.0, 1.0])];
        o.push(("fluid", format!("[{}]", blocks.join(", "))));
    }
    o.push(("probe", format!("[{}]", probes.join(", "))));
    load(name, &o)
}

/// Units in the last place that gravity is moved by in the box tank's other runs: its
/// buoyancy is the mean over these and the unmoved one. The box is four spacings across
/// and the water settles around it into one of several arrangements, so a few ulps move
/// one run's buoyancy by up to 4 % (VALIDATION.md section 2b; `tests/walls.rs` judges the
/// same mean).
const BUOYANCY_MEMBERS: [i32; 7] = [-8, -6, -4, -2, 2, 4, 6];

/// The box tank with `boundary_pressure`, its gravity moved by `ulps`, settled for `t_end`
/// seconds: the box's buoyancy over the last 0.3 s against rho0 g V, as [`settle_tank`]
/// reads it.
fn box_buoyancy(t_end: f64, boundary_pressure: &str, ulps: i32) -> Result<f64, CliError> {
    let mut scene = tank_scene("hydrostatic_2d", 0.05, boundary_pressure, true)?;
    iisph_core::validation::nudge_gravity(&mut scene, ulps);
    let probes = iisph_core::probes::Probes::new(&scene);
    let column = probes.names().iter().position(|c| c == "box_pressure_y").expect("the box's force probe");
    let dt = scene.simulation.time_step as f64;
    let mut sim = Simulation::new(scene, Exec::Rayon)?;
    let (steps, average) = ((t_end / dt).round() as u64, (0.3 / dt).round() as u64);
    let mut push = 0.0;
    for k in 1..=steps {
        sim.step()?;
        if k > steps - average {
            push += sim.sample_probes(&probes)[column] / average as f64;
        }
    }
    Ok(buoyancy_ratio(push))
}

/// The area of [`BUOYANCY_BOX`], m^2 (its volume per metre).
fn box_area() -> f64 {
    let [[bx0, by0], [bx1, by1]] = BUOYANCY_BOX;
    ((bx1 - bx0) * (by1 - by0)) as f64
}

/// The box's upward push (N/m) over rho0 g V, V its area.
fn buoyancy_ratio(push: f64) -> f64 {
    push / (1000.0 * 9.81 * box_area())
}

/// [`settle_tank`]'s wall readings from its probes' means (`value` by column) and the wall
/// columns' sums `column`: (quantity, ratio to the hydrostatic value, goal). Beside each
/// side wall's force, without a goal, the force with the floor's corner block under the
/// wall added (the floor's boundary particles behind the wall's plane, which the fluid in
/// the corner pushes diagonally; the floor's by [`Scene::boundary_part`]'s convention):
/// the two conventions differ by 1-3 % at this resolution (VALIDATION.md section 2b).
///
/// The references are the water's volume level L ([`Weight`]); beside them, without a
/// goal, the level gauge against L and (the tank without the box) each side wall's force
/// against the weight's moment.
fn wall_readings(value: &dyn Fn(&str) -> f64, column: &[(f64, f64, f64); 2], weight: &Weight) -> Vec<(String, f64, Option<f64>)> {
    let (rho0, g) = (1000.0f64, 9.81f64);
    let level = weight.level;
    let mut walls = vec![("level gauge at x = 0.25 m against the volume level".to_string(), weight.gauge / level, None)];
    for x in [0.25, 0.5, 0.75] {
        walls.push((format!("floor sensor x = {x} m"), value(&format!("floor_{x}")) / (rho0 * g * level), Some(0.02)));
    }
    // The side walls are 1 m wide in 3D; in 2D forces are per metre.
    for (k, (wall, sign)) in [("x_min", -1.0), ("x_max", 1.0)].into_iter().enumerate() {
        for y in [0.2, 0.4, 0.6, 0.8] {
            walls.push((format!("{wall} sensor y = {y} m"), value(&format!("{wall}_{y}")) / (rho0 * g * (level - y)), Some(0.02)));
        }
        let (own, corner) = (sign * value(&format!("{wall}_pressure_x")), sign * value(&format!("{wall}_corner_pressure_x")));
        let reference = 0.5 * rho0 * g * level * level;
        walls.push((format!("{wall} force"), own / reference, Some(0.01)));
        walls.push((format!("{wall} force with the corner block under it"), (own + corner) / reference, None));
        if let Some(moment) = weight.moment {
            walls.push((format!("{wall} force against the weight's moment g sum m y"), own / moment, None));
            walls.push((format!("{wall} force with the corner block against the moment"), (own + corner) / moment, None));
        }
        let (sum_p, n, sum_y) = column[k];
        walls.push((format!("{wall} column"), sum_p / (rho0 * g * (n * level - sum_y)), Some(0.02)));
    }
    if weight.moment.is_none() {
        walls.push(("box buoyancy in this run (the mean is judged)".into(), buoyancy_ratio(value("box_pressure_y")), None));
    }
    walls
}

/// A tank's references by its water's mass M, which do not depend on how the particles
/// pack. The level gauge reads the local column, and a 2D tank at rest packs its top rows
/// more closely than the square lattice it started on (26 particles across the top row
/// for 20): there the gauge at x = 0.25 m read 0.992 of the volume level (VALIDATION.md
/// section 2b), which moved every depth-based reference by that much.
struct Weight {
    /// The volume level `M / (rho0 A) + V_box / A`, m (A the 1 m^2 floor; 2D: 1 m).
    level: f64,
    /// The `level` gauge's mean, m.
    gauge: f64,
    /// Without the box: the weight's moment about the floor `g sum m y`, N m (2D: N m/m),
    /// over the tank's 1 m width the force a side wall carries in hydrostatic equilibrium
    /// (taken from the last step's positions; the forces are means over 0.3 s).
    moment: Option<f64>,
}

/// Whether a wall reading's ratio `r` is within its goal; None for a reading without one.
fn within(r: f64, goal: Option<f64>) -> Option<bool> {
    goal.map(|g| (r - 1.0).abs() <= g)
}

/// The hydrostatic tank in 3D and in 2D with each boundary model
/// (`solver.boundary_pressure`), and the 2D tank with a submerged box: the settled pressure
/// against rho0 g depth, the settling in time, and what the walls read ([`settle_tank`],
/// `hydrostatic_walls.csv`). The verdict, on the default boundary model: both tanks'
/// interior pressure within 5 % of rho0 g depth and their density error under eta at the
/// end, and every wall reading within its goal (sensors, columns and buoyancy 2 %, wall
/// forces 1 %). The buoyancy judged is the mean of eight runs of the box tank
/// ([`BUOYANCY_MEMBERS`]); the first run's own value is shown beside it.
pub(super) fn hydrostatic(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let (spacing, t_end) = if quick { (0.1f32, 1.5f64) } else { (0.05, 4.5) };
    let mut series = String::from("tank,time_s,avg_density_error,max_density_error,max_speed,rms_speed\n");
    let mut csv = String::from("tank,depth_m,pressure_pa,rho0_g_depth_pa\n");
    let mut table = String::from("tank,boundary_pressure,quantity,ratio,goal,within\n");
    let default = iisph_core::BoundaryPressure::default().name();
    let mut tanks = Vec::new();
    for model in ["mirrored", "solved", "extrapolated"] {
        // The 2D tanks always at 0.05 m (20 layers; 400 particles, a second): at the quick 3D
        // spacing, 10 layers, its interior is two columns wide and its fit 1.054 (measured).
        for (dim, name, s, with_box) in
            [("3D", "hydrostatic", spacing, false), ("2D", "hydrostatic_2d", 0.05, false), ("2D box", "hydrostatic_2d", 0.05, true)]
        {
            let mut t = settle_tank(name, s, t_end, model, with_box, &mut series, &mut csv)?;
            if with_box {
                let one = t.walls.last().map(|w| w.1).expect("the box's reading");
                let mut runs = vec![one];
                for ulps in BUOYANCY_MEMBERS {
                    runs.push(box_buoyancy(t_end, model, ulps)?);
                }
                let mean = runs.iter().sum::<f64>() / runs.len() as f64;
                let (lo, hi) = (runs.iter().copied().fold(f64::INFINITY, f64::min), runs.iter().copied().fold(0.0, f64::max));
                let n = runs.len();
                t.walls.push((format!("box buoyancy: mean of {n} runs (gravity moved by 0 to 8 ulps)"), mean, Some(0.02)));
                t.walls.push((format!("box buoyancy: lowest of the {n}"), lo, None));
                t.walls.push((format!("box buoyancy: highest of the {n}"), hi, None));
            }
            for (q, r, goal) in &t.walls {
                let show = |v: Option<String>| v.unwrap_or_default();
                let (g, w) = (show(goal.map(|g| g.to_string())), show(within(*r, *goal).map(|w| w.to_string())));
                let _ = writeln!(table, "{dim},{model},{q},{r:.4},{g},{w}");
            }
            tanks.push((dim, model, t));
        }
    }
    write_file(&out.join("hydrostatic_time.csv"), &series)?;
    write_file(&out.join("hydrostatic_pressure.csv"), &csv)?;
    write_file(&out.join("hydrostatic_walls.csv"), &table)?;
    let rho_g = 1000.0 * 9.81;
    let surface = tanks.iter().map(|t| t.2.surface).fold(0.0, f64::max);
    let plain = |t: &&(&str, &str, Tank)| t.0 != "2D box";
    let mut chart_series: Vec<Series> =
        tanks.iter().filter(plain).map(|(d, m, t)| Series::points(format!("particles, {d}, {m}"), t.pressure.clone())).collect();
    chart_series.push(Series::line("rho0 g depth", vec![(0.0, 0.0), (surface, rho_g * surface)]));
    let c = Chart {
        title: "Hydrostatic tank: pressure (mean of the last 0.3 s)",
        x_label: "depth (m)",
        y_label: "p (Pa)",
        log_x: false,
        log_y: false,
        hline: None,
    };
    chart::save(&out.join("hydrostatic_pressure.png"), &c, &chart_series)?;
    let names = ["average density error (%)", "largest speed (m/s)", "rms speed (m/s)"];
    // Every curve of the default model; of the others only the largest speed (18 curves
    // were unreadable).
    let time_series: Vec<Series> = tanks
        .iter()
        .filter(|t| plain(t))
        .flat_map(|(d, m, t)| {
            let curves = t.curves.iter().zip(names).filter(move |(_, n)| *m == default || n.starts_with("largest"));
            curves.map(move |(c, n)| Series::line(format!("{n}, {d}, {m}"), c.clone()))
        })
        .collect();
    let c = Chart { title: "Hydrostatic tank: settling", x_label: "time (s)", y_label: "m/s, %", log_x: false, log_y: true, hline: None };
    chart::save(&out.join("hydrostatic_time.png"), &c, &time_series)?;
    let held = |t: &Tank| t.walls.iter().filter(|(_, r, goal)| within(*r, *goal) == Some(true)).count();
    let judged = |t: &Tank| t.walls.iter().filter(|w| w.2.is_some()).count();
    let pass = tanks
        .iter()
        .filter(|t| t.1 == default)
        .all(|(d, _, t)| held(t) == judged(t) && (*d == "2D box" || ((t.gain - 1.0).abs() < 0.05 && t.last.avg_density_error <= 0.001)));
    let worst = |t: &Tank| {
        let w = t.walls.iter().filter(|w| w.2.is_some()).max_by(|a, b| (a.1 - 1.0).abs().total_cmp(&(b.1 - 1.0).abs()));
        w.map(|(q, r, _)| format!("worst: {q} {r:.3}")).unwrap_or_default()
    };
    let line: Vec<String> = tanks
        .iter()
        .map(|(d, m, t)| {
            let fit = if *d == "2D box" {
                String::new()
            } else {
                format!(
                    "interior pressure {:.3} rho0 g depth, density error {:.3} %, largest speed {:.3} m/s at {t_end} s, ",
                    t.gain,
                    100.0 * t.last.avg_density_error,
                    t.last.max_speed
                )
            };
            format!("{d} {m}: {fit}walls {} of {} within goal ({})", held(t), judged(t), worst(t))
        })
        .collect();
    Ok(Verdict { case: "hydrostatic", pass, line: format!("verdict on {default}; {}", line.join("; ")) })
}
