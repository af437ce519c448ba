//! `pareto`: cost per simulated second against accuracy over eta and the time step, run in
//! this process or (`--sweep`) as `iisph run` processes on Dask through `iisph sweep`.

use super::*;

/// One configuration of the study.
struct Config {
    /// `iisph` or `wcsph`.
    method: &'static str,
    /// Its backend's name in the table and chart: rayon, rayon adaptive, gpu.
    name: &'static str,
    backend: Backend,
    adaptive: bool,
    dt: f64,
    /// IISPH's eta; None for WCSPH.
    eta: Option<f64>,
}

impl Config {
    /// Its scene's overrides of breaking_dam.
    fn overrides(&self) -> Vec<(&'static str, String)> {
        let mut o = vec![("simulation.scale", "0.55".to_string()), ("simulation.time_step", self.dt.to_string())];
        match self.eta {
            Some(eta) => o.extend([
                ("solver.eta", eta.to_string()),
                ("solver.max_iterations", "200".into()),
                ("simulation.adaptive_time_step", self.adaptive.to_string()),
            ]),
            None => o.push(("solver.method", "wcsph".into())),
        }
        o
    }

    fn label(&self) -> String {
        match (self.eta, self.adaptive) {
            (None, _) => format!("WCSPH {} dt {:.1} ms", self.name, self.dt * 1e3),
            (Some(_), true) => format!("IISPH {} (CFL 0.2, <= 10 ms)", self.name),
            (Some(_), false) => format!("IISPH {} dt {:.1} ms", self.name, self.dt * 1e3),
        }
    }
}

/// The study's configurations: IISPH over five tolerances on rayon at fixed steps (one in
/// `quick`, three otherwise) and adaptive, on the GPU at the thesis's 3.5 ms where there is
/// an adapter (lavapipe, slow, runs that one only); WCSPH at two steps.
fn configs(quick: bool, gpu: bool) -> Vec<Config> {
    let etas = [0.01, 0.003, 0.001, 0.0003, 0.0001];
    let dts = if quick { vec![0.0035] } else { vec![0.002, 0.0035, 0.005] };
    // (name, backend, adaptive); seq costs what rayon does times the core count and
    // reaches the same accuracy bit for bit, so it is left out.
    let mut backends = vec![("rayon", Backend::Rayon, false), ("rayon adaptive", Backend::Rayon, true)];
    if gpu {
        backends.push(("gpu", Backend::Gpu, false));
    }
    let mut out = Vec::new();
    for (name, backend, adaptive) in backends {
        // The adaptive step starts at, and never exceeds, 10 ms.
        let dts = if adaptive {
            vec![0.01]
        } else if name == "gpu" {
            vec![0.0035]
        } else {
            dts.clone()
        };
        for dt in dts {
            out.extend(etas.iter().map(|&eta| Config { method: "iisph", name, backend, adaptive, dt, eta: Some(eta) }));
        }
    }
    out.extend([0.0002, 0.0003].map(|dt| Config {
        method: "wcsph",
        name: "rayon",
        backend: Backend::Rayon,
        adaptive: false,
        dt,
        eta: None,
    }));
    out
}

pub(super) fn pareto(out: &Path, quick: bool, sweep: Option<&SweepWith>) -> Result<Verdict, CliError> {
    let sim_time = if quick { 0.3 } else { 0.5 };
    let configs = configs(quick, GpuContext::new().is_ok());
    let trials = match sweep {
        Some(with) => trials_by_sweep(out, &configs, sim_time, with)?,
        None => configs.iter().map(|c| trial(load("breaking_dam", &c.overrides())?, c.backend, sim_time)).collect::<Result<Vec<_>, _>>()?,
    };
    let mut csv = String::from("solver,backend,eta,time_step,stable,cost_s_per_sim_s,avg_density_error,mean_iterations,front_rms_error\n");
    let mut points: Vec<Point> = Vec::new();
    let mut iters: Vec<Series> = Vec::new();
    for (c, t) in configs.iter().zip(&trials) {
        // The front against Martin & Moyce for the thesis's step on rayon (in-process only).
        let front = if sweep.is_none() && c.name == "rayon" && c.dt == 0.0035 && c.eta.is_some() {
            let run = dam_break_run("dam_break_mm", 0.04, 3.4, Exec::Rayon, &[("solver.eta", c.eta.unwrap_or_default().to_string())])?;
            front_error(&run).0
        } else {
            f64::NAN
        };
        let cost = t.wall_s / sim_time;
        let eta = c.eta.map_or(String::new(), |e| e.to_string());
        let _ = writeln!(
            csv,
            "{},{},{eta},{},{},{cost:.4},{:.5e},{:.2},{front:.4}",
            c.method, c.name, c.dt, t.stable, t.worst_avg, t.mean_iterations
        );
        if t.stable {
            points.push(Point { label: c.label(), eta: c.eta, cost, error: t.worst_avg as f64 * 100.0 });
            if let Some(eta) = c.eta {
                let series = if c.adaptive { c.name.to_string() } else { format!("{}, dt {:.1} ms", c.name, c.dt * 1e3) };
                match iters.iter_mut().find(|s| s.name == series) {
                    Some(s) => s.points.push((eta * 100.0, t.mean_iterations)),
                    None => iters.push(Series::line(series, vec![(eta * 100.0, t.mean_iterations)])),
                }
            }
        }
    }
    write_file(&out.join("pareto.csv"), &csv)?;
    let on_front = save_charts(out, &points, iters)?;
    let (pass, line) = pareto_verdict(&points, on_front);
    let how = if sweep.is_some() { " (as iisph run processes on Dask)" } else { "" };
    Ok(Verdict { case: "pareto", pass, line: format!("{line}{how}") })
}

