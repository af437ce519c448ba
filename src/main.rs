//! `iisph`: the command-line front end. `iisph run` simulates a scene and writes
//! statistics and particles; with no subcommand it runs the bundled default scene.

mod bench;
mod chart;
mod output;
mod run;
mod sweep;
mod validate;
mod view;

use clap::{Parser, Subcommand};
use iisph_solver::SolverError;
use std::process::ExitCode;

/// Exit code for bad input (scene, flags, paths).
pub const EXIT_INPUT: u8 = 2;
/// Exit code for a failed simulation (NaN or blow-up).
pub const EXIT_SIMULATION: u8 = 3;
/// Exit code for `--backend gpu` without a usable GPU.
pub const EXIT_NO_GPU: u8 = 4;

#[derive(Parser)]
#[command(name = "iisph", version, about = "Implicit Incompressible SPH fluid simulator", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene and write stats.csv, summary.json and optional PLY files.
    Run(run::RunArgs),
    /// Validate against experiment and between backends; charts and verdicts into --out.
    Validate(validate::ValidateArgs),
    /// Time every scene and backend over particle counts; CSV and PNG charts into --out.
    Bench(bench::BenchArgs),
    /// Show the simulation live in a window (orbit camera, pause, step, reset).
    View(view::ViewArgs),
    /// Run many variants of a scene on Dask (a LocalCluster, or --scheduler): one row
    /// per run in DIR/results.parquet and .csv.
    Sweep(sweep::SweepArgs),
}

fn main() -> ExitCode {
    // Before any thread starts (see the function).
    iisph_gpu::default_xdg_runtime_dir();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let command = cli.command.unwrap_or_else(|| Command::Run(run::RunArgs::default()));
    let result = match command {
        Command::Run(args) => run::run(args),
        Command::Validate(args) => validate::validate(args),
        Command::View(args) => view::view(args),
        Command::Bench(args) => bench::bench(args),
        Command::Sweep(args) => sweep::sweep(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::Quiet(code)) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// A failure of the CLI: one line for the user and an exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}")]
    Core(#[from] iisph_core::Error),
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Solver(#[from] SolverError),
    /// A validation case failed its verdict.
    #[error("{0}")]
    Validation(String),
    /// A child process (the sweep engine) already said what went wrong; exit with its code.
    #[error("exit code {0}")]
    Quiet(u8),
}

impl From<iisph_core::SimulationFailure> for CliError {
    fn from(e: iisph_core::SimulationFailure) -> Self {
        CliError::Core(iisph_core::Error::Simulation(e))
    }
}

/// An image that could not be written.
pub fn chart_io(path: &std::path::Path, e: impl std::fmt::Display) -> CliError {
    CliError::Core(iisph_core::Error::io(path, std::io::Error::other(e.to_string())))
}

fn core_exit_code(e: &iisph_core::Error) -> u8 {
    match e {
        iisph_core::Error::Simulation(_) => EXIT_SIMULATION,
        _ => EXIT_INPUT,
    }
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Core(e) | CliError::Solver(SolverError::Core(e)) => core_exit_code(e),
            CliError::Input(_) | CliError::Solver(SolverError::Unsupported(_)) => EXIT_INPUT,
            CliError::Solver(SolverError::NoGpu(_)) => EXIT_NO_GPU,
            CliError::Solver(SolverError::Gpu(iisph_gpu::Error::ResourceLimit(_))) => EXIT_INPUT,
            CliError::Solver(SolverError::Gpu(_)) => EXIT_SIMULATION,
            CliError::Validation(_) => EXIT_SIMULATION,
            CliError::Quiet(code) => *code,
        }
    }
}
