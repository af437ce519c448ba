//! Measurements for validation against experiment: the Martin & Moyce 1952 dam-break
//! data (compiled in from `validation/`), the surge front and residual column height of a
//! particle state, and the error of a simulated curve against measured points.

use crate::probes::Probes;
use crate::{Error, Exec, Scene, Simulation};
use glam::Vec3;
use std::time::Instant;

/// Martin & Moyce 1952, Tables 2 and 6 (a = 2.25 in, n^2 = 2): T = t sqrt(2 g / a),
/// Z = x_front / a.
pub const FRONT_TABLES: &str = include_str!("../../../validation/martin_moyce_1952_front_tables.csv");
/// Martin & Moyce 1952, Fig. 3 (a = 2.25 in), digitised: T, Z as above.
pub const FRONT_FIGURE: &str = include_str!("../../../validation/martin_moyce_1952_front_a2.25in.csv");
/// Martin & Moyce 1952: tau = t sqrt(g / a), H = residual height / (2 a).
pub const RESIDUAL_HEIGHT: &str = include_str!("../../../validation/martin_moyce_1952_residual_height.csv");
/// Buchner 2002, wall pressure sensor P1 (0.12 m = 0.2 H above the floor, H = 0.6 m; the
/// file's header says why that height), as plotted by Marrone et al. 2011 and digitised by
/// the TrixiParticles.jl authors: T = t sqrt(g / H), P = p / (rho0 g H).
pub const WALL_PRESSURE_P1: &str = include_str!("../../../validation/buchner_2002_pressure_P1.csv");

/// Numerical references for the same dam break's wall pressure at De Courcy et al. 2024's
/// sensors (centres 0.006, 0.030 and 0.160 m above the floor), each `(sensor, source, CSV)`
/// with T and P as above; the files' headers name their sources and commits.
pub const WALL_PRESSURE_REFERENCES: &[(&str, &str, &str)] = &[
    ("P1", "De Courcy 2024 delta-SPH H/400", include_str!("../../../validation/decourcy_2024_pressure_P1.csv")),
    ("P1", "TrixiParticles WCSPH H/400", include_str!("../../../validation/trixi_wcsph_H400_pressure_P1.csv")),
    ("P1", "TrixiParticles EDAC H/400", include_str!("../../../validation/trixi_edac_H400_pressure_P1.csv")),
    ("P2", "De Courcy 2024 delta-SPH H/400", include_str!("../../../validation/decourcy_2024_pressure_P2.csv")),
    ("P2", "TrixiParticles WCSPH H/400", include_str!("../../../validation/trixi_wcsph_H400_pressure_P2.csv")),
    ("P2", "TrixiParticles EDAC H/400", include_str!("../../../validation/trixi_edac_H400_pressure_P2.csv")),
    ("P4", "De Courcy 2024 delta-SPH H/400", include_str!("../../../validation/decourcy_2024_pressure_P4.csv")),
    ("P4", "TrixiParticles WCSPH H/400", include_str!("../../../validation/trixi_wcsph_H400_pressure_P4.csv")),
    ("P4", "TrixiParticles EDAC H/400", include_str!("../../../validation/trixi_edac_H400_pressure_P4.csv")),
];

/// What [`probe_run`] measured.
pub struct ProbeRun {
    pub particles: usize,
    /// (time, the probes' values in scene order) for the initial state and every frame end.
    pub samples: Vec<(f64, Vec<f64>)>,
    pub wall_s: f64,
}

/// A run of `scene` to `t_end` seconds with its probes sampled, as `iisph run` writes
/// probes.csv: the initial state, then every frame end (`steps_per_frame` steps).
pub fn probe_run(scene: Scene, t_end: f64, exec: Exec) -> Result<ProbeRun, Error> {
    let probes = Probes::new(&scene);
    let steps = scene.simulation.steps_per_frame as u64;
    let mut sim = Simulation::new(scene, exec)?;
    let started = Instant::now();
    let sample = |sim: &Simulation| (sim.time(), sim.sample_probes(&probes));
    let mut samples = vec![sample(&sim)];
    while sim.time() < t_end {
        sim.step()?;
        if sim.steps() % steps == 0 {
            samples.push(sample(&sim));
        }
    }
    Ok(ProbeRun { particles: sim.fluid_count(), samples, wall_s: started.elapsed().as_secs_f64() })
}

