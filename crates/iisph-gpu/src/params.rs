//! `GpuParams`, the Rust twin of `Params` in shaders/common.wgsl, and the upload of the
//! static scene data (grid key tables, boundary) the passes share.

use bytemuck::{Pod, Zeroable};
use iisph_core::grid::GridGeometry;
use iisph_core::kernel::CubicSpline;

/// The uniform every solver pass reads. Field order and padding match the WGSL struct
/// (checked against naga's layout by a test).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub origin: [f32; 3],
    pub inv_cell: f32,
    pub dims: [u32; 3],
    pub n_fluid: u32,
    pub h: f32,
    pub h2: f32,
    pub sigma: f32,
    pub grad_sigma: f32,
    pub mass: f32,
    pub rest_density: f32,
    pub dt: f32,
    pub n_boundary: u32,
    pub groups_x: u32,
    pub omega: f32,
    pub viscosity: f32,
    pub tait_exponent: f32,
    pub gravity: [f32; 3],
    pub tait_stiffness: f32,
    /// The box of the escaped count (`Scene::domain_box`).
    pub box_min: [f32; 3],
    pub pad0: u32,
    pub box_max: [f32; 3],
    pub pad1: u32,
}

impl GpuParams {
    /// The parameters of a grid, kernel and particle set (counts, dispatch width, omega,
    /// viscosity, gravity and the Tait constants are set by the caller).
    pub fn new(grid: &GridGeometry, kernel: &CubicSpline, mass: f32, rest_density: f32, dt: f32) -> Self {
        let pi = std::f32::consts::PI;
        let h = kernel.h;
        let sigma = 8.0 / (pi * h * h * h);
        Self {
            origin: grid.origin.to_array(),
            inv_cell: 1.0 / grid.cell_size,
            dims: grid.dims,
            h,
            h2: h * h,
            sigma,
            grad_sigma: 6.0 * sigma / h,
            mass,
            rest_density,
            dt,
            ..Default::default()
        }
    }
}

/// The grid's per-axis key tables concatenated x, y, z, as shaders/common.wgsl reads them.
pub fn spread_table(grid: &GridGeometry) -> Vec<u32> {
    grid.spread.iter().flatten().copied().collect()
}