/// The configurations as one zipped sweep (`out/pareto_sweep.toml`, results in
/// `out/pareto_sweep/`): each a `iisph run` of `sim_time` s, stable where it exits 0 (the
/// run's own step checks, not `trial`'s), its cost the process's wall time (start-up and
/// set-up included).
fn trials_by_sweep(out: &Path, configs: &[Config], sim_time: f64, with: &SweepWith) -> Result<Vec<Trial>, CliError> {
    let list = |f: fn(&Config) -> String| configs.iter().map(f).collect::<Vec<_>>().join(", ");
    let mut toml = format!(
        "# Written by iisph validate --cases pareto --sweep: its configurations, zipped.\nscene = \"breaking_dam\"\nuntil = {sim_time}\ncombine = \"zip\"\nset = {{ \"simulation.scale\" = 0.55, \"solver.max_iterations\" = 200 }}\n"
    );
    type Column = fn(&Config) -> String;
    let axes: [(&str, Column); 5] = [
        ("backend", |c| format!("\"{}\"", if c.backend == Backend::Gpu { "gpu" } else { "rayon" })),
        ("solver.method", |c| format!("\"{}\"", c.method)),
        ("solver.eta", |c| c.eta.unwrap_or(0.001).to_string()),
        ("simulation.time_step", |c| c.dt.to_string()),
        ("simulation.adaptive_time_step", |c| c.adaptive.to_string()),
    ];
    for (key, f) in axes {
        let _ = write!(toml, "\n[[axis]]\nkey = \"{key}\"\nvalues = [{}]\n", list(f));
    }
    let file = out.join("pareto_sweep.toml");
    write_file(&file, &toml)?;
    let dir = out.join("pareto_sweep");
    let args = crate::sweep::SweepArgs { file, out: dir.clone(), scheduler: with.scheduler.clone(), workers: with.workers, retries: None };
    match crate::sweep::sweep(args) {
        // Unstable configurations are runs that fail: part of the study.
        Ok(()) | Err(CliError::Quiet(1)) => {}
        Err(e) => return Err(e),
    }
    Ok(sweep_rows(&dir, configs.len())?
        .iter()
        .map(|r| {
            let num = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
            let stable = r["status"] == "ok";
            Trial {
                stable,
                worst_avg: num("worst_avg_density_error") as f32,
                mean_iterations: num("iterations_per_step"),
                wall_s: num("wall_s") * sim_time / num("sim_time_s").max(1e-9),
                why: r["error"].as_str().unwrap_or_default().to_string(),
            }
        })
        .collect())
}

/// The cost-accuracy chart of `points`, a series per configuration with the Pareto front
/// (no other point both cheaper and more accurate) drawn through them, and the iterations
/// against eta; returns how many points are on the front.
fn save_charts(out: &Path, points: &[Point], iters: Vec<Series>) -> Result<usize, CliError> {
    // The Pareto front: no other point is both cheaper and more accurate.
    let mut front: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| !points.iter().any(|q| q.cost <= p.cost && q.error <= p.error && (q.cost < p.cost || q.error < p.error)))
        .map(|p| (p.cost, p.error))
        .collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut groups: Vec<Series> = Vec::new();
    for p in points {
        match groups.iter_mut().find(|s| s.name == p.label) {
            Some(s) => s.points.push((p.cost, p.error)),
            None => groups.push(Series::points(p.label.clone(), vec![(p.cost, p.error)])),
        }
    }
    groups.push(Series::line("Pareto front", front.clone()));
    let c = Chart {
        title: "Cost against accuracy (breaking_dam, about 3 700 particles)",
        x_label: "wall-clock s per simulated s",
        y_label: "worst average density error (%)",
        log_x: true,
        log_y: true,
        hline: None,
    };
    chart::save(&out.join("pareto.png"), &c, &groups)?;
    let c = Chart {
        title: "Pressure iterations against eta",
        x_label: "eta (%)",
        y_label: "mean iterations per step",
        log_x: true,
        log_y: true,
        hline: None,
    };
    chart::save(&out.join("iterations_eta.png"), &c, &iters)?;
    Ok(front.len())
}

