//! `wall_pressure`: a dam break's wall loads against Buchner 2002 and three numerical
//! references, every boundary model.

use super::*;

/// The measures of a wall-pressure curve (T, P): the impact time (P first above 0.1), the
/// raw peak and the filtered peak over T 2 to 4 (after a centred moving average over 0.1
/// of T, about 25 ms: an incompressible solver's spike scales with 1/dt, its filtered peak
/// and impulse do not), the impulse (the integral of P over T from the impact to 0.5
/// later), and the plateau (the time-weighted mean over T 3.3 to 4.7).
#[derive(Clone, Copy, Debug)]
struct Loads {
    impact: f64,
    peak: f64,
    filtered_peak: f64,
    impulse: f64,
    plateau: f64,
}

/// A numerical reference curve: its sensor, its source, and (T, P).
type Reference = (&'static str, &'static str, Vec<(f64, f64)>);

/// The integral of a curve over [a, b] by trapezoids between its points (repeated T adds
/// nothing), and the width covered.
fn integral(c: &[(f64, f64)], a: f64, b: f64) -> (f64, f64) {
    let (mut sum, mut width) = (0.0, 0.0);
    for w in c.windows(2) {
        let (p, q) = (w[0], w[1]);
        if p.0 >= a && q.0 <= b && q.0 > p.0 {
            sum += 0.5 * (p.1 + q.1) * (q.0 - p.0);
            width += q.0 - p.0;
        }
    }
    (sum, width)
}

/// A curve's centred moving mean over 0.1 of T (the filter of [`Loads::filtered_peak`]).
fn smoothed(c: &[(f64, f64)]) -> Vec<(f64, f64)> {
    c.iter()
        .map(|p| {
            let (sum, width) = integral(c, p.0 - 0.05, p.0 + 0.05);
            (p.0, if width > 0.0 { sum / width } else { p.1 })
        })
        .collect()
}

fn loads(c: &[(f64, f64)]) -> Loads {
    let impact = c.iter().find(|p| p.1 > 0.1).map_or(f64::NAN, |p| p.0);
    let window = |lo: f64, hi: f64| c.iter().filter(move |p| (lo..=hi).contains(&p.0));
    let peak = window(2.0, 4.0).map(|p| p.1).fold(f64::NAN, f64::max);
    let filtered_peak = smoothed(c).into_iter().filter(|p| (2.0..=4.0).contains(&p.0)).map(|p| p.1).fold(f64::NAN, f64::max);
    let (plateau, width) = integral(c, 3.3, 4.7);
    Loads { impact, peak, filtered_peak, impulse: integral(c, impact, impact + 0.5).0, plateau: plateau / width.max(1e-12) }
}