/// `scene` with its gravity's vertical component moved by `ulps` units in the last place:
/// one member of an ensemble of runs that differ by no more than rounding, for a reading
/// whose single runs settle into different arrangements (the submerged box's buoyancy,
/// VALIDATION.md section 2b).
pub fn nudge_gravity(scene: &mut Scene, ulps: i32) {
    let g = &mut scene.simulation.gravity[1];
    *g = f32::from_bits(g.to_bits().wrapping_add_signed(ulps));
}

/// The (x, y) rows of a two-column CSV with `#` comments and one header line.
pub fn parse_xy(csv: &str) -> Vec<(f64, f64)> {
    csv.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .filter_map(|l| {
            let (a, b) = l.split_once(',')?;
            Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
        })
        .collect()
}

/// Linear interpolation of a curve sorted by x; None outside it.
pub fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let k = curve.partition_point(|p| p.0 < x);
    if k == 0 {
        return (curve.first()?.0 == x).then(|| curve[0].1);
    }
    let (a, b) = (curve[k - 1], *curve.get(k)?);
    Some(a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0))
}

/// RMS and largest absolute difference of a simulated curve from measured points, over
/// the measured points inside the simulated range; with their count.
pub fn curve_error(simulated: &[(f64, f64)], measured: &[(f64, f64)]) -> (f64, f64, usize) {
    let d: Vec<f64> = measured.iter().filter_map(|&(x, y)| interpolate(simulated, x).map(|s| s - y)).collect();
    if d.is_empty() {
        return (f64::NAN, f64::NAN, 0);
    }
    let rms = (d.iter().map(|e| e * e).sum::<f64>() / d.len() as f64).sqrt();
    (rms, d.iter().fold(0.0, |m, e| m.max(e.abs())), d.len())
}

/// Peak signal-to-noise ratio (dB) of two equal-sized 8-bit RGBA images, over RGB, as
/// the thesis compared its CPU and GPU renders. Infinite for identical images.
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len(), "images of different sizes");
    let (mut se, mut n) = (0.0f64, 0usize);
    for (pa, pb) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for c in 0..3 {
            let d = pa[c] as f64 - pb[c] as f64;
            se += d * d;
            n += 1;
        }
    }
    let mse = se / n.max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

/// The dam-break front at one resolution: (T, Z) and (tau, H) curves.
pub struct DamBreakRun {
    /// `dam_break_mm` (the 3D slab) or `dam_break_mm_2d`.
    pub scene: &'static str,
    pub spacing: f32,
    /// The walls' friction (`domain.friction`, m^2/s).
    pub friction: f32,
    pub particles: usize,
    pub front: Vec<(f64, f64)>,
    pub height: Vec<(f64, f64)>,
    pub wall_s: f64,
    /// Simulated seconds (the last sample's time).
    pub sim_s: f64,
}

/// Runs `scene` (`dam_break_mm` or `dam_break_mm_2d`) at `spacing` (dt = spacing / 20 s,
/// sampled every 10 ms) until T = t sqrt(2 g / a) reaches `t_end`, on `exec` with
/// `overrides` on top. The front and the residual column are the scene's probes
/// ([`crate::probes`]): a `front` along x, and a `level` gauge one support radius from the
/// back wall (where the kernel does not yet reach into the wall).
pub fn dam_break_run(
    scene: &'static str,
    spacing: f32,
    t_end: f64,
    exec: Exec,
    overrides: &[(&str, String)],
) -> Result<DamBreakRun, Error> {
    DamBreakSetup::new(scene, spacing, t_end, overrides)?.simulate(exec)
}

/// What a dam-break run is, apart from running it: the scene's overrides (spacing, time
/// step, a frame of 10 ms, the two probes) and the scales of its curves. `iisph validate
/// --sweep` hands the overrides to `iisph run` processes and reads their probes.csv back
/// through [`DamBreakSetup::run`], so both paths measure the same runs.
pub struct DamBreakSetup {
    pub scene: &'static str,
    pub spacing: f32,
    pub friction: f32,
    /// Every override, as `iisph run --set KEY=VALUE` takes them.
    pub overrides: Vec<(String, String)>,
    /// The simulated seconds that reach T = `t_end`.
    pub until: f64,
    /// T per second (sqrt(2 g / a)) and tau per second (sqrt(g / a)).
    t_scale: f64,
    tau_scale: f64,
    /// The column's width a, m.
    a: f64,
}

