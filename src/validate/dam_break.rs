//! `dam_break`: the surge front and residual column against Martin & Moyce 1952.

use super::*;

/// The wall friction (m^2/s) of the dam-break runs with friction, a model parameter, not
/// water's: from a sweep at a/40 (VALIDATION.md), where the front error falls from 0.31 a
/// (slip) to 0.16 a at 0.01 and little further above it (0.15 at 0.03, 0.14 at 0.1).
const DAM_BREAK_FRICTION: f32 = 0.01;

/// Martin & Moyce in 2D at three (quick: two) resolutions, with slip walls and with wall
/// friction, and in the 3D slab beside them: the front and residual-column curves, their
/// errors, the convergence order of each 2D front error against spacing (a least-squares
/// slope of log error on log spacing), and the cost of each run per simulated second (2D
/// against the 3D slab at equal spacing). The verdict: the finest 2D run with friction
/// within a quarter of a column width (RMS) of the experiment's front.
pub(super) fn dam_break(out: &Path, quick: bool, sweep: Option<&SweepWith>) -> Result<Verdict, CliError> {
    let (plane, slab): (&[f32], &[f32]) = if quick { (&[0.04, 0.02], &[0.04]) } else { (&[0.02, 0.01, 0.005], &[0.04, 0.02, 0.0133]) };
    let models = [("dam_break_mm_2d", plane, 0.0), ("dam_break_mm_2d", plane, DAM_BREAK_FRICTION), ("dam_break_mm", slab, 0.0)];
    let mut setups = Vec::new();
    for (scene, spacings, friction) in models {
        for &s in spacings {
            setups.push(v::DamBreakSetup::new(scene, s, 4.2, &[("domain.friction", friction.to_string())])?);
        }
    }
    let measured = match sweep {
        Some(with) => runs_by_sweep(out, &setups, with)?,
        None => setups.iter().map(|s| s.simulate(Exec::Rayon)).collect::<Result<Vec<_>, _>>()?,
    };
    let mut runs = Vec::new();
    let mut csv = String::from("scene,friction,spacing,particles,T,Z,tau,H\n");
    let mut table = String::from("scene,friction,spacing,particles,front_rms_error,front_max_error,points,height_rms_error,wall_s,sim_s\n");
    for run in measured {
        let (scene, s, friction) = (run.scene, run.spacing, run.friction);
        for (f, h) in run.front.iter().zip(&run.height) {
            let _ = writeln!(csv, "{scene},{friction},{s},{},{:.4},{:.4},{:.4},{:.4}", run.particles, f.0, f.1, h.0, h.1);
        }
        let (rms, max, n) = front_error(&run);
        let (hrms, _, _) = curve_error(&run.height, &parse_xy(v::RESIDUAL_HEIGHT));
        let _ =
            writeln!(table, "{scene},{friction},{s},{},{rms:.4},{max:.4},{n},{hrms:.4},{:.2},{:.3}", run.particles, run.wall_s, run.sim_s);
        runs.push((run, rms, hrms));
    }
    write_file(&out.join("dam_break.csv"), &csv)?;
    write_file(&out.join("dam_break_error.csv"), &table)?;
    save_charts(out, &runs)?;
    let errors: Vec<String> = runs.iter().map(|(r, e, h)| format!("{}: front RMS {e:.3} a, height RMS {h:.3}", label(r))).collect();
    // Convergence of the 2D front errors: the slope of log(error) on log(spacing).
    let order = |friction: f32| {
        let pts: Vec<(f64, f64)> = runs
            .iter()
            .filter(|(r, _, _)| planar(r) && r.friction == friction)
            .map(|(r, e, _)| ((r.spacing as f64).ln(), e.ln()))
            .collect();
        slope(&pts)
    };
    // Cost per simulated second, 2D over the 3D slab (both slip) at the spacings both ran.
    let slip = |r: &&(v::DamBreakRun, f64, f64)| r.0.friction == 0.0;
    let cost: Vec<String> = runs
        .iter()
        .filter(|r| slip(r) && planar(&r.0))
        .filter_map(|(p, _, _)| {
            let s = runs.iter().find(|q| slip(q) && !planar(&q.0) && q.0.spacing == p.spacing)?;
            Some(format!("2D/3D cost at a/{:.0}: {:.3}", 0.4 / p.spacing, p.wall_s / s.0.wall_s))
        })
        .collect();
    let finest = runs.iter().rfind(|(r, _, _)| planar(r) && r.friction > 0.0).map_or(f64::NAN, |r| r.1);
    let line = format!(
        "{}; 2D front error order {:.2} (slip), {:.2} (friction); {}",
        errors.join("; "),
        order(0.0),
        order(DAM_BREAK_FRICTION),
        cost.join(", ")
    );
    let how = if sweep.is_some() { " (as iisph run processes on Dask)" } else { "" };
    Ok(Verdict { case: "dam_break", pass: finest < 0.25, line: format!("{line}{how}") })
}

