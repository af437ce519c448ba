//! `GpuParams`, the Rust twin of `Params` in shaders/common.wgsl, and the grid's key
//! tables as the passes read them.

use crate::buffers::Counts;
use bytemuck::{Pod, Zeroable};
use iisph_core::grid::GridGeometry;
use iisph_core::passes::Params;
use iisph_core::Scene;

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
    /// `2 (d + 2) nu`: the viscosity term's factor times the kinematic viscosity.
    pub viscosity_coef: f32,
    pub tait_exponent: f32,
    pub gravity: [f32; 3],
    pub tait_stiffness: f32,
    /// The box of the escaped count (`Scene::domain_box`).
    pub box_min: [f32; 3],
    /// `2 (d + 2)` where a wall has friction (the boundary viscosity term), else 0.
    pub friction_coef: f32,
    pub box_max: [f32; 3],
    /// The fraction of the existing compression the step removes (`Params::relax`).
    pub relax: f32,
    /// 1 where the boundary samples have pressures of their own (`boundary_p`, the
    /// extrapolated boundary), 0 for the mirrored one.
    pub own_boundary_pressure: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

impl GpuParams {
    /// The uniform of a scene's solver constants (`Params::from_scene`), its grid, its
    /// particle counts and the dispatch width `groups_x`.
    pub fn new(k: &Params, grid: &GridGeometry, scene: &Scene, counts: &Counts, groups_x: u32) -> Self {
        let (box_min, box_max) = scene.domain_box();
        Self {
            origin: grid.origin.to_array(),
            inv_cell: 1.0 / grid.cell_size,
            dims: grid.dims,
            n_fluid: counts.fluid as u32,
            h: k.kernel.h,
            h2: k.kernel.h2(),
            sigma: k.kernel.sigma(),
            grad_sigma: k.kernel.grad_sigma(),
            mass: k.mass,
            rest_density: k.rest_density,
            dt: k.dt,
            n_boundary: counts.boundary as u32,
            groups_x,
            omega: k.omega,
            viscosity_coef: k.viscosity_factor * k.viscosity,
            tait_exponent: k.tait_exponent,
            gravity: k.gravity.to_array(),
            tait_stiffness: k.tait_stiffness,
            box_min: box_min.to_array(),
            friction_coef: if k.wall_friction { k.viscosity_factor } else { 0.0 },
            box_max: box_max.to_array(),
            relax: k.relax,
            own_boundary_pressure: k.own_boundary_pressure() as u32,
            _pad0: 0,
            _pad1: 0,
            _pad2: 0,
        }
    }
}

/// The grid's per-axis key tables concatenated x, y, z, as shaders/common.wgsl reads them.
pub fn spread_table(grid: &GridGeometry) -> Vec<u32> {
    grid.spread.iter().flatten().copied().collect()
}