/// Each sensor's loads from a run's curves, in the order of [`BUCHNER_SENSORS`].
fn measure(curves: &[(&'static str, Vec<(f64, f64)>)]) -> Vec<(&'static str, Loads)> {
    curves.iter().map(|(c, curve)| (*c, loads(curve))).collect()
}

/// The loads of sensor `c` among `measured`.
fn loads_of(measured: &[(&str, Loads)], c: &str) -> Loads {
    measured.iter().find(|m| m.0 == c).map(|m| m.1).expect("a sensor of dam_break_pressure_2d")
}

/// What the verdict judges of one run: B1's impact, filtered peak and plateau, and the
/// plateaus of P1, P2 and P4.
fn judged(measured: &[(&str, Loads)]) -> [f64; 6] {
    let (b1, plateau) = (loads_of(measured, "B1"), |c: &str| loads_of(measured, c).plateau);
    [b1.impact, b1.filtered_peak, b1.plateau, plateau("P1"), plateau("P2"), plateau("P4")]
}

/// The wall sensors of `dam_break_pressure_2d` and the heights of their centres, m.
const BUCHNER_SENSORS: [(&str, f64); 5] = [("P1", 0.006), ("P2", 0.03), ("P3", 0.06), ("P4", 0.16), ("B1", 0.12)];

/// What one run of [`buchner_run`] gives: each sensor's curve (T, P).
struct BuchnerRun {
    particles: usize,
    wall_s: f64,
    curves: Vec<(&'static str, Vec<(f64, f64)>)>,
}

/// The gravity nudges (units in the last place, [`iisph_core::validation::nudge_gravity`])
/// of the default model's runs at the finest resolution, whose mean the verdict reads. A
/// single run is not a measurement: at H/160, 2 ulps (two parts in ten million) move B1's
/// impact by 0.05 T (mirrored) and 0.07 T (extrapolated), against a goal of 0.12 T
/// (VALIDATION.md section 1b).
const MEMBERS: [i32; 3] = [0, 2, -2];

/// `dam_break_pressure_2d` at `spacing` (time step spacing / 20) with `model` and gravity
/// nudged by `ulps`, to T = 6.45; appends its samples to `csv` (P of every sensor and the
/// far wall's force, N/m).
fn buchner_run(model: &str, spacing: f32, ulps: i32, csv: &mut String) -> Result<BuchnerRun, CliError> {
    let (h, g) = (0.6f64, 9.81f64);
    let (t_scale, p_scale) = ((g / h).sqrt(), 1000.0 * g * h);
    let o = [
        ("simulation.spacing", spacing.to_string()),
        ("simulation.time_step", (spacing / 20.0).to_string()),
        ("solver.boundary_pressure", model.to_string()),
    ];
    let mut scene = load("dam_break_pressure_2d", &o)?;
    v::nudge_gravity(&mut scene, ulps);
    let names: Vec<String> = iisph_core::probes::Probes::new(&scene).names().to_vec();
    let column = |n: &str| names.iter().position(|c| c == n).expect("a probe of dam_break_pressure_2d");
    let v::ProbeRun { particles, samples, wall_s } = v::probe_run(scene, 6.45 / t_scale, Exec::Rayon)?;
    let force = column("wall_pressure_x");
    for (t, v) in &samples {
        let p: Vec<String> = BUCHNER_SENSORS.iter().map(|c| format!("{:.4}", v[column(c.0)] / p_scale)).collect();
        let _ = writeln!(csv, "{model},{spacing},{particles},{:.4},{},{:.2}", t * t_scale, p.join(","), v[force]);
    }
    let curves =
        BUCHNER_SENSORS.iter().map(|c| (c.0, samples.iter().map(|(t, v)| (t * t_scale, v[column(c.0)] / p_scale)).collect())).collect();
    Ok(BuchnerRun { particles, wall_s, curves })
}

/// One row of `wall_pressure_loads.csv`.
fn load_row(table: &mut String, series: &str, sensor: &str, l: Loads) {
    let height = BUCHNER_SENSORS.iter().find(|h| h.0 == sensor).map_or(f64::NAN, |h| h.1);
    let _ = writeln!(
        table,
        "{series},{sensor},{height},{:.3},{:.3},{:.3},{:.4},{:.4}",
        l.impact, l.peak, l.filtered_peak, l.impulse, l.plateau
    );
}

/// The three charts of [`wall_pressure`] (B1, P1, P4), each with its comparison series.
fn save_wall_charts(out: &Path, charts: &[Vec<Series>]) -> Result<(), CliError> {
    for (series, (file, title)) in charts.iter().zip([
        ("wall_pressure_B1.png", "Wall pressure at 0.12 m (B1) against Buchner's P1 (ours: mean over 0.1 T)"),
        ("wall_pressure_P1.png", "Wall pressure at 0.006 m (P1) against references (ours: mean over 0.1 T)"),
        ("wall_pressure_P4.png", "Wall pressure at 0.16 m (P4): references, experiment (ours: mean over 0.1 T)"),
    ]) {
        let c = Chart { title, x_label: "T = t sqrt(g/H)", y_label: "P = p / (rho0 g H)", log_x: false, log_y: false, hline: None };
        chart::save(&out.join(file), &c, series)?;
    }
    Ok(())
}

/// Buchner 2002's dam break (`dam_break_pressure_2d`: H = 0.6 m, a column 2H long in a
/// tank 5.366H long) at H/40 and H/80 (and H/160 with the default boundary model), with
/// each boundary model, its sensors on the far wall against what they compare with: B1
/// (0.12 m) against Buchner's measured P1, P1, P2 and P4 (0.006, 0.030, 0.160 m) against
/// three numerical references at H/400 (De Courcy et al. 2024's delta-SPH, TrixiParticles'
/// WCSPH and EDAC), and P4 against the measured P1 as well, where TrixiParticles' older
/// setup placed it (said, not judged: the references there read a third less than the
/// experiment). The verdict, on the default model at the finest resolution: B1's impact
/// within 5 % of the experiment's, its filtered first peak within 25 % and its plateau
/// within 10 %; the plateau of P1, P2 and P4 each within 10 % of the references' mean;
/// each the mean of the [`MEMBERS`] runs (the first is the one charted and in the CSV).
pub(super) fn wall_pressure(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let default = iisph_core::BoundaryPressure::default().name();
    let experiment = parse_xy(v::WALL_PRESSURE_P1);
    // (sensor, source, curve) of each numerical reference.
    let references: Vec<Reference> = v::WALL_PRESSURE_REFERENCES.iter().map(|(s, n, c)| (*s, *n, parse_xy(c))).collect();
    let mut csv = String::from("boundary_pressure,spacing,particles,T,P1,P2,P3,P4,B1,wall_force_x\n");
    let mut table = String::from("series,sensor,height_m,impact_T,peak,filtered_peak,impulse,plateau\n");
    let mut row = |series: &str, sensor: &str, l: Loads| load_row(&mut table, series, sensor, l);
    let exp = loads(&experiment);
    row("Buchner 2002 (experiment)", "B1", exp);
    for (sensor, name, c) in &references {
        row(name, sensor, loads(c));
    }
    let reference_plateau = |sensor: &str| -> f64 {
        let p: Vec<f64> = references.iter().filter(|r| r.0 == sensor).map(|r| loads(&r.2).plateau).collect();
        p.iter().sum::<f64>() / p.len() as f64
    };
    let refs = |sensor: &str| references.iter().filter(|r| r.0 == sensor).map(|r| Series::line(r.1, r.2.clone())).collect::<Vec<_>>();
    let mut charts = vec![vec![Series::points("Buchner 2002, P1 (Marrone et al. 2011)", experiment.clone())], refs("P1"), refs("P4")];
    charts[2].push(Series::points("Buchner 2002, P1 (placed at 0.16 m)", experiment.clone()));
    let mut lines = vec![format!(
        "experiment (B1, 0.12 m): impact T {:.2}, filtered peak {:.2}, plateau {:.2}; references' plateau P1 {:.2}, P2 {:.2}, P4 {:.2}",
        exp.impact,
        exp.filtered_peak,
        exp.plateau,
        reference_plateau("P1"),
        reference_plateau("P2"),
        reference_plateau("P4")
    )];
    let mut finest = None;
    for model in ["mirrored", "solved", "extrapolated"] {
        let spacings: &[f32] = match (quick, model == default) {
            (true, _) => &[0.015],
            (false, true) => &[0.015, 0.0075, 0.00375],
            (false, false) => &[0.015, 0.0075],
        };
        for (k, &s) in spacings.iter().enumerate() {
            let BuchnerRun { particles: n, wall_s: wall, curves } = buchner_run(model, s, 0, &mut csv)?;
            let curve = |c: &str| curves.iter().find(|k| k.0 == c).map(|k| k.1.clone()).expect("a sensor of dam_break_pressure_2d");
            let series = format!("IISPH 2D {model}, H/{:.0}", 0.6 / s);
            let measured = measure(&curves);
            for (c, l) in &measured {
                row(&series, c, *l);
            }
            let b1 = loads_of(&measured, "B1");
            let [.., p1, p2, p4] = judged(&measured);
            lines.push(format!(
                "{model} H/{:.0} ({n} particles, {wall:.0} s): B1 impact T {:.2}, filtered peak {:.2} (raw {:.2}), plateau {:.2}; \
                 plateau P1 {p1:.2}, P2 {p2:.2}, P4 {p4:.2}",
                0.6 / s,
                b1.impact,
                b1.filtered_peak,
                b1.peak,
                b1.plateau,
            ));
            for (chart, sensor) in charts.iter_mut().zip(["B1", "P1", "P4"]) {
                chart.push(Series::line(format!("{series}, {sensor}"), smoothed(&curve(sensor))));
            }
            if model == default && k + 1 == spacings.len() {
                let mut runs = vec![judged(&measured)];
                for &ulps in &MEMBERS[1..] {
                    let member = measure(&buchner_run(model, s, ulps, &mut String::new())?.curves);
                    for c in ["B1", "P1", "P2", "P4"] {
                        row(&format!("{series}, gravity {ulps:+} ulps"), c, loads_of(&member, c));
                    }
                    runs.push(judged(&member));
                }
                let mean: Vec<f64> = (0..6).map(|q| runs.iter().map(|r| r[q]).sum::<f64>() / runs.len() as f64).collect();
                let range = |q: usize| {
                    let (lo, hi) = runs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(r[q]), hi.max(r[q])));
                    format!("{:.2} ({lo:.2}-{hi:.2})", mean[q])
                };
                lines.push(format!(
                    "{model} H/{:.0}, mean of {} runs (gravity {MEMBERS:?} ulps): B1 impact T {}, filtered peak {}, plateau {}; \
                     plateau P1 {}, P2 {}, P4 {}",
                    0.6 / s,
                    runs.len(),
                    range(0),
                    range(1),
                    range(2),
                    range(3),
                    range(4),
                    range(5)
                ));
                finest = Some(mean);
            }
        }
    }
    write_file(&out.join("wall_pressure.csv"), &csv)?;
    write_file(&out.join("wall_pressure_loads.csv"), &table)?;
    save_wall_charts(out, &charts)?;
    let m = finest.expect("the default model ran");
    let (p1, p2, p4) = (m[3], m[4], m[5]);
    let within = |a: f64, b: f64, tol: f64| (a / b - 1.0).abs() <= tol;
    let pass = within(m[0], exp.impact, 0.05)
        && within(m[1], exp.filtered_peak, 0.25)
        && within(m[2], exp.plateau, 0.10)
        && within(p1, reference_plateau("P1"), 0.10)
        && within(p2, reference_plateau("P2"), 0.10)
        && within(p4, reference_plateau("P4"), 0.10);
    Ok(Verdict { case: "wall_pressure", pass, line: format!("verdict on {default}, finest; {}", lines.join("; ")) })
}
