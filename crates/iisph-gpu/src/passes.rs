//! The pass table: every pass of the GPU step, declared once as data. A row is the entry
//! point, how it is dispatched (it walks neighbours, runs over the particles, or is one
//! workgroup), its WGSL file, and its own bindings by name with their access; the shared
//! bindings come first ([`crate::pass::NEIGHBOURS`] or [`crate::pass::COMMON`]). Bind
//! group layouts and bind groups are built from the rows, and a test reflects every
//! shader with naga and checks every row against it (name, binding number, access,
//! type), so the table and the WGSL cannot drift apart unnoticed.
//!
//! Adding a pass is one row here and one WGSL file (docs/extending.md has an example);
//! `GpuSimulation::step` then records it where it belongs in the step.
//!
//! The sort's, scan's and cell ranges' entry points are [`PIPELINES`], rows of the same
//! shape whose bindings carry their element types (their buffers are the caller's: the
//! sort's ping-pong halves, the scan's levels). The same test checks them, and requires a
//! row in one table or the other for every `@compute` entry point in shaders/.

use crate::buffers::{Buffers, Elem};
use crate::pass::{bind, Access, Kind, Pass, PassDecl, PipelineDecl, Slot};
use crate::{GpuContext, GpuParams};

macro_rules! passes {
    ($( $(#[doc = $doc:literal])+ $entry:ident: $kind:ident $file:literal [$( $buf:ident: $access:ident ),* $(,)?]; )+) => {
        /// The rows of the pass table, in step order.
        pub const PASSES: &[PassDecl] = &[$(
            PassDecl { entry: stringify!($entry), file: $file, kind: Kind::$kind, own: &[$( bind!($buf, $access) ),*] },
        )+];

        /// The passes of the table, built.
        pub(crate) struct Passes { $( $(#[doc = $doc])+ pub $entry: Pass, )+ }

        impl Passes {
            pub(crate) fn new(ctx: &GpuContext, params: &GpuParams, buffers: &Buffers) -> Self {
                let row = |entry: &str| PASSES.iter().find(|p| p.entry == entry).unwrap();
                Self { $( $entry: Pass::declared(ctx, params, buffers, row(stringify!($entry))), )+ }
            }
        }
    };
}

passes! {
    /// v_new = v_adv = v + dt (g + a_visc), d_ii; flags a non-finite state it starts from.
    predict_advection: Walks "predict_advection.wgsl" [
        v: Read, rho: Read, v_new: ReadWrite, d_ii: ReadWrite, stats: ReadWrite, boundary_friction: Read, boundary_v: Read,
    ];
    /// rho_adv, a_ii, and the warm start p *= 0.5.
    compute_aii: Walks "compute_aii.wgsl" [
        v_new: Read, rho: Read, d_ii: Read, rho_adv: ReadWrite, a_ii: ReadWrite, p: ReadWrite, boundary_v: Read,
    ];
    /// Resets the loop's counters and arms its indirect dispatch.
    begin_solve: Single "solve.wgsl" [stats: ReadWrite, args: ReadWrite, residual_partials: Read, density_partials: Read];
    /// Loop, an extrapolated boundary only (also once after the loop): p_b from the fluid's
    /// p; each thread of the fluid-sized dispatch takes every threads-th boundary sample.
    extrapolate_boundary: Walks "extrapolate_boundary.wgsl" [rho: Read, p: Read, boundary_p: ReadWrite];
    /// Loop: t = sum_j d_ij p_j + d_ii p_i (+ sum_b d_ib p_b where the boundary has its own).
    compute_sum_dij_pj: Walks "compute_sum_dij_pj.wgsl" [rho: Read, d_ii: Read, p: Read, t: ReadWrite, boundary_p: Read];
    /// Loop: the Jacobi update into p_next and the per-workgroup residual sums.
    compute_pressure: Walks "compute_pressure.wgsl" [
        rho: Read, rho_adv: Read, d_ii: Read, a_ii: Read, t: Read, p: Read, p_next: ReadWrite, residual_partials: ReadWrite,
    ];
    /// Loop: p = p_next.
    accept_pressure: Particles "accept_pressure.wgsl" [p_next: Read, p: ReadWrite];
    /// Loop: the mean residual and the stopping rule; empties the dispatch once it holds.
    reduce_residual: Single "solve.wgsl" [stats: ReadWrite, args: ReadWrite, residual_partials: Read, density_partials: Read];
    /// Rigid bodies only, after the loop: the fluid's force on each moving particle, read
    /// back and summed per body on the host (passes.rs `moving_forces`).
    moving_forces: Walks "moving_forces.wgsl" [
        v: Read, rho: Read, p: Read, boundary_friction: Read, boundary_v: Read, moving_force: ReadWrite,
    ];
    /// x_new, v_new = v_adv + dt a_p (ballistic when flying), the checks and the top speed.
    integrate: Walks "integrate.wgsl" [rho: Read, p: Read, x_new: ReadWrite, v_new: ReadWrite, stats: ReadWrite, boundary_p: Read];
    /// WCSPH: the Tait pressure from rho.
    compute_pressure_tait: Particles "compute_pressure_tait.wgsl" [rho: Read, p: ReadWrite];
    /// Sort keys of x_new and the flying, lost and outside counts.
    compute_keys: Particles "neighbour_search.wgsl" [
        keys: ReadWrite, values: ReadWrite, x_new: Read, v_new: Read, p_next: Read, id_unsorted: Read,
        x: ReadWrite, v: ReadWrite, p: ReadWrite, id: ReadWrite, stats: ReadWrite,
    ];
    /// After the sort: gathers x, v, p, id into key order.
    reorder: Particles "neighbour_search.wgsl" [
        keys: ReadWrite, values: ReadWrite, x_new: Read, v_new: Read, p_next: Read, id_unsorted: Read,
        x: ReadWrite, v: ReadWrite, p: ReadWrite, id: ReadWrite, stats: ReadWrite,
    ];
    /// rho, and the per-workgroup measured compression.
    compute_density: Walks "compute_density.wgsl" [rho: ReadWrite, density_partials: ReadWrite];
    /// The measured mean and largest compression and the active count.
    reduce_density: Single "solve.wgsl" [stats: ReadWrite, args: ReadWrite, residual_partials: Read, density_partials: Read];
}

macro_rules! pipelines {
    ($( $(#[doc = $doc:literal])+ $entry:ident: $file:literal [$( $name:ident: $access:ident $elem:ident ),* $(,)?]; )+) => {
        /// The sort's, scan's and cell ranges' entry points.
        pub const PIPELINES: &[PipelineDecl] = &[$(
            PipelineDecl {
                entry: stringify!($entry),
                file: $file,
                slots: &[$( Slot { name: stringify!($name), access: Access::$access, elem: Elem::$elem } ),*],
            },
        )+];
    };
}

/// The row of [`PIPELINES`] for `entry`.
pub fn pipeline(entry: &str) -> &'static PipelineDecl {
    PIPELINES.iter().find(|p| p.entry == entry).unwrap_or_else(|| panic!("no pipeline `{entry}` in the table"))
}

pipelines! {
    /// Each block's digit counts of the keys (bindings 2 to 4 bound, unused).
    histogram: "radix_sort.wgsl" [
        params: Uniform SortParams, keys_in: Read U32, values_in: Read U32, keys_out: ReadWrite U32, values_out: ReadWrite U32,
        counts: ReadWrite U32,
    ];
    /// The stable scatter of keys and values to their digit's place.
    scatter: "radix_sort.wgsl" [
        params: Uniform SortParams, keys_in: Read U32, values_in: Read U32, keys_out: ReadWrite U32, values_out: ReadWrite U32,
        counts: ReadWrite U32,
    ];
    /// One level of the exclusive scan: each block scanned, its total into sums.
    scan_blocks: "prefix_scan.wgsl" [params: Uniform ScanParams, data: ReadWrite U32, sums: ReadWrite U32];
    /// Adds each block's scanned total back into the level below.
    add_sums: "prefix_scan.wgsl" [params: Uniform ScanParams, data: ReadWrite U32, sums: ReadWrite U32];
    /// Every cell empty (sorted_keys bound, unused).
    clear_ranges: "cell_ranges.wgsl" [params: Uniform RangeParams, sorted_keys: Read U32, cell_start: ReadWrite U32, cell_end: ReadWrite U32];
    /// Each cell's start and end from the key-sorted keys.
    find_ranges: "cell_ranges.wgsl" [params: Uniform RangeParams, sorted_keys: Read U32, cell_start: ReadWrite U32, cell_end: ReadWrite U32];
    /// The water style's thickness and nearest surface emptied, one thread per word (the
    /// renderer's, not the solver's; cam, x, rho and opaque bound, unused).
    water_clear: "water_splat.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, rho: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, thickness_sum: ReadWrite U32, big: ReadWrite U32,
    ];
    /// Then added into, one thread per fluid particle.
    water_splat: "water_splat.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, rho: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, thickness_sum: ReadWrite U32, big: ReadWrite U32,
    ];
    /// The same for the particles covering many pixels, a workgroup each.
    water_splat_big: "water_splat.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, rho: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, thickness_sum: ReadWrite U32, big: ReadWrite U32,
    ];
    /// The splat's depth keys as eye distances, in place (depth_in bound, unused).
    water_resolve_depth: "water_smooth.wgsl" [cam: Uniform Camera, water: Uniform Water, depth_in: Read F32, depth_out: ReadWrite U32];
    /// The water's narrow-range filter along x, a thread per pixel.
    water_smooth_x: "water_smooth.wgsl" [cam: Uniform Camera, water: Uniform Water, depth_in: Read F32, depth_out: ReadWrite U32];
    /// The same along y.
    water_smooth_y: "water_smooth.wgsl" [cam: Uniform Camera, water: Uniform Water, depth_in: Read F32, depth_out: ReadWrite U32];
    /// The spheres style's visibility buffer emptied, a thread per pixel (the renderer's;
    /// each of its four entry points binds the same list and uses part of it).
    spheres_clear: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// Each pixel's nearest sphere surface, a thread per fluid particle.
    spheres_depth: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// The same for the particles covering many pixels, a workgroup per particle.
    spheres_depth_big: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// The particle whose surface that is, a thread per fluid particle.
    spheres_id: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// The same for the particles covering many pixels, a workgroup per particle.
    spheres_id_big: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// Its shading over the opaque scene, and the surface's depth, a thread per pixel.
    spheres_shade: "spheres.wgsl" [
        cam: Uniform Camera, splat: Uniform SplatParams, x: Read Vec4, v: Read F32, p: Read F32, opaque: Read DepthTexture,
        depth_keys: ReadWrite U32, ids: ReadWrite U32, scene: Read Texture, frame: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
        big: ReadWrite U32,
    ];
    /// The water's colour over the opaque scene, and its surface's depth, a thread per pixel.
    water_composite: "water.wgsl" [
        cam: Uniform Camera, water: Uniform Water, depth_in: Read F32, thickness_sum: Read U32, scene: Read Texture,
        composed: ReadWrite StorageTexture, surface_depth: ReadWrite F32,
    ];
}
