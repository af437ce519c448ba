//! `iisph validate`: accuracy against experiment and between backends, stability, and
//! cost against accuracy. Each case writes CSV and PNG charts into `--out DIR` and prints
//! one verdict line; `verdicts.txt` collects them. One module per case. `--quick` runs coarse versions (about
//! two minutes on two cores); the full run is what VALIDATION.md reports.

use crate::chart::{self, Chart, Series};
use crate::output::write_file;
use crate::CliError;
use clap::{Args, ValueEnum};
use glam::Vec3;
use iisph_core::validation::{self as v, curve_error, dam_break_run, front_error, parse_xy};
use iisph_core::{Exec, Scene, Simulation};
use iisph_gpu::{GpuContext, GpuSimulation, Particles, RenderSettings, Renderer};
use iisph_solver::{Backend, Solver};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod dam_break;
mod floating;
mod gpu_cpu;
mod hydrostatic;
mod inflow;
mod pareto;
mod stability;
mod steps;
mod wall_pressure;
mod wavemaker;

use dam_break::dam_break;
use floating::floating;
use gpu_cpu::gpu_cpu;
use hydrostatic::hydrostatic;
use inflow::inflow;
use pareto::pareto;
use stability::stability;
use steps::steps;
use wall_pressure::wall_pressure;
use wavemaker::wavemaker;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Case {
    /// Surge front and residual column against Martin & Moyce 1952.
    DamBreak,
    /// Pressure against depth and the settling of a tank at rest.
    Hydrostatic,
    /// GPU against CPU (PSNR of renders, particle divergence) next to a 1-ulp CPU perturbation.
    GpuCpu,
    /// The largest stable time step of IISPH and WCSPH.
    Stability,
    /// Cost per simulated second against accuracy over eta and time step.
    Pareto,
    /// Wall pressure of a dam break against Buchner 2002's sensor P1.
    WallPressure,
    /// Every bundled scene on fixed and adaptive steps to an end time off the step grid:
    /// the time stepping holds (iisph_core::timestep).
    Steps,
    /// A piston wave maker's wave height against Biesel's transfer function.
    Wavemaker,
    /// Rigid bodies: a floating box's draft against Archimedes, a dense box sinking.
    Floating,
    /// Emitters and drains: jets' mass flux against rho0 A v, a fed and drained tank's level.
    Inflow,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Output folder.
    #[arg(long, default_value = "out/validate")]
    pub out: PathBuf,
    /// Coarse versions of every case (minutes instead of tens of minutes).
    #[arg(long)]
    pub quick: bool,
    /// Cases to run (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub cases: Vec<Case>,
    /// Run the dam-break and pareto studies' runs as `iisph run` processes on Dask through
    /// `iisph sweep` (needs the Python package with its sweep extra) instead of in this
    /// process.
    #[arg(long)]
    pub sweep: bool,
    /// With --sweep: a running Dask scheduler (default: a LocalCluster here).
    #[arg(long, requires = "sweep")]
    pub scheduler: Option<String>,
    /// With --sweep: the LocalCluster's workers.
    #[arg(long, requires = "sweep")]
    pub workers: Option<usize>,
}

/// Where `--sweep` runs the dam-break and pareto studies.
pub struct SweepWith {
    pub scheduler: Option<String>,
    pub workers: Option<usize>,
}

/// One case's outcome.
struct Verdict {
    case: &'static str,
    pass: bool,
    line: String,
}

/// The rows of a finished sweep in `dir` (its results.json), in the sweep's order: one per
/// run, `n` in all.
fn sweep_rows(dir: &Path, n: usize) -> Result<Vec<serde_json::Value>, CliError> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path).map_err(|e| iisph_core::Error::io(&path, e))?;
    let rows: Vec<serde_json::Value> = serde_json::from_str(&text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    if rows.len() != n {
        return Err(CliError::Input(format!("{}: {} rows for {n} runs", path.display(), rows.len())));
    }
    Ok(rows)
}

/// A probes.csv as (time, the probes' values in column order) per row.
fn read_probes(path: &Path) -> Result<Vec<(f64, Vec<f64>)>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| iisph_core::Error::io(path, e))?;
    let bad = |line: usize| CliError::Input(format!("{}: line {line} is not a row of numbers", path.display()));
    text.lines()
        .enumerate()
        .skip(1)
        .map(|(i, l)| {
            let values: Vec<f64> = l.split(',').map(|x| x.trim().parse()).collect::<Result<_, _>>().map_err(|_| bad(i + 1))?;
            let (t, rest) = values.split_first().ok_or_else(|| bad(i + 1))?;
            Ok((*t, rest.to_vec()))
        })
        .collect()
}

fn load(name: &str, o: &[(&str, String)]) -> Result<Scene, CliError> {
    let o: Vec<(String, String)> = o.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    Ok(Scene::load(name, &o)?)
}