impl DamBreakSetup {
    pub fn new(scene: &'static str, spacing: f32, t_end: f64, overrides: &[(&str, String)]) -> Result<Self, Error> {
        let dt = spacing / 20.0;
        let gauge = if scene.ends_with("_2d") { format!("[{}, 0.0]", 2.0 * spacing) } else { format!("[{}, 0.0, 0.1]", 2.0 * spacing) };
        let probes = format!(r#"[{{name = "front", kind = "front"}}, {{name = "column", kind = "level", position = {gauge}}}]"#);
        // A frame of 10 ms: the probes are sampled at frame ends.
        let every = (0.01 / dt as f64).round().max(1.0) as u64;
        let mut o = vec![
            ("simulation.spacing", spacing.to_string()),
            ("simulation.time_step", dt.to_string()),
            ("simulation.steps_per_frame", every.to_string()),
            ("probe", probes),
        ];
        o.extend(overrides.iter().cloned());
        let overrides: Vec<(String, String)> = o.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        let loaded = Scene::load(scene, &overrides)?;
        let a = (loaded.fluids[0].max[0] - loaded.fluids[0].min[0]) as f64 * loaded.simulation.scale as f64;
        let g = Vec3::from(loaded.simulation.gravity).length() as f64;
        let (t_scale, tau_scale) = ((2.0 * g / a).sqrt(), (g / a).sqrt());
        let friction = loaded.domain.friction;
        Ok(DamBreakSetup { scene, spacing, friction, overrides, until: t_end / t_scale, t_scale, tau_scale, a })
    }

    /// This setup run here on `exec`, sampled as `iisph run` samples probes.csv.
    pub fn simulate(&self, exec: Exec) -> Result<DamBreakRun, Error> {
        Ok(self.run(probe_run(Scene::load(self.scene, &self.overrides)?, self.until, exec)?))
    }

    /// The curves of a run of this setup: `samples` are its probes (front, column), as
    /// probes.csv has them.
    pub fn run(&self, run: ProbeRun) -> DamBreakRun {
        let front = run.samples.iter().map(|(t, v)| (t * self.t_scale, v[0] / self.a)).collect();
        let height = run.samples.iter().map(|(t, v)| (t * self.tau_scale, v[1] / (2.0 * self.a))).collect();
        let sim_s = run.samples.last().map_or(0.0, |s| s.0);
        DamBreakRun {
            scene: self.scene,
            spacing: self.spacing,
            friction: self.friction,
            particles: run.particles,
            front,
            height,
            wall_s: run.wall_s,
            sim_s,
        }
    }
}

/// RMS error of Z against Martin & Moyce's tables (T <= 3.33), and the largest.
pub fn front_error(run: &DamBreakRun) -> (f64, f64, usize) {
    curve_error(&run.front, &parse_xy(FRONT_TABLES))
}

/// The emitter cases (`validation/inflow/`): a 2D line jet, a 3D disc jet and a 2D tank fed
/// by a jet and drained over a weir.
pub const JET_2D: &str = include_str!("../../../validation/inflow/jet_2d.toml");
pub const DISC_3D: &str = include_str!("../../../validation/inflow/disc_3d.toml");
pub const WEIR_2D: &str = include_str!("../../../validation/inflow/weir_2d.toml");

/// Runs `sim` to time `t` (steps that end on it exactly).
fn run_to(sim: &mut Simulation, t: f64) -> Result<(), Error> {
    while sim.time() < t - 1e-12 {
        sim.step_until(t)?;
    }
    Ok(())
}

/// The fluid's mass below the height `y` now (born, not removed), kg (2D: per metre).
fn mass_below(sim: &Simulation, y: f32) -> Result<f64, Error> {
    let bottom = sim.scene().grid_geometry()?.origin.y;
    let x = sim.positions();
    let n = x[..sim.born_count()].iter().filter(|p| p.y < y && p.y >= bottom).count();
    Ok(n as f64 * sim.scene().particle_mass() as f64)
}

/// The mass per second that crosses the plane `y` downward over `from..to` (kg/s; 2D: per
/// metre): the growth of the mass below it, which the water that crossed stays in (a jet
/// falling into a pool far under the plane), as the slope of a least-squares line through
/// the mass below sampled every 5 ms. Against an emitter's rho0 A v it shows the layers
/// neither lost nor piled up nor pushed back. The difference of the two end samples alone
/// (until 2026-12-24) moved by a whole layer, 5 % of a 0.4 s window at 1 m/s, with the
/// phase at which the layers cross the plane at its two ends: the adaptive step's
/// stretched frame ends (`timestep::stretched`) moved the 3D disc's reading to 29.6 kg/s
/// (nominal 31.4; the fit reads 31.3 on the same run).
pub fn mass_flux(scene: Scene, y: f32, from: f64, to: f64, exec: Exec) -> Result<f64, Error> {
    let mut sim = Simulation::new(scene, exec)?;
    let n = ((to - from) / 0.005).round().max(1.0) as usize;
    let (mut sum_t, mut sum_m, mut sum_tt, mut sum_tm) = (0.0, 0.0, 0.0, 0.0);
    for k in 0..=n {
        let t = from + (to - from) * k as f64 / n as f64;
        run_to(&mut sim, t)?;
        let m = mass_below(&sim, y)?;
        (sum_t, sum_m, sum_tt, sum_tm) = (sum_t + t, sum_m + m, sum_tt + t * t, sum_tm + t * m);
    }
    let c = (n + 1) as f64;
    Ok((c * sum_tm - sum_t * sum_m) / (c * sum_tt - sum_t * sum_t))
}

/// What [`weir_run`] measured: the level probe every 10 ms, the mean levels over the two
/// halves of the window, and the particles emitted and drained over the window.
pub struct WeirRun {
    pub levels: Vec<(f64, f64)>,
    pub mean_first: f64,
    pub mean_second: f64,
    pub emitted: u64,
    pub drained: u64,
}

/// A tank fed by an emitter and drained (the scene's first probe a level gauge), run to
/// `to`: the levels every 10 ms, their means over `from..mid` and `mid..to`, and the
/// particles emitted and drained over `from..to`.
pub fn weir_run(scene: Scene, from: f64, to: f64, exec: Exec) -> Result<WeirRun, Error> {
    let probes = Probes::new(&scene);
    let mut sim = Simulation::new(scene, exec)?;
    let mid = 0.5 * (from + to);
    let (mut levels, mut t) = (Vec::new(), 0.0);
    let mut sample_to = |sim: &mut Simulation, until: f64| -> Result<(), Error> {
        while t < until - 1e-9 {
            t += 0.01;
            run_to(sim, t)?;
            levels.push((t, sim.sample_probes(&probes)[0]));
        }
        Ok(())
    };
    sample_to(&mut sim, from)?;
    let (born0, drained0) = (sim.born_count(), sim.last_stats().drained);
    sample_to(&mut sim, to)?;
    let mean = |a: f64, b: f64| {
        let v: Vec<f64> = levels.iter().filter(|(t, _)| *t > a + 1e-9 && *t <= b + 1e-9).map(|l| l.1).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let (mean_first, mean_second) = (mean(from, mid), mean(mid, to));
    let emitted = (sim.born_count() - born0) as u64;
    let drained = (sim.last_stats().drained - drained0) as u64;
    Ok(WeirRun { levels, mean_first, mean_second, emitted, drained })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_data_parses() {
        let t = parse_xy(FRONT_TABLES);
        assert!(t.len() == 15 && t[0] == (0.41, 1.11));
        assert!(t.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 >= w[0].1), "the front only advances");
        assert!(parse_xy(FRONT_FIGURE).len() > 10);
        let h = parse_xy(RESIDUAL_HEIGHT);
        assert!(h.windows(2).all(|w| w[1].1 <= w[0].1), "the column only falls");
    }

    #[test]
    fn interpolation_and_error() {
        let c = [(0.0, 0.0), (1.0, 2.0), (2.0, 2.0)];
        assert_eq!(interpolate(&c, 0.5), Some(1.0));
        assert_eq!(interpolate(&c, 0.0), Some(0.0));
        assert_eq!(interpolate(&c, 2.5), None);
        let (rms, max, n) = curve_error(&c, &[(0.5, 1.5), (1.5, 2.0), (3.0, 9.0)]);
        assert_eq!((n, max), (2, 0.5));
        assert!((rms - (0.125f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn psnr_of_images() {
        let a = vec![10u8; 16];
        let mut b = a.clone();
        assert!(psnr(&a, &b).is_infinite());
        b[0] = 11;
        assert!((psnr(&a, &b) - 10.0 * (255.0f64 * 255.0 * 12.0).log10()).abs() < 1e-9);
    }
}
