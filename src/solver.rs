//! One interface over the CPU and GPU simulations for the run loop.

use crate::CliError;
use glam::Vec3;
use iisph_core::io::{state_hash, write_ply, Particles};
use iisph_core::{Error, Scene, Simulation, StepStats};
use iisph_gpu::GpuSimulation;
use std::path::Path;

/// The simulation a run steps.
pub enum Solver {
    Cpu(Box<Simulation>),
    Gpu(Box<GpuSimulation>),
}

impl Solver {
    pub fn step(&mut self) -> Result<StepStats, CliError> {
        match self {
            Solver::Cpu(s) => s.step().map_err(|e| CliError::Core(Error::Simulation(e))),
            Solver::Gpu(s) => {
                let st = s.step().map_err(CliError::Gpu)?;
                // The GPU path checks the fastest particle after the step (no last good
                // state is kept on the GPU yet).
                let h = s.scene().support_radius();
                let dt = s.scene().simulation.time_step;
                if !st.max_speed.is_finite() || st.max_speed * dt > h {
                    return Err(CliError::GpuFailure(format!(
                        "step {}: the fastest particle moves {} m/s ({} m per step, support radius {h} m): \
                         the simulation is blowing up, reduce the time step",
                        st.step,
                        st.max_speed,
                        st.max_speed * dt
                    )));
                }
                Ok(st)
            }
        }
    }

    pub fn scene(&self) -> &Scene {
        match self {
            Solver::Cpu(s) => s.scene(),
            Solver::Gpu(s) => s.scene(),
        }
    }

    pub fn fluid_count(&self) -> usize {
        match self {
            Solver::Cpu(s) => s.fluid_count(),
            Solver::Gpu(s) => s.fluid_count(),
        }
    }

    pub fn boundary_count(&self) -> usize {
        match self {
            Solver::Cpu(s) => s.boundary_count(),
            Solver::Gpu(s) => s.boundary_count(),
        }
    }

    pub fn steps(&self) -> u64 {
        match self {
            Solver::Cpu(s) => s.steps(),
            Solver::Gpu(s) => s.steps(),
        }
    }

    pub fn time(&self) -> f64 {
        match self {
            Solver::Cpu(s) => s.time(),
            Solver::Gpu(s) => s.time(),
        }
    }

    /// GPU time per pass of the last step (empty on the CPU or without timestamps).
    pub fn pass_ms(&self) -> Vec<(&'static str, f64)> {
        match self {
            Solver::Cpu(_) => Vec::new(),
            Solver::Gpu(s) => s.pass_ms().to_vec(),
        }
    }

    /// The GPU adapter, or None on the CPU.
    pub fn adapter(&self) -> Option<String> {
        match self {
            Solver::Cpu(_) => None,
            Solver::Gpu(s) => Some(s.adapter_name()),
        }
    }

    pub fn memory_bytes(&self) -> usize {
        match self {
            Solver::Cpu(s) => s.memory_bytes(),
            Solver::Gpu(s) => s.memory_bytes() as usize,
        }
    }

    /// Positions, velocities, densities, pressures in scene order.
    fn fields(&self) -> Result<(Vec<Vec3>, Vec<Vec3>, Vec<f32>, Vec<f32>), CliError> {
        match self {
            Solver::Cpu(s) => Ok((s.positions(), s.velocities(), s.densities(), s.pressures())),
            Solver::Gpu(s) => s.fields().map_err(CliError::Gpu),
        }
    }

    pub fn state_hash(&self) -> Result<String, CliError> {
        let (x, v, _, _) = self.fields()?;
        Ok(state_hash(&x, &v))
    }

    pub fn write_ply(&self, path: &Path) -> Result<(), CliError> {
        let (x, v, density, pressure) = self.fields()?;
        let p = Particles {
            scene: &self.scene().name,
            step: self.steps(),
            time: self.time(),
            x: &x,
            v: &v,
            density: &density,
            pressure: &pressure,
        };
        Ok(write_ply(path, &p)?)
    }
}
