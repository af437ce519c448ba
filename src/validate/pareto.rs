//! `pareto`: cost per simulated second against accuracy over eta and the time step.

use super::*;

pub(super) fn pareto(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let sim_time = if quick { 0.3 } else { 0.5 };
    let etas = [0.01, 0.003, 0.001, 0.0003, 0.0001];
    let dts = if quick { vec![0.0035] } else { vec![0.002, 0.0035, 0.005] };
    // (name, backend, adaptive step); seq costs what rayon does times the core count and
    // reaches the same accuracy bit for bit, so it is left out of the sweep.
    let mut backends = vec![("rayon", Backend::Rayon, false), ("rayon adaptive", Backend::Rayon, true)];
    if GpuContext::new().is_ok() {
        backends.push(("gpu", Backend::Gpu, false));
    }
    let mut csv = String::from("solver,backend,eta,time_step,stable,cost_s_per_sim_s,avg_density_error,mean_iterations,front_rms_error\n");
    let mut points: Vec<Point> = Vec::new();
    let mut iters = Vec::new();
    for (name, backend, adaptive) in &backends {
        // The adaptive step starts at, and never exceeds, 10 ms; the GPU (lavapipe, slow)
        // runs the thesis's 3.5 ms only.
        let dts: Vec<f64> = if *adaptive {
            vec![0.01]
        } else if *name == "gpu" {
            vec![0.0035]
        } else {
            dts.clone()
        };
        for &dt in &dts {
            let mut it_curve = Vec::new();
            for &eta in &etas {
                let scene = load(
                    "breaking_dam",
                    &[
                        ("simulation.scale", "0.55".into()),
                        ("solver.eta", eta.to_string()),
                        ("simulation.time_step", dt.to_string()),
                        ("solver.max_iterations", "200".into()),
                        ("simulation.adaptive_time_step", adaptive.to_string()),
                    ],
                )?;
                let t = trial(scene, *backend, sim_time)?;
                let front = if *name == "rayon" && dt == 0.0035 && !adaptive {
                    let run = dam_break_run("dam_break_mm", 0.04, 3.4, Exec::Rayon, &[("solver.eta", eta.to_string())])?;
                    front_error(&run).0
                } else {
                    f64::NAN
                };
                let cost = t.wall_s / sim_time;
                let _ =
                    writeln!(csv, "iisph,{name},{eta},{dt},{},{cost:.4},{:.5e},{:.2},{front:.4}", t.stable, t.worst_avg, t.mean_iterations);
                let label =
                    if *adaptive { format!("IISPH {name} (CFL 0.2, <= 10 ms)") } else { format!("IISPH {name} dt {:.1} ms", dt * 1e3) };
                if t.stable {
                    points.push(Point { label: label.clone(), eta: Some(eta), cost, error: t.worst_avg as f64 * 100.0 });
                    it_curve.push((eta * 100.0, t.mean_iterations));
                }
            }
            let label = if *adaptive { name.to_string() } else { format!("{name}, dt {:.1} ms", dt * 1e3) };
            iters.push(Series::line(label, it_curve));
        }
    }
    for dt in [0.0002, 0.0003] {
        let scene = load(
            "breaking_dam",
            &[("simulation.scale", "0.55".into()), ("solver.method", "wcsph".into()), ("simulation.time_step", dt.to_string())],
        )?;
        let t = trial(scene, Backend::Rayon, sim_time)?;
        let cost = t.wall_s / sim_time;
        let _ = writeln!(csv, "wcsph,rayon,,{dt},{},{cost:.4},{:.5e},0,", t.stable, t.worst_avg);
        if t.stable {
            points.push(Point { label: format!("WCSPH rayon dt {:.1} ms", dt * 1e3), eta: None, cost, error: t.worst_avg as f64 * 100.0 });
        }
    }
    write_file(&out.join("pareto.csv"), &csv)?;
    let on_front = save_charts(out, &points, iters)?;
    let (pass, line) = pareto_verdict(&points, on_front);
    Ok(Verdict { case: "pareto", pass, line })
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
