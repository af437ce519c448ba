//! `stability`: the largest stable time step of IISPH and WCSPH.

use super::*;

pub(super) fn stability(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let scales: &[&str] = if quick { &["0.55"] } else { &["0.55", "0.8"] };
    // Half a second: the collapse and the run-up to the far wall, before the splash there
    // leaves the open box (which is physics, not instability).
    let sim_time = 0.5;
    let iisph_dts = [0.002, 0.0035, 0.005, 0.007, 0.01, 0.014, 0.02, 0.028];
    let wcsph_dts = [0.0002, 0.0003, 0.0005, 0.0007, 0.001, 0.0014, 0.002, 0.0028];
    let mut csv = String::from("scale,method,time_step,stable,worst_avg_density_error,reason\n");
    let mut lines = Vec::new();
    let mut series = Vec::new();
    let mut pass = true;
    for &scale in scales {
        let mut largest: [Option<f64>; 2] = [None; 2];
        for (m, (method, dts)) in [("iisph", &iisph_dts[..]), ("wcsph", &wcsph_dts[..])].into_iter().enumerate() {
            let mut pts = Vec::new();
            for &dt in dts {
                // The step checks off: the method's own stability, not the checks' rescue.
                let scene = load(
                    "breaking_dam",
                    &[
                        ("simulation.scale", scale.into()),
                        ("solver.method", method.into()),
                        ("simulation.time_step", dt.to_string()),
                        ("simulation.check_steps", "false".into()),
                    ],
                )?;
                let t = trial(scene, Backend::Rayon, sim_time)?;
                let _ = writeln!(csv, "{scale},{method},{dt},{},{:.5e},{}", t.stable, t.worst_avg, t.why.replace(',', ";"));
                if !t.stable {
                    break;
                }
                pts.push((dt * 1e3, 100.0 * t.worst_avg as f64));
                largest[m] = Some(dt);
            }
            series.push(Series::line(format!("{method}, scale {scale}"), pts));
        }
        let (ok, line) = stability_verdict(scale, largest[0], largest[1], &wcsph_dts);
        lines.push(line);
        pass &= ok;
    }
    write_file(&out.join("stability.csv"), &csv)?;
    let c = Chart {
        title: "breaking_dam: worst average density error of the stable runs",
        x_label: "time step (ms); each curve ends at its largest stable step",
        y_label: "worst average density error (%)",
        log_x: true,
        log_y: true,
        hline: Some((0.1, "eta = 0.1 %")),
    };
    chart::save(&out.join("stability.png"), &c, &series)?;
    Ok(Verdict { case: "stability", pass, line: lines.join("; ") })
}

/// IISPH's largest stable time step must be at least this many times WCSPH's (measured:
/// 7 on breaking_dam; 3 leaves a step of the sweep's grid for noise, and fails if IISPH
/// loses half its range, or WCSPH doubles its own).
const STABILITY_FACTOR: f64 = 3.0;

/// The stability verdict of one scale: IISPH's largest stable step (`iisph`, None when it
/// failed at every step tried) must be at least [`STABILITY_FACTOR`] times WCSPH's
/// (`wcsph`). When WCSPH failed at every step of `wcsph_tried`, its limit is below the
/// smallest of them, and IISPH must still be stable at the largest of them (more than
/// STABILITY_FACTOR times the smallest): a broken WCSPH cannot make IISPH pass.
pub(super) fn stability_verdict(scale: &str, iisph: Option<f64>, wcsph: Option<f64>, wcsph_tried: &[f64]) -> (bool, String) {
    let (lo, hi) = wcsph_tried.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    let (required, wcsph_text) = match wcsph {
        Some(w) if w >= hi => (STABILITY_FACTOR * w, format!("WCSPH {:.2} ms (stable at every step tried)", w * 1e3)),
        Some(w) => (STABILITY_FACTOR * w, format!("WCSPH {:.2} ms", w * 1e3)),
        None => (hi.max(STABILITY_FACTOR * lo), format!("WCSPH no stable step ({:.2} to {:.2} ms tried)", lo * 1e3, hi * 1e3)),
    };
    let iisph_text = match iisph {
        Some(i) => format!("IISPH {:.1} ms", i * 1e3),
        None => "IISPH no stable step".to_string(),
    };
    let ratio = match (iisph, wcsph) {
        (Some(i), Some(w)) => format!(", ratio {:.1}", i / w),
        _ => String::new(),
    };
    // A hair of tolerance: the steps are decimal literals.
    let pass = iisph.is_some_and(|i| i >= required * (1.0 - 1e-9));
    (pass, format!("scale {scale}: largest stable dt {iisph_text}, {wcsph_text}{ratio} (IISPH must reach {:.2} ms)", required * 1e3))
}

#[cfg(test)]
mod tests {
    use super::*;

    const WCSPH_DTS: [f64; 3] = [0.0002, 0.001, 0.0028];

    /// The old verdict passed on `ratio > 1`, and on an infinite ratio when WCSPH failed
    /// everywhere.
    #[test]
    fn stability_verdict_needs_a_margin_and_survives_a_broken_wcsph() {
        let (ok, line) = stability_verdict("0.55", Some(0.014), Some(0.002), &WCSPH_DTS);
        assert!(ok, "{line}");
        assert_eq!(line, "scale 0.55: largest stable dt IISPH 14.0 ms, WCSPH 2.00 ms, ratio 7.0 (IISPH must reach 6.00 ms)");
        // Twice WCSPH's step is a regression now, not a pass.
        assert!(!stability_verdict("0.55", Some(0.005), Some(0.002), &WCSPH_DTS).0);
        assert!(stability_verdict("0.55", Some(0.006), Some(0.002), &WCSPH_DTS).0);
        assert!(!stability_verdict("0.55", None, Some(0.002), &WCSPH_DTS).0);
        // WCSPH unstable everywhere: IISPH must still hold the largest step tried.
        let (ok, line) = stability_verdict("0.55", Some(0.002), None, &WCSPH_DTS);
        assert!(!ok, "{line}");
        assert!(line.contains("WCSPH no stable step (0.20 to 2.80 ms tried)") && !line.contains("inf"), "{line}");
        assert!(stability_verdict("0.55", Some(0.0035), None, &WCSPH_DTS).0);
        let (ok, line) = stability_verdict("0.8", Some(0.014), Some(0.0028), &WCSPH_DTS);
        assert!(ok && line.contains("stable at every step tried"), "{line}");
    }
}