/// The runs as one zipped sweep (`out/dam_break_sweep.toml`, its runs in
/// `out/dam_break_sweep/`): each `iisph run` takes its setup's overrides and writes the
/// same probes, read back from its probes.csv; its cost is the process's wall time
/// (start-up and set-up included). A run that fails fails the case.
fn runs_by_sweep(out: &Path, setups: &[v::DamBreakSetup], with: &SweepWith) -> Result<Vec<v::DamBreakRun>, CliError> {
    let until = setups[0].until;
    let keys: Vec<&str> = setups[0].overrides.iter().map(|(k, _)| k.as_str()).collect();
    let same = |s: &v::DamBreakSetup| s.until == until && s.overrides.iter().map(|(k, _)| k.as_str()).eq(keys.iter().copied());
    if !setups.iter().all(same) {
        return Err(CliError::Input("the dam-break runs differ in end time or overridden keys: they cannot be one zipped sweep".into()));
    }
    let list = |f: &dyn Fn(&v::DamBreakSetup) -> String| setups.iter().map(f).collect::<Vec<_>>().join(", ");
    let mut toml = format!(
        "# Written by iisph validate --cases dam-break --sweep: its runs, zipped.\nuntil = {until}\ncombine = \"zip\"\nbackend = \"rayon\"\n\n[[axis]]\nkey = \"scene\"\nvalues = [{}]\n",
        list(&|s| format!("\"{}\"", s.scene))
    );
    for (i, key) in keys.iter().enumerate() {
        let _ = write!(toml, "\n[[axis]]\nkey = \"{key}\"\nvalues = [{}]\n", list(&|s| s.overrides[i].1.clone()));
    }
    let file = out.join("dam_break_sweep.toml");
    write_file(&file, &toml)?;
    let dir = out.join("dam_break_sweep");
    let args = crate::sweep::SweepArgs { file, out: dir.clone(), scheduler: with.scheduler.clone(), workers: with.workers, retries: None };
    crate::sweep::sweep(args)?;
    let rows = sweep_rows(&dir, setups.len())?;
    setups
        .iter()
        .zip(&rows)
        .map(|(setup, r)| {
            let num = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
            let probes = Path::new(r["out"].as_str().unwrap_or_default()).join("probes.csv");
            let samples = read_probes(&probes)?;
            let run = v::ProbeRun { particles: num("fluid_particles") as usize, samples, wall_s: num("wall_s") };
            Ok(setup.run(run))
        })
        .collect()
}

/// Whether a dam-break run is one of the 2D column's.
fn planar(r: &v::DamBreakRun) -> bool {
    r.scene.ends_with("_2d")
}

/// A run's name in the charts and the verdict line.
fn label(r: &v::DamBreakRun) -> String {
    let d = if planar(r) { "2D" } else { "3D slab" };
    let walls = if r.friction > 0.0 { format!(", friction {}", r.friction) } else { String::new() };
    format!("{d}{walls}, a/{:.0} ({} particles)", 0.4 / r.spacing, r.particles)
}

/// The front and residual-column charts against the experiment, and cost against each
/// error (one point per run, a series per model), of `runs` (each with its front and
/// height RMS errors).
fn save_charts(out: &Path, runs: &[(v::DamBreakRun, f64, f64)]) -> Result<(), CliError> {
    let mut series = vec![
        Series::points("Martin & Moyce 1952, tables", parse_xy(v::FRONT_TABLES)),
        Series::points("Martin & Moyce 1952, Fig. 3", parse_xy(v::FRONT_FIGURE)),
    ];
    series.extend(runs.iter().map(|(r, _, _)| Series::line(label(r), r.front.clone())));
    let c = Chart {
        title: "Dam break: surge front",
        x_label: "T = t sqrt(2g/a)",
        y_label: "Z = x / a",
        log_x: false,
        log_y: false,
        hline: None,
    };
    chart::save(&out.join("dam_break_front.png"), &c, &series)?;
    let mut series = vec![Series::points("Martin & Moyce 1952", parse_xy(v::RESIDUAL_HEIGHT))];
    series.extend(runs.iter().map(|(r, _, _)| Series::line(label(r), r.height.clone())));
    let c = Chart {
        title: "Dam break: residual column height",
        x_label: "tau = t sqrt(g/a)",
        y_label: "H = h / 2a",
        log_x: false,
        log_y: false,
        hline: None,
    };
    chart::save(&out.join("dam_break_height.png"), &c, &series)?;
    // Cost against accuracy with the probes' errors as the accuracy: one point per run,
    // wall seconds per simulated second against the front's (then the residual column's)
    // RMS error, a series per model.
    let charts = [
        ("dam_break_cost.png", "Dam break: cost against the front's error (rayon, 2 cores)", "front RMS error (Z = x / a)"),
        (
            "dam_break_cost_level.png",
            "Dam break: cost against the residual column's error (rayon, 2 cores)",
            "residual height RMS error (H = h / 2a)",
        ),
    ];
    for (k, (file, title, y_label)) in charts.into_iter().enumerate() {
        let cost_series: Vec<Series> = ["2D, slip walls", "2D, friction", "3D slab, slip walls"]
            .iter()
            .enumerate()
            .map(|(m, name)| {
                let pick = |r: &v::DamBreakRun| match m {
                    0 => planar(r) && r.friction == 0.0,
                    1 => planar(r) && r.friction > 0.0,
                    _ => !planar(r),
                };
                let pts =
                    runs.iter().filter(|(r, _, _)| pick(r)).map(|(r, e, h)| (r.wall_s / r.sim_s, if k == 0 { *e } else { *h })).collect();
                Series::points(*name, pts)
            })
            .collect();
        let c = Chart { title, x_label: "wall seconds per simulated second", y_label, log_x: true, log_y: false, hline: None };
        chart::save(&out.join(file), &c, &cost_series)?;
    }
    Ok(())
}

/// The least-squares slope of y on x (NaN for fewer than two points).
fn slope(p: &[(f64, f64)]) -> f64 {
    let n = p.len() as f64;
    let (mx, my) = (p.iter().map(|q| q.0).sum::<f64>() / n, p.iter().map(|q| q.1).sum::<f64>() / n);
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    if p.len() < 2 || sxx == 0.0 {
        f64::NAN
    } else {
        sxy / sxx
    }
}
