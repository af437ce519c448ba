//! The core crate's errors. Each displays as one line that names the problem; the CLI
//! maps the variants to exit codes (2 for bad input, 3 for a failed simulation).

use thiserror::Error;

/// Everything the core crate can fail with.
#[derive(Debug, Error)]
pub enum Error {
    /// A scene file or override that cannot be used (parse error, unknown key, bad value).
    #[error("{0}")]
    Scene(String),
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The simulation produced a state it cannot continue from.
    #[error("{0}")]
    Simulation(#[from] SimulationFailure),
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().display().to_string(), source }
    }

    /// True for errors the user caused with their input (exit code 2).
    pub fn is_input_error(&self) -> bool {
        matches!(self, Error::Scene(_))
    }
}

/// Why a step failed. The state before the failing step is kept intact, so the caller can
/// write it out as the last good state.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SimulationFailure {
    /// A position or velocity became NaN or infinite.
    #[error(
        "step {step}: particle {particle} has a non-finite {field}; the time step is probably \
         too large for the speeds seen (largest speed before the step {max_speed:.3} m/s)"
    )]
    NonFinite { step: u64, particle: u32, field: &'static str, max_speed: f32 },
    /// A particle moved more than one support radius in one step: the neighbour search can
    /// no longer follow it and the run is blowing up.
    #[error(
        "step {step}: particle {particle} moved {distance:.4} m in one step, more than the \
         support radius {support:.4} m (speed {speed:.2} m/s); the simulation is blowing up, \
         reduce the time step"
    )]
    BlowUp { step: u64, particle: u32, distance: f32, support: f32, speed: f32 },
    /// A step failed its checks ([`crate::timestep`]) however often it was retaken with
    /// half the time step.
    #[error(
        "step {step}: {reason} (particle {particle}), still after {retakes} retakes with half the step down to \
         {dt:.3e} s; the flow is too violent for this resolution and time step (resume last_good.iisph with \
         --set simulation.time_step=... or a finer simulation.spacing in a new run)"
    )]
    Rejected { step: u64, particle: u32, reason: String, retakes: u32, dt: f32 },
}

impl SimulationFailure {
    /// The blow-up rule of every backend: a step of `dt` whose fastest particle, at
    /// `max_speed`, moved more than the support radius `h` fails (the neighbour search can
    /// no longer follow it). `fastest` names that particle (scene order); it is only asked
    /// for when the step fails (the GPU reads it back then).
    pub fn check_motion<E>(
        step: u64,
        max_speed: f32,
        dt: f32,
        h: f32,
        fastest: impl FnOnce() -> Result<u32, E>,
    ) -> Result<Option<SimulationFailure>, E> {
        let distance = max_speed * dt;
        if distance > h {
            return Ok(Some(SimulationFailure::BlowUp { step, particle: fastest()?, distance, support: h, speed: max_speed }));
        }
        Ok(None)
    }
}
