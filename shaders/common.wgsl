// Shared by every solver pass (prepended to each pass's source by iisph-gpu, since WGSL
// has no include): the parameters, the cubic spline kernel and the z-order cell keys,
// each the twin of its iisph-core function (kernel.rs, grid.rs).

// Rust twin: iisph_gpu::GpuParams (a test checks every offset against naga's layout).
struct Params {
    // Grid origin (lower corner of cell 0) and 1 / cell size.
    origin: vec3<f32>,
    inv_cell: f32,
    // Cells along x, y, z, and the fluid particle count.
    dims: vec3<u32>,
    n_fluid: u32,
    // Support radius h, h^2, 8 / (pi h^3), 48 / (pi h^4).
    h: f32,
    h2: f32,
    sigma: f32,
    grad_sigma: f32,
    // Fluid particle mass (kg), rest density (kg/m^3), time step (s), boundary count.
    mass: f32,
    rest_density: f32,
    dt: f32,
    n_boundary: u32,
    // Workgroups along x of 2D dispatches; relaxed Jacobi weight; kinematic viscosity.
    groups_x: u32,
    omega: f32,
    viscosity: f32,
    tait_exponent: f32,
    gravity: vec3<f32>,
    tait_stiffness: f32,
    // The box of the escaped count (the domain up to the wall tops).
    box_min: vec3<f32>,
    pad0: u32,
    box_max: vec3<f32>,
    pad1: u32,
}

// The bindings every pass shares (iisph_gpu::Pass binds them first, in this order).
@group(0) @binding(0) var<uniform> params: Params;
// The per-axis key tables of grid.rs, concatenated: x (dims.x), then y, then z.
@group(0) @binding(1) var<storage, read> spread: array<u32>;
// Fluid positions (w unused) in key-sorted order, and their cell ranges.
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> fluid_start: array<u32>;
@group(0) @binding(4) var<storage, read> fluid_end: array<u32>;
// Boundary positions with psi_b = rho0 V_b in w, key-sorted, and their cell ranges.
@group(0) @binding(5) var<storage, read> boundary: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> boundary_start: array<u32>;
@group(0) @binding(7) var<storage, read> boundary_end: array<u32>;

const INVALID_KEY: u32 = 0xffffffffu;

// W(r), cubic spline with support h (kernel.rs `CubicSpline::w`).
fn kernel_w(r: f32) -> f32 {
    let q = r / params.h;
    if (q <= 0.5) {
        return params.sigma * (6.0 * q * q * (q - 1.0) + 1.0);
    }
    if (q <= 1.0) {
        let t = 1.0 - q;
        return params.sigma * 2.0 * t * t * t;
    }
    return 0.0;
}

// grad_i W for r = x_i - x_j (kernel.rs `CubicSpline::grad_w`).
fn kernel_grad_w(r: vec3<f32>) -> vec3<f32> {
    let d2 = dot(r, r);
    if (d2 >= params.h2 || d2 <= 1e-18 * params.h2) {
        return vec3<f32>(0.0);
    }
    let d = sqrt(d2);
    let q = d / params.h;
    var f: f32;
    if (q <= 0.5) {
        f = q * (3.0 * q - 2.0);
    } else {
        let t = 1.0 - q;
        f = -t * t;
    }
    return r * (params.grad_sigma * f / d);
}

// Integer cell of p (grid.rs `cell_coords`).
fn cell_coords(p: vec3<f32>) -> vec3<i32> {
    return vec3<i32>(floor((p - params.origin) * params.inv_cell));
}

// Key of neighbour cell `c` (0..27, z slowest, x fastest, as grid.rs walks them) of the
// cell `c0`, or INVALID_KEY outside the grid.
fn neighbour_cell(c0: vec3<i32>, c: u32) -> u32 {
    let cell = c0 + vec3<i32>(i32(c % 3u) - 1, i32(c / 3u % 3u) - 1, i32(c / 9u) - 1);
    let dims = vec3<i32>(params.dims);
    if (any(cell < vec3<i32>(0)) || any(cell >= dims)) {
        return INVALID_KEY;
    }
    return spread[u32(cell.x)] | spread[u32(dims.x + cell.y)] | spread[u32(dims.x + dims.y + cell.z)];
}

// Particles outside the grid (x.w set by `reorder`: 1 flying, 2 lost) have no neighbours
// and are skipped by every neighbour pass; `integrate` moves the flying ballistically.
const FLYING: f32 = 1.0;
const LOST: f32 = 2.0;
fn escaped(i: u32) -> bool {
    return x[i].w != 0.0;
}

// Words of the solve-stats buffer (SolveStats in solve.wgsl, iisph_gpu::SolveStats) that
// the particle passes update with atomics, cleared at the start of each step: the largest
// speed (f32 bits: non-negative floats order as their bits), the failure flags and the
// failing particles' (sorted) indices, stored inverted (!i) so atomicMax keeps the lowest
// and 0 means none; and the counts of the neighbour search.
const STAT_MAX_SPEED: u32 = 11u;
const STAT_FLAGS: u32 = 12u;
const STAT_NON_FINITE: u32 = 13u;
const STAT_SOURCE: u32 = 14u;
const STAT_BLOW_UP: u32 = 15u;
const STAT_DISTANCE: u32 = 16u;
const STAT_FLYING: u32 = 17u;
const STAT_LOST: u32 = 18u;
const STAT_OUTSIDE: u32 = 19u;
// STAT_FLAGS bits: a new position or velocity is not finite; a particle moved more than
// h in the step; a velocity or a position before the step was not finite already.
const FLAG_NON_FINITE: u32 = 1u;
const FLAG_BLOW_UP: u32 = 2u;
const FLAG_SOURCE_VELOCITY: u32 = 4u;
const FLAG_SOURCE_POSITION: u32 = 8u;

// Neither NaN nor infinite (by the exponent bits: no comparison a compiler may fold).
fn finite3(v: vec3<f32>) -> bool {
    return all((bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u)) != vec3<u32>(0x7f800000u));
}

// Linear invocation index of a 2D dispatch of 256-wide workgroups.
fn invocation(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * params.groups_x * 256u;
}
