//! # iisph-gpu
//!
//! The GPU side of iisph, on wgpu: device set-up ([`GpuContext`]), and so far the
//! neighbour-search building blocks that every pass needs, a GPU LSD radix sort of
//! (key, value) pairs ([`RadixSort`]) and the cell start/end ranges ([`CellRangesGpu`]),
//! each equal to its `iisph-core` twin on the same input (tested on lavapipe). The WGSL
//! lives in `shaders/` at the workspace root, one file per stage.
//!
//! Every IISPH pass is ported (one WGSL file each, on the shared shaders/common.wgsl, run
//! through [`Pass`]) and matches its CPU twin on the same input (tests/gpu.rs);
//! [`GpuSimulation`] ties them into a step with a GPU-resident pressure loop, and
//! [`Renderer`] draws billboards straight from its buffers.

mod buffers;
mod context;
mod params;
mod pass;
pub mod passes;
mod render;
mod sim;
pub mod solver;
mod sort;
mod timer;
pub mod wgsl;

pub use buffers::{Array, Counts, Elem, Len, ARRAYS};
pub use context::{default_xdg_runtime_dir, GpuContext};
pub use params::{spread_table, GpuParams};
pub use pass::{Access, Binding, Kind, Pass, PassDecl, COMMON, NEIGHBOURS};
pub use passes::PASSES;
pub use render::{view_projection, CameraUniform, ColorBy, Particles, RenderSettings, Renderer, BACKGROUND};
pub use sim::{bytes_per_fluid_particle, estimated_memory, GpuSimulation, LoopChunk, RenderBuffers, SolveStats};
pub use sort::{CellRangesGpu, RadixSort, RangeParams, ScanParams, SortParams, SortScratch};
pub use timer::Timer;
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
