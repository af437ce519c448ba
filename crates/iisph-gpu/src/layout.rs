//! Everything shared across the Rust/WGSL line, declared once on the Rust side: the
//! constants the shaders' prelude is written from (`crate::wgsl::prelude`) and the structs
//! with WGSL twins. Each struct's field list is generated from its declaration
//! (`FIELDS`: name and byte offset, in order), and a test checks it against naga's layout
//! of the WGSL struct, so a field added on one side only fails there. Nothing here
//! depends on the rest of the crate: every module may use it.

use bytemuck::{Pod, Zeroable};
use iisph_core::grid::GridGeometry;
use iisph_core::passes::Params;
use iisph_core::Scene;

/// Words of the `moving` array (buffers.rs) before its keys: the moving count, the still
/// count, the box the moving particles reach (lo x, y, z, hi x, y, z, as f32 bits).
pub const MOVING_HEADER: u32 = 8;

/// Threads per workgroup of every particle pass and reduction.
pub const WORKGROUP_SIZE: u32 = 256;
/// The renderer's clear colour, also what tests take for "no particle here" (the shaders'
/// BACKGROUND, from the prelude).
pub const BACKGROUND: [u8; 4] = [26, 28, 33, 255];

/// Workgroups of the spheres style's passes over its particles that cover many pixels
/// (shaders/spheres.wgsl: each takes every BIG_GROUPS-th of their list).
pub const BIG_GROUPS: u32 = 64;

/// The side of the square workgroups of the water style's per-pixel passes.
pub const WATER_TILE: u32 = 16;
/// The water style's thickness sums are fixed point, this many units a particle radius
/// (shaders/water_splat.wgsl): a ray may cross 2^20 radii of water before a u32 word
/// overflows, and each particle's chord is rounded to 1/4096 of a radius.
pub const THICKNESS_UNITS: f32 = 4096.0;
/// Bits of the radix sort's digit: 256 digits, counted by a 256-thread block.
pub const RADIX_BITS: u32 = 8;
/// Elements per block of the radix sort and the prefix scan (one per thread; the
/// histogram clears one digit's count per thread, so it is also the digit count).
pub const SORT_BLOCK: u32 = 1 << RADIX_BITS;

/// Words of the radix sort's digit counts for `n` keys: one per digit per block.
pub const fn sort_counts_words(n: u32) -> u64 {
    let n = if n == 0 { 1 } else { n };
    SORT_BLOCK as u64 * n.div_ceil(SORT_BLOCK) as u64
}

/// `SolveStats::flags` bits: a new position or velocity is not finite; a velocity or a
/// position before the step was not finite. (A blow-up needs no flag: it is decided from
/// the step's largest speed, by iisph-core's rule.)
pub const FLAG_NON_FINITE: u32 = 1;
pub const FLAG_SOURCE_VELOCITY: u32 = 2;
pub const FLAG_SOURCE_POSITION: u32 = 4;