pub fn validate(args: ValidateArgs) -> Result<(), CliError> {
    std::fs::create_dir_all(&args.out).map_err(|e| iisph_core::Error::io(&args.out, e))?;
    let all = [
        Case::DamBreak,
        Case::WallPressure,
        Case::Hydrostatic,
        Case::GpuCpu,
        Case::Stability,
        Case::Pareto,
        Case::Steps,
        Case::Wavemaker,
        Case::Floating,
        Case::Inflow,
    ];
    let cases = if args.cases.is_empty() { all.to_vec() } else { args.cases.clone() };
    let with = args.sweep.then(|| SweepWith { scheduler: args.scheduler.clone(), workers: args.workers });
    let mut verdicts = Vec::new();
    for case in cases {
        let started = Instant::now();
        let verdict = match case {
            Case::DamBreak => dam_break(&args.out, args.quick, with.as_ref())?,
            Case::Hydrostatic => hydrostatic(&args.out, args.quick)?,
            Case::GpuCpu => gpu_cpu(&args.out, args.quick)?,
            Case::Stability => stability(&args.out, args.quick)?,
            Case::Pareto => pareto(&args.out, args.quick, with.as_ref())?,
            Case::WallPressure => wall_pressure(&args.out, args.quick)?,
            Case::Steps => steps(&args.out, args.quick)?,
            Case::Wavemaker => wavemaker(&args.out, args.quick)?,
            Case::Floating => floating(&args.out, args.quick)?,
            Case::Inflow => inflow(&args.out, args.quick)?,
        };
        let line = format!(
            "{}: {} ({:.0} s): {}",
            verdict.case,
            if verdict.pass { "PASS" } else { "FAIL" },
            started.elapsed().as_secs_f64(),
            verdict.line
        );
        eprintln!("{line}");
        verdicts.push((verdict.pass, line));
    }
    // verdicts.txt keeps the lines of cases not run this time.
    let path = args.out.join("verdicts.txt");
    let old = std::fs::read_to_string(&path).unwrap_or_default();
    let ran: Vec<&str> = verdicts.iter().filter_map(|(_, l)| l.split(':').next()).collect();
    let mut text: String = old.lines().filter(|l| !ran.contains(&l.split(':').next().unwrap_or(""))).map(|l| format!("{l}\n")).collect();
    text.extend(verdicts.iter().map(|(_, l)| format!("{l}\n")));
    write_file(&path, &text)?;
    if verdicts.iter().all(|(p, _)| *p) {
        Ok(())
    } else {
        Err(CliError::Validation(format!(
            "{} of {} cases failed; see {}",
            verdicts.iter().filter(|(p, _)| !p).count(),
            verdicts.len(),
            args.out.join("verdicts.txt").display()
        )))
    }
}

/// A run of breaking_dam judged for stability.
struct Trial {
    stable: bool,
    worst_avg: f32,
    mean_iterations: f64,
    wall_s: f64,
    why: String,
}

fn trial(scene: Scene, backend: Backend, sim_time: f64) -> Result<Trial, CliError> {
    let g = Vec3::from(scene.simulation.gravity).length();
    // Three times the speed of a fall from the top of the domain: splashes reach about
    // twice it, a blow-up passes it within steps.
    let speed_bound = 3.0 * (2.0 * g * scene.domain_height()).sqrt();
    let steps = (sim_time / scene.simulation.time_step as f64).ceil() as u64;
    let (mut sim, _) = Solver::new(backend, scene)?;
    let (mut worst, mut iterations) = (0.0f32, 0u64);
    let started = Instant::now();
    for _ in 0..steps {
        match sim.step() {
            Ok(st) => {
                worst = worst.max(st.avg_density_error);
                iterations += st.iterations as u64;
                let why = if st.escaped > 0 {
                    Some(format!("{} particles escaped", st.escaped))
                } else if st.max_speed > speed_bound {
                    Some(format!("speed {:.1} m/s > {speed_bound:.1}", st.max_speed))
                } else if st.avg_density_error > 0.01 {
                    Some(format!("compression {:.2} % > 1 %", 100.0 * st.avg_density_error))
                } else {
                    None
                };
                if let Some(why) = why {
                    return Ok(Trial { stable: false, worst_avg: worst, mean_iterations: 0.0, wall_s: 0.0, why });
                }
            }
            Err(e) => return Ok(Trial { stable: false, worst_avg: worst, mean_iterations: 0.0, wall_s: 0.0, why: e.to_string() }),
        }
    }
    Ok(Trial {
        stable: true,
        worst_avg: worst,
        mean_iterations: iterations as f64 / steps as f64,
        wall_s: started.elapsed().as_secs_f64(),
        why: String::new(),
    })
}
