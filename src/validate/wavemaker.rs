//! `wavemaker`: the piston wave maker of `wave_flume_2d` at two frequencies against
//! first-order wave-maker theory (Biesel's transfer function).

use super::*;

/// Water depth of `wave_flume_2d`, m, and the flume's length here (6 m, not the bundled
/// 4 m: the far wall's reflection reaches the gauges after four full periods at 0.8 Hz).
const DEPTH: f64 = 0.25;
const LENGTH: f64 = 6.0;
/// The gauges' distances from the domain's start, m, and the piston's stroke S (twice the
/// bundled sine's amplitude), m.
const GAUGES: [(&str, f64); 2] = [("gauge_1m", 1.0), ("gauge_1.5m", 1.5)];
const STROKE: f64 = 0.04;

/// The wave number k of frequency `f` (Hz) in water `d` deep, from the linear dispersion
/// relation `omega^2 = g k tanh(k d)`, and the group velocity, m/s.
fn dispersion(f: f64, d: f64, g: f64) -> (f64, f64) {
    let w = std::f64::consts::TAU * f;
    let mut k = w * w / g;
    for _ in 0..200 {
        k = w * w / (g * (k * d).tanh());
    }
    let kd2 = 2.0 * k * d;
    (k, 0.5 * (1.0 + kd2 / kd2.sinh()) * w / k)
}

/// Biesel's piston transfer function: the wave height over the stroke,
/// `H / S = 2 (cosh 2kd - 1) / (sinh 2kd + 2kd)` (Dean and Dalrymple 1991, eq. 6.17).
fn biesel(kd: f64) -> f64 {
    2.0 * ((2.0 * kd).cosh() - 1.0) / ((2.0 * kd).sinh() + 2.0 * kd)
}

/// The gravity nudges (units in the last place, [`iisph_core::validation::nudge_gravity`])
/// of the runs each frequency's height is the mean of. A single run is not a measurement:
/// moved by 2-6 ulps (a few parts in a million) the 1 Hz height of one run at H/25 reads
/// anywhere from 0.853 to 0.899 of the theory (VALIDATION.md section 6).
const MEMBERS: [i32; 4] = [0, 2, -2, 4];

/// The height of a gauge's record `l` (t, level) over the whole periods from `from` to
/// `to`: twice the amplitude of its first harmonic (projections on cos and sin of omega t
/// about the window's mean), and the mean crest-to-trough height per period (max - min,
/// which the particles' jitter at the surface biases upward), with the periods counted.
fn heights(l: &[(f64, f64)], from: f64, to: f64, period: f64) -> (f64, f64, usize) {
    let periods = ((to - from) / period).floor().max(0.0) as usize;
    let end = from + periods as f64 * period;
    let window: Vec<(f64, f64)> = l.iter().copied().filter(|(t, _)| *t >= from && *t < end).collect();
    if periods == 0 || window.is_empty() {
        return (f64::NAN, f64::NAN, 0);
    }
    let n = window.len() as f64;
    let mean = window.iter().map(|(_, v)| v).sum::<f64>() / n;
    let w = std::f64::consts::TAU / period;
    let (a, b) = window.iter().fold((0.0, 0.0), |(a, b), (t, v)| (a + (v - mean) * (w * t).cos(), b + (v - mean) * (w * t).sin()));
    let harmonic = 4.0 * (a * a + b * b).sqrt() / n;
    let crest_to_trough = (0..periods)
        .map(|p| {
            let t0 = from + p as f64 * period;
            let seg = window.iter().filter(|(t, _)| *t >= t0 && *t < t0 + period).map(|(_, v)| *v);
            let (lo, hi) = seg.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            hi - lo
        })
        .sum::<f64>()
        / periods as f64;
    (harmonic, crest_to_trough, periods)
}