/// `twins! { /// doc  pub struct Name { pub field: Type, ... } ... }`: each struct
/// `repr(C)` and `Pod`, with `Name::FIELDS`, its fields' names and offsets in order.
macro_rules! twins {
    ($( $(#[$meta:meta])* pub struct $name:ident { $( $(#[$fmeta:meta])* pub $field:ident: $ty:ty, )+ } )+) => {
        $(
            $(#[$meta])*
            #[repr(C)]
            #[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
            pub struct $name { $( $(#[$fmeta])* pub $field: $ty, )+ }

            impl $name {
                /// Every field's name and byte offset, in declaration order.
                pub const FIELDS: &[(&str, usize)] = &[$( (stringify!($field), std::mem::offset_of!($name, $field)), )+];
            }
        )+
    };
}

twins! {
/// The uniform every solver pass reads. Field order and padding match the WGSL struct
/// (checked against naga's layout by a test).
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
    /// The pressure loop's settings (`[solver]`): it stops under `solver_target`, the mean
    /// compression the CPU sets before each step (`iisph_core::sim::next_solver_target`),
    /// once `min_iterations` ran, or at `max_iterations`.
    pub min_iterations: u32,
    pub max_iterations: u32,
    pub solver_target: f32,
    /// `solver.warm_start`: the fraction of the last pressure the solve starts from.
    pub warm_start: f32,
    /// The particles born by the step's end (`iisph_core::scene::Flow::born`): the search
    /// gives the rest `UNBORN_KEY`.
    pub n_born: u32,
    /// The drains' boxes in `drains` (min, max as pairs; `[[drain]]`).
    pub n_drains: u32,
    pub _pad2: u32,
    pub drains: [[f32; 4]; 2 * iisph_core::scene::MAX_DRAINS],
    /// The walls' cores (`Scene::breach_zone`): inner min, inner max, outer min,
    /// outer max (w unused).
    pub breach: [[f32; 4]; 4],
}

/// The Rust twin of `SolveStats` in shaders/solve.wgsl.
pub struct SolveStats {
    pub iterations: u32,
    pub done: u32,
    pub n_active: u32,
    pub solver_error: f32,
    pub avg_density_error: f32,
    pub max_density_error: f32,
    /// From here on written with atomics by the particle passes (the prelude's STAT_*
    /// are these offsets) and cleared at the start of each step.
    pub max_speed: f32,
    pub flags: u32,
    /// Failing particles' sorted indices, inverted (`!i`; 0: none).
    pub non_finite: u32,
    pub source: u32,
    pub flying: u32,
    pub lost: u32,
    pub outside: u32,
    pub drained: u32,
    /// Fluid in the walls' cores (`iisph_core::StepStats::breached`).
    pub breached: u32,
}

/// The uniform of radix_sort.wgsl (`SortParams`; layout checked against naga's by a test).
pub struct SortParams {
    pub n: u32,
    /// The digit's lowest bit in this pass.
    pub shift: u32,
    pub num_blocks: u32,
    /// Workgroups along x of the 2D dispatch.
    pub groups_x: u32,
}

/// The uniform of prefix_scan.wgsl (`ScanParams`).
pub struct ScanParams {
    pub len: u32,
    pub groups_x: u32,
}

/// The uniform of cell_ranges.wgsl (`RangeParams`).
pub struct RangeParams {
    pub n: u32,
    pub key_count: u32,
    pub groups_x: u32,
    pub _pad: u32,
}

/// The Rust twin of `Camera` in shaders/billboard.wgsl (176 bytes).
pub struct CameraUniform {
    pub view: [[f32; 4]; 4],
    pub proj: [[f32; 4]; 4],
    pub light: [f32; 4],
    pub radius: f32,
    pub color_by: u32,
    pub lo: f32,
    pub hi: f32,
    /// Fluid particles below this height are not drawn: the lost ones, parked below the
    /// bottom of the neighbour grid (`iisph_core::sim`).
    pub hide_below: f32,
    /// The water style's depth splats, in particle radii: 1.25 in 3D, where the outline then
    /// matches the surface mesh's (intersection over union 0.95-0.99 on the README frames
    /// against 0.87-0.97 at 1, `scripts/silhouette_iou.py`); 1.5 in a 2D scene, whose one
    /// layer of particles on a square lattice leaves gaps between discs of radius r (the
    /// diagonal half-gap is 0.71 spacings = 1.41 r).
    pub depth_splat: f32,
    /// kg/m^3: the water style's spray is where a particle's density is a small fraction
    /// of it (shaders/water_splat.wgsl, `spray_of`).
    pub rest_density: f32,
    /// The water style's thickness is splatted at 1 / this of the frame's resolution (the
    /// renderer's `water::thickness_down`).
    pub thickness_down: f32,
}

/// The Rust twin of `Water` in shaders/billboard.wgsl (64 bytes), the water style's uniform.
pub struct WaterUniform {
    pub screen: [f32; 4],
    /// The world's up direction in view space; w: a 2D scene's particle plane's eye
    /// distance (0 in 3D: the planar composite's flag).
    pub up: [f32; 4],
    pub smoothing: [f32; 4],
    pub limits: [f32; 4],
}

/// The uniform of water_splat.wgsl (`SplatParams`): the water style's splat pass.
pub struct SplatParams {
    /// Fluid particles, and workgroups along x of the 2D dispatch.
    pub n: u32,
    pub groups_x: u32,
    /// The frame's size, pixels, and the thickness target's (the frame's over
    /// `thickness_down`, rounded up).
    pub width: u32,
    pub height: u32,
    pub thickness_width: u32,
    pub thickness_height: u32,
    pub _pad: [u32; 2],
}
}

impl GpuParams {
    /// The uniform of a scene's solver constants (`Params::from_scene`), its grid, its
    /// particle counts and the dispatch width `groups_x`.
    pub fn new(k: &Params, grid: &GridGeometry, scene: &Scene, n_fluid: usize, n_boundary: usize, groups_x: u32) -> Self {
        let (box_min, box_max) = scene.domain_box();
        Self {
            origin: grid.origin.to_array(),
            inv_cell: 1.0 / grid.cell_size,
            dims: grid.dims,
            n_fluid: n_fluid as u32,
            h: k.kernel.h,
            h2: k.kernel.h2(),
            sigma: k.kernel.sigma(),
            grad_sigma: k.kernel.grad_sigma(),
            mass: k.mass,
            rest_density: k.rest_density,
            dt: k.dt,
            n_boundary: n_boundary as u32,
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
            min_iterations: scene.solver.min_iterations,
            max_iterations: scene.solver.max_iterations,
            // Set before each step (`GpuSimulation::set_step`).
            solver_target: 0.0,
            warm_start: k.warm_start,
            n_born: n_fluid as u32,
            n_drains: scene.drains.len() as u32,
            _pad2: 0,
            drains: {
                let mut boxes = [[0.0; 4]; 2 * iisph_core::scene::MAX_DRAINS];
                for (k, (lo, hi)) in scene.drain_boxes().into_iter().enumerate() {
                    boxes[2 * k] = lo.extend(0.0).to_array();
                    boxes[2 * k + 1] = hi.extend(0.0).to_array();
                }
                boxes
            },
            breach: {
                let z = scene.breach_zone();
                [z.inner.0, z.inner.1, z.outer.0, z.outer.1].map(|c| c.extend(0.0).to_array())
            },
        }
    }
}

/// The grid's per-axis key tables concatenated x, y, z, as shaders/common.wgsl reads them.
pub fn spread_table(grid: &GridGeometry) -> Vec<u32> {
    grid.spread.iter().flatten().copied().collect()
}
