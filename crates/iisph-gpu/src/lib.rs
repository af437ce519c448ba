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

mod context;
mod params;
mod pass;
mod render;
mod sim;
pub mod solver;
mod sort;
mod timer;

pub use context::{default_xdg_runtime_dir, GpuContext};
pub use params::{spread_table, GpuParams};
pub use pass::{Access, Pass};
pub use render::{view_projection, CameraUniform, ColorBy, Particles, RenderSettings, Renderer, BACKGROUND};
pub use sim::{estimated_memory, GpuSimulation, LoopChunk, RenderBuffers, SolveStats};
pub use sort::{CellRangesGpu, RadixSort};
pub use timer::Timer;

/// The GPU crate's errors; each displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No adapter (no Vulkan, Metal or DX12 device, not even a software one).
    #[error("no GPU adapter found ({0}); install a Vulkan driver (lavapipe: apt-get install mesa-vulkan-drivers)")]
    NoAdapter(String),
    /// The adapter refused the device (limits or features).
    #[error("the GPU adapter {adapter} refused a device: {reason}")]
    Device { adapter: String, reason: String },
    /// A problem size the device cannot hold.
    #[error("{0}")]
    TooLarge(String),
    /// The device was lost (driver reset, removal) or reported an error.
    #[error("the GPU failed: {0}")]
    DeviceLost(String),
    /// Reading results back failed (mapping error).
    #[error("reading back from the GPU failed: {0}")]
    Readback(String),
    /// The simulation failed a step's checks (non-finite state, blow-up), as on the CPU.
    #[error("{0}")]
    Simulation(#[from] iisph_core::SimulationFailure),
}

/// The WGSL sources, by file name, compiled into the crate.
pub const SHADERS: &[(&str, &str)] = &[
    ("radix_sort.wgsl", include_str!("../../../shaders/radix_sort.wgsl")),
    ("prefix_scan.wgsl", include_str!("../../../shaders/prefix_scan.wgsl")),
    ("cell_ranges.wgsl", include_str!("../../../shaders/cell_ranges.wgsl")),
    ("common.wgsl", include_str!("../../../shaders/common.wgsl")),
    ("compute_density.wgsl", include_str!("../../../shaders/compute_density.wgsl")),
    ("predict_advection.wgsl", include_str!("../../../shaders/predict_advection.wgsl")),
    ("compute_aii.wgsl", include_str!("../../../shaders/compute_aii.wgsl")),
    ("compute_sum_dij_pj.wgsl", include_str!("../../../shaders/compute_sum_dij_pj.wgsl")),
    ("compute_pressure.wgsl", include_str!("../../../shaders/compute_pressure.wgsl")),
    ("integrate.wgsl", include_str!("../../../shaders/integrate.wgsl")),
    ("neighbour_search.wgsl", include_str!("../../../shaders/neighbour_search.wgsl")),
    ("solve.wgsl", include_str!("../../../shaders/solve.wgsl")),
    ("compute_pressure_tait.wgsl", include_str!("../../../shaders/compute_pressure_tait.wgsl")),
    ("billboard.wgsl", include_str!("../../../shaders/billboard.wgsl")),
];

/// First line of a pass that needs shaders/common.wgsl prepended.
pub const REQUIRES_COMMON: &str = "// requires: common.wgsl";

/// The full source of a shader: common.wgsl first where the file asks for it.
pub fn shader_source(name: &str) -> String {
    let text = shader(name);
    if text.starts_with(REQUIRES_COMMON) {
        format!("{}\n{}", shader("common.wgsl"), text)
    } else {
        text.to_string()
    }
}

pub(crate) fn pass_module(ctx: &GpuContext, name: &str) -> wgpu::ShaderModule {
    ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(shader_source(name).into()),
    })
}

pub(crate) fn shader(name: &str) -> &'static str {
    SHADERS.iter().find(|(n, _)| *n == name).map(|(_, s)| *s).expect("a bundled shader")
}
