//! `floating`: rigid bodies (`[obstacle.body]`) against Archimedes. A box 0.4 x 0.2 m of
//! half water's density floats in a 2D tank 1 m wide over 0.3 m of water, and a box of 1.2
//! times water's density sinks.

use super::*;

/// The tank of `tests/bodies.rs` with a box (`lo`, `hi`) of `density`, level gauges 0.15 m
/// from each wall, to `end` s, at `spacing`.
fn tank(density: f32, lo: [f32; 2], hi: [f32; 2], spacing: f32, end: f64) -> Result<Scene, CliError> {
    let text = format!(
        r#"
[simulation]
dimensions = 2
spacing = {spacing}
time_step = 0.002
adaptive_time_step = true
end_time = {end}
artificial_viscosity = 0.001

[domain]
min = [0.0, 0.0]
max = [1.0, 0.8]

[[fluid]]
min = [0.0, 0.0]
max = [1.0, 0.3]

[[obstacle]]
min = [{}, {}]
max = [{}, {}]
[obstacle.body]
density = {density}

[[probe]]
name = "left"
kind = "level"
position = [0.15, 0.0]

[[probe]]
name = "right"
kind = "level"
position = [0.85, 0.0]
"#,
        lo[0], lo[1], hi[0], hi[1]
    );
    Ok(Scene::from_toml("floating", &text, &[])?)
}

/// The floating box at H/30 (`--quick`: 0.01 m, a draft of 10 spacings) or H/60 (0.005 m),
/// 6 s on rayon, sampled every 10 ms: the draft is the mean level (the two gauges) less
/// the mean bottom over 2-6 s, through the heave's oscillation, against half the box's
/// height; and the sinking box's bottom after 4 s. The verdict: the draft within 3 % and
/// the dense box resting within 3 spacings of the floor.
pub(super) fn floating(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let spacing = if quick { 0.01 } else { 0.005 };
    let mut csv = String::from("case,t_s,centre_y_m,angle_deg,level_m\n");
    let mut series = Vec::new();
    // The floater.
    let scene = tank(500.0, [0.3, 0.3], [0.7, 0.5], spacing, 6.0)?;
    let probes = iisph_core::probes::Probes::new(&scene);
    let mut sim = Simulation::new(scene, Exec::Rayon)?;
    let (mut bottom, mut level, mut n, mut t) = (0.0, 0.0, 0.0, 0.0);
    let mut draft_series = Vec::new();
    while t < 6.0 - 1e-9 {
        t += 0.01;
        while sim.time() < t - 1e-12 {
            sim.step_until(t)?;
        }
        let b = sim.bodies()[0];
        let gauges = sim.sample_probes(&probes);
        let l = gauges.iter().sum::<f64>() / gauges.len() as f64;
        let y = b.centre.y as f64;
        let _ = writeln!(csv, "floating,{t:.3},{y:.5},{:.3},{l:.5}", b.rotation.to_axis_angle().1.to_degrees());
        draft_series.push((t, 1e3 * (l - (y - 0.1))));
        if t >= 2.0 {
            bottom += y - 0.1;
            level += l;
            n += 1.0;
        }
    }
    let draft = level / n - bottom / n;
    let float_ok = (draft / 0.1 - 1.0).abs() < 0.03;
    series.push(Series::line("draft, half density (mm)", draft_series));
    // The sinker: the small box of tests/bodies.rs at 1.2 x rho0.
    let scene = tank(1200.0, [0.4, 0.3], [0.6, 0.4], spacing, 4.0)?;
    let mut sim = Simulation::new(scene, Exec::Rayon)?;
    let mut t = 0.0;
    let mut sink_series = Vec::new();
    while t < 4.0 - 1e-9 {
        t += 0.01;
        while sim.time() < t - 1e-12 {
            sim.step_until(t)?;
        }
        let y = sim.bodies()[0].centre.y as f64;
        let _ = writeln!(csv, "sinking,{t:.3},{y:.5},,");
        sink_series.push((t, 1e3 * (y - 0.05)));
    }
    let rest = sim.bodies()[0].centre.y as f64 - 0.05;
    let sink_ok = rest < 3.0 * spacing as f64;
    series.push(Series::line("bottom above the floor, 1.2 x rho0 (mm)", sink_series));
    write_file(&out.join("floating.csv"), &csv)?;
    let c = Chart {
        title: "Rigid bodies: a floating and a sinking box",
        x_label: "t (s)",
        y_label: "mm",
        log_x: false,
        log_y: false,
        hline: Some((100.0, "half the floater's height")),
    };
    chart::save(&out.join("floating.png"), &c, &series)?;
    let line = format!(
        "H/{:.0}: half-density box's draft {:.4} m against 0.1 ({:+.2} %, within 3 %: {}); the 1.2 x rho0 box rests {:.1} spacings above the floor (within 3: {})",
        0.3 / spacing,
        draft,
        100.0 * (draft / 0.1 - 1.0),
        if float_ok { "yes" } else { "no" },
        rest / spacing as f64,
        if sink_ok { "yes" } else { "no" }
    );
    Ok(Verdict { case: "floating", pass: float_ok && sink_ok, line })
}