/// The piston at 0.8 and 1.0 Hz (kd 0.9 and 1.2), H/25 (`--quick`) or H/50, rayon, each
/// run [`MEMBERS`] times. Each gauge is read over whole periods from one period after the
/// ramp's end plus the group travel time (the waves at full height) to one period before
/// the far wall's reflection could return, at most four periods ([`heights`]). The
/// verdict: every frequency's first-harmonic height, averaged over its two gauges and the
/// runs, within 10 % of `S biesel(kd)`; the crest-to-trough height is shown beside it.
pub(super) fn wavemaker(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let (spacing, dt) = if quick { (0.01, 0.002) } else { (0.005, 0.001) };
    let g = 9.81;
    let mut csv = String::from(
        "frequency_hz,kd,gravity_ulps,gauge,x_m,window_from_s,window_to_s,periods,height_mm,crest_to_trough_mm,theory_mm,ratio\n",
    );
    let mut series = Vec::new();
    let (mut pass, mut line) = (true, Vec::new());
    for f in [0.8, 1.0] {
        let (k, cg) = dispersion(f, DEPTH, g);
        let (period, theory) = (1.0 / f, STROKE * biesel(k * DEPTH));
        let ramp = 1.0;
        let window = |x: f64| {
            let from = ramp + x / cg + period;
            let to = ((2.0 * LENGTH - x) / cg - period).min(from + 4.0 * period);
            (from, to)
        };
        let until = GAUGES.iter().map(|(_, x)| window(*x).1).fold(0.0, f64::max);
        // Per run: the first-harmonic and the crest-to-trough height, averaged over the gauges.
        let mut runs: Vec<(f64, f64)> = Vec::new();
        for ulps in MEMBERS {
            let mut scene = load(
                "wave_flume_2d",
                &[
                    ("obstacle.0.motion.frequency", f.to_string()),
                    ("simulation.spacing", spacing.to_string()),
                    ("simulation.time_step", dt.to_string()),
                    ("simulation.end_time", until.to_string()),
                    ("domain.max", format!("[{LENGTH}, 0.5]")),
                    ("fluid.0.max", format!("[{LENGTH}, {DEPTH}]")),
                ],
            )?;
            iisph_core::validation::nudge_gravity(&mut scene, ulps);
            let probes = iisph_core::probes::Probes::new(&scene);
            let columns: Vec<usize> =
                GAUGES.iter().map(|(n, _)| probes.names().iter().position(|c| c == n).expect("a gauge of wave_flume_2d")).collect();
            let mut sim = Simulation::new(scene, Exec::Rayon)?;
            let mut levels: Vec<Vec<(f64, f64)>> = vec![Vec::new(); GAUGES.len()];
            while sim.time() < until - 1e-9 {
                sim.step_until(until)?;
                let sample = sim.sample_probes(&probes);
                for (c, l) in columns.iter().zip(&mut levels) {
                    l.push((sim.time(), sample[*c]));
                }
            }
            let mut run = (0.0, 0.0);
            for ((name, x), l) in GAUGES.iter().zip(&levels) {
                let (from, to) = window(*x);
                let (height, crest_to_trough, periods) = heights(l, from, to, period);
                run.0 += height / GAUGES.len() as f64;
                run.1 += crest_to_trough / GAUGES.len() as f64;
                let _ = writeln!(
                    csv,
                    "{f},{:.3},{ulps},{name},{x},{from:.3},{to:.3},{periods},{:.2},{:.2},{:.2},{:.3}",
                    k * DEPTH,
                    1e3 * height,
                    1e3 * crest_to_trough,
                    1e3 * theory,
                    height / theory
                );
                if ulps == MEMBERS[0] {
                    series.push(Series::line(format!("{f} Hz, {name}"), l.iter().map(|(t, v)| (*t, 1e3 * (v - DEPTH))).collect()));
                }
            }
            runs.push(run);
        }
        let n = runs.len() as f64;
        let (mean, crest) = runs.iter().fold((0.0, 0.0), |(a, b), r| (a + r.0 / n, b + r.1 / n));
        let (lo, hi) = runs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r.0), b.max(r.0)));
        let ratio = mean / theory;
        let ok = (ratio - 1.0).abs() <= 0.1;
        pass &= ok;
        line.push(format!(
            "{f} Hz (kd {:.2}): H {:.1} mm = {ratio:.3} of Biesel's {:.1} mm (mean of {} runs, {:.3}-{:.3}; crest to trough {:.3})",
            k * DEPTH,
            1e3 * mean,
            1e3 * theory,
            runs.len(),
            lo / theory,
            hi / theory,
            crest / theory
        ));
    }
    write_file(&out.join("wavemaker.csv"), &csv)?;
    let c = Chart {
        title: "Piston wave maker: surface elevation at the gauges",
        x_label: "t (s)",
        y_label: "elevation (mm)",
        log_x: false,
        log_y: false,
        hline: None,
    };
    chart::save(&out.join("wavemaker.png"), &c, &series)?;
    let res = if quick { "H/25" } else { "H/50" };
    Ok(Verdict { case: "wavemaker", pass, line: format!("{res}, within 10 % of theory: {}", line.join("; ")) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dispersion relation and the transfer function at known points: deep water
    /// (k = omega^2 / g, cg = c / 2), and Biesel's shallow-water limit H / S = kd.
    #[test]
    fn theory_at_its_limits() {
        let (k, cg) = dispersion(2.0, 10.0, 9.81);
        let w = std::f64::consts::TAU * 2.0;
        assert!((k - w * w / 9.81).abs() < 1e-9 * k);
        assert!((cg - 0.5 * w / k).abs() < 1e-6 * cg);
        assert!((biesel(0.01) / 0.01 - 1.0).abs() < 1e-3);
        assert!((biesel(20.0) - 2.0).abs() < 1e-6);
    }

    /// A clean sine of height 40 mm on a mean level, sampled every 2 ms over whole periods:
    /// both heights read 40 mm; a second harmonic leaves the first-harmonic height alone.
    #[test]
    fn heights_of_a_sine() {
        let (period, h) = (1.0, 0.04);
        let w = std::f64::consts::TAU / period;
        let record = |second: f64| -> Vec<(f64, f64)> {
            (0..5000).map(|i| i as f64 * 0.002).map(|t| (t, 0.25 + 0.5 * h * (w * t).sin() + second * (2.0 * w * t).cos())).collect()
        };
        let (harmonic, crest, periods) = heights(&record(0.0), 2.0, 6.3, period);
        assert_eq!(periods, 4);
        assert!((harmonic - h).abs() < 1e-6 && (crest - h).abs() < 1e-5, "{harmonic} {crest}");
        let (harmonic, _, _) = heights(&record(0.004), 2.0, 6.3, period);
        assert!((harmonic - h).abs() < 1e-6, "{harmonic}");
    }
}
