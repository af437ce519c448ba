//! `iisph sweep`: many runs of one scene on Dask, through the Python package's engine
//! (`python -m iisph sweep`, crates/iisph-py/python/iisph/sweep.py), which runs each
//! variant with this binary's `iisph run`. This side only finds Python and hands over.

use std::path::PathBuf;
use std::process::Command;

use crate::CliError;

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (TOML: a base scene and its axes; scenes/README.md, "Sweeps").
    pub file: PathBuf,
    /// Folder for the results table (results.parquet, results.csv), the runs and the chart.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
    /// A running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a LocalCluster here).
    #[arg(long)]
    pub scheduler: Option<String>,
    /// Workers of the LocalCluster (default: one per GPU for GPU sweeps, else one per 2
    /// cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Times a run is retried after its worker died, before it is recorded as failed.
    #[arg(long)]
    pub retries: Option<u32>,
}

pub fn sweep(args: SweepArgs) -> Result<(), CliError> {
    let python = std::env::var("IISPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let exe = std::env::current_exe().map_err(|e| CliError::Input(format!("cannot find this iisph binary: {e}")))?;
    let missing = |why: String| {
        CliError::Input(format!(
            "iisph sweep runs on Dask through the Python package, and {why}: pip install './crates/iisph-py[sweep]' (Python 3.9+), or set IISPH_PYTHON to a Python that has it"
        ))
    };
    let probe = Command::new(&python)
        .args(["-c", "import iisph.sweep"])
        .output()
        .map_err(|e| missing(format!("`{python}` could not be started ({e})")))?;
    if !probe.status.success() {
        return Err(missing(format!("`{python}` cannot import iisph")));
    }
    let mut cmd = Command::new(&python);
    cmd.args(["-m", "iisph", "sweep"]).arg(&args.file).arg("--out").arg(&args.out).env("IISPH_BIN", exe);
    if let Some(s) = &args.scheduler {
        cmd.args(["--scheduler", s]);
    }
    if let Some(n) = args.workers {
        cmd.args(["--workers", &n.to_string()]);
    }
    if let Some(n) = args.retries {
        cmd.args(["--retries", &n.to_string()]);
    }
    let status = cmd.status().map_err(|e| missing(format!("`{python}` could not be started ({e})")))?;
    match status.code() {
        Some(0) => Ok(()),
        // The engine printed its one line; its code is ours (2: a bad sweep file or a
        // missing package, 1: runs failed).
        Some(code) => Err(CliError::Quiet(code as u8)),
        None => Err(CliError::Input("the sweep engine was killed by a signal".into())),
    }
}