/// One stable configuration of the cost-accuracy sweep.
struct Point {
    /// Its group in the chart (solver, backend, time step).
    label: String,
    /// IISPH's target density error (a fraction); None for WCSPH.
    eta: Option<f64>,
    /// Wall-clock seconds per simulated second.
    cost: f64,
    /// Worst measured average density error, %.
    error: f64,
}

/// The cost-accuracy verdict: IISPH must buy WCSPH's accuracy for less. The IISPH
/// configuration judged is the cheapest one that holds its own eta (measured worst average
/// density error at most eta) and is at least as accurate as the most accurate stable WCSPH
/// configuration; it must cost no more than the cheapest stable WCSPH configuration.
/// It then dominates every WCSPH point, so the Pareto front is IISPH's. No stable WCSPH
/// configuration, or no such IISPH one, fails.
fn pareto_verdict(points: &[Point], on_front: usize) -> (bool, String) {
    let head = format!("{} configurations, {on_front} on the Pareto front", points.len());
    let wcsph: Vec<&Point> = points.iter().filter(|p| p.eta.is_none()).collect();
    let Some(w_cheap) = cheapest(wcsph.iter().copied()) else {
        return (false, format!("{head}; no stable WCSPH configuration to compare with"));
    };
    let w_best = wcsph.iter().map(|p| p.error).fold(f64::INFINITY, f64::min);
    let holds = |p: &&Point| p.eta.is_some_and(|eta| p.error <= 100.0 * eta) && p.error <= w_best;
    let Some(best) = cheapest(points.iter().filter(holds)) else {
        return (false, format!("{head}; no IISPH configuration holds its eta at WCSPH's best accuracy ({w_best:.3} %) or better"));
    };
    let eta = (best.eta.unwrap_or(f64::NAN) * 1e8).round() / 1e6;
    (
        best.cost <= w_cheap.cost,
        format!(
            "{head}; cheapest IISPH holding its eta at WCSPH's best accuracy ({w_best:.3} %) or better: {}, eta {eta} %, \
             {:.3} % at {:.2} s/s, {:.1}x cheaper than the cheapest WCSPH ({}, {:.3} % at {:.2} s/s; must be at least 1x)",
            best.label,
            best.error,
            best.cost,
            w_cheap.cost / best.cost,
            w_cheap.label,
            w_cheap.error,
            w_cheap.cost
        ),
    )
}

fn cheapest<'a>(points: impl Iterator<Item = &'a Point>) -> Option<&'a Point> {
    points.min_by(|a, b| a.cost.total_cmp(&b.cost))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(label: &str, eta: Option<f64>, cost: f64, error: f64) -> Point {
        Point { label: label.into(), eta, cost, error }
    }

    /// The old verdict passed whenever any configuration was stable.
    #[test]
    fn pareto_verdict_needs_iisph_cheaper_at_wcsph_accuracy() {
        let w = [point("WCSPH rayon dt 0.3 ms", None, 25.7, 0.159), point("WCSPH rayon dt 0.2 ms", None, 49.6, 0.156)];
        let mut pts = vec![
            point("IISPH rayon adaptive", Some(0.01), 1.83, 0.77),
            point("IISPH rayon adaptive", Some(0.001), 2.62, 0.098),
            point("IISPH rayon dt 3.5 ms", Some(0.0001), 26.2, 0.022),
        ];
        pts.extend(w);
        let (ok, line) = pareto_verdict(&pts, 3);
        assert!(ok, "{line}");
        assert!(line.contains("IISPH rayon adaptive, eta 0.1 %, 0.098 % at 2.62 s/s, 9.8x cheaper"), "{line}");
        // The accurate IISPH runs slower than WCSPH: fail.
        pts[1].cost = 30.0;
        let (ok, line) = pareto_verdict(&pts, 3);
        assert!(!ok, "{line}");
        // IISPH misses its eta (0.022 % > 0.01 %) and the one that held it is gone: fail.
        pts.remove(1);
        assert!(!pareto_verdict(&pts, 3).0);
        // No stable WCSPH: nothing to compare with.
        let only: Vec<Point> = vec![point("IISPH rayon adaptive", Some(0.001), 2.62, 0.098)];
        let (ok, line) = pareto_verdict(&only, 1);
        assert!(!ok && line.contains("no stable WCSPH"), "{line}");
    }
}
