//! # iisph-gpu
//!
//! The GPU side of iisph, on wgpu: device set-up ([`GpuContext`]); every GPU array declared
//! once ([`ARRAYS`], crates/iisph-gpu/src/buffers.rs); every pass declared once in the pass
//! table ([`PASSES`], [`passes`]), one WGSL entry point each in `shaders/`, composed with a
//! prelude of the constants Rust defines ([`wgsl`]) and checked against the table by naga
//! reflection (tests/pass_table.rs); a GPU LSD radix sort ([`RadixSort`]) and cell ranges
//! ([`CellRangesGpu`]); [`GpuSimulation`], the IISPH step with a GPU-resident pressure
//! loop, each pass equal to its iisph-core twin on the same input (tests/gpu.rs, on
//! lavapipe); and [`Renderer`], billboards or screen-space water drawn straight from the solver's
//! buffers. The one interface over the CPU and GPU backends (`Solver`) is the iisph-solver
//! crate's, which this crate does not know of.

mod buffers;
mod context;
pub mod layout;
mod pass;
pub mod passes;
mod render;
mod sim;
mod sort;
mod timer;
pub mod wgsl;

pub use buffers::{alias_problems, Array, Counts, Elem, Len, ARRAYS};
pub use context::{default_xdg_runtime_dir, GpuContext};
pub use layout::{spread_table, GpuParams, RangeParams, ScanParams, SolveStats, SortParams, MOVING_HEADER};
pub use pass::{size_problems, Access, Binding, Kind, Pass, PassDecl, Pipeline, PipelineDecl, Slot, COMMON, NEIGHBOURS};
pub use passes::{PASSES, PIPELINES};
pub use render::water::{EyeDepth, WaterUniform, ABSORPTION, SMOOTHING_ITERATIONS};
pub use render::{ramp, read_texture, view_projection, CameraUniform, ColorBy, Particles, RenderSettings, Renderer, Style, BACKGROUND};
pub use sim::{bytes_per_fluid_particle, cpu_only, estimated_memory, GpuSimulation, LoopChunk, RenderBuffers};
pub use sort::{CellRangesGpu, RadixSort, SortScratch};
pub use timer::Timer;
/// The wgpu this crate is built on, for callers that pass its types (a render target).
pub use wgpu;
pub use wgsl::{shader_source, SHADERS};

/// The GPU crate's errors; each displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No adapter (no Vulkan, Metal or DX12 device, not even a software one).
    #[error("no GPU adapter found ({0}); install a Vulkan driver (lavapipe: apt-get install mesa-vulkan-drivers)")]
    NoAdapter(String),
    /// The adapter refused the device (limits or features).
    #[error("the GPU adapter {adapter} refused a device: {reason}")]
    Device { adapter: String, reason: String },
    /// A scene, checkpoint or argument that cannot be used (bad input, as on the CPU).
    #[error("{0}")]
    Input(#[from] iisph_core::Error),
    /// A problem size the device cannot hold (memory, binding or texture limits).
    #[error("{0}")]
    ResourceLimit(String),
    /// The device was lost (driver reset, removal) or reported an error (a validation
    /// error is a bug of ours and ends up here too: wgpu reports both the same way).
    #[error("the GPU failed: {0}")]
    DeviceLost(String),
    /// Reading results back failed (mapping error).
    #[error("reading back from the GPU failed: {0}")]
    Readback(String),
    /// The simulation failed a step's checks (non-finite state, blow-up), as on the CPU.
    #[error("{0}")]
    Simulation(#[from] iisph_core::SimulationFailure),
}
