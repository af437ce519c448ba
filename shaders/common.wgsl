// Shared by every solver pass (a pass asks for it on its first line, `// requires:`, and
// iisph-gpu prepends it, since WGSL has no include): the parameters, the cubic spline
// kernel and the z-order cell keys, each the twin of its iisph-core function (kernel.rs,
// grid.rs). The constants Rust defines (WORKGROUP_SIZE, INVALID_KEY, STAT_*, FLAG_*, ...)
// come before everything, in a prelude iisph-gpu writes (crates/iisph-gpu/src/wgsl.rs).

// Rust twin: iisph_gpu::GpuParams (a test checks every offset against naga's layout).
struct Params {
    // Grid origin (lower corner of cell 0) and 1 / cell size.
    origin: vec3<f32>,
    inv_cell: f32,
    // Cells along x, y, z, and the fluid particle count.
    dims: vec3<u32>,
    n_fluid: u32,
    // Support radius h, h^2, 8 / (pi h^3), 48 / (pi h^4) (2D: 40 / (7 pi h^2), 6 / h of it).
    h: f32,
    h2: f32,
    sigma: f32,
    grad_sigma: f32,
    // Fluid particle mass (kg), rest density (kg/m^3), time step (s), boundary count.
    mass: f32,
    rest_density: f32,
    dt: f32,
    n_boundary: u32,
    // Workgroups along x of 2D dispatches; relaxed Jacobi weight; 2 (d + 2) times the
    // kinematic viscosity (d = 3, or 2 in a 2D scene).
    groups_x: u32,
    omega: f32,
    viscosity_coef: f32,
    tait_exponent: f32,
    gravity: vec3<f32>,
    tait_stiffness: f32,
    // The box of the escaped count (the domain up to the wall tops).
    box_min: vec3<f32>,
    // 2 (d + 2) where a wall has friction (the boundary viscosity term), else 0.
    friction_coef: f32,
    box_max: vec3<f32>,
    // The fraction of the existing compression the step removes (passes.rs Params::relax).
    relax: f32,
    // 1 where the boundary samples have pressures of their own (boundary_p: the
    // extrapolated boundary), 0 for the mirrored one.
    own_boundary_pressure: u32,
    // The pressure loop's settings (solve.wgsl; the stats hold only its results).
    min_iterations: u32,
    max_iterations: u32,
    solver_target: f32,
    // The fraction of the last pressure the solve starts from (compute_aii).
    warm_start: f32,
    // The particles born by the step's end (the rest are the emitters' unborn), and the
    // drains' boxes (min, max pairs).
    n_born: u32,
    n_drains: u32,
    _pad2: u32,
    drains: array<vec4<f32>, 16>,
    // The walls' cores (iisph_core::scene::BreachZone): inner min, inner max, outer
    // min, outer max.
    breach: array<vec4<f32>, 4>,
}

// Bindings 0 and 1 of every solver pass (iisph_gpu's pass table declares them first).
// params is a storage buffer, not a uniform one, because it changes every step (dt, the
// solver's target): lavapipe inlines uniform contents and compiled every pass again each
// step, 8-15 MB of memory a step (`resident_memory_stays_flat_over_steps`).
@group(0) @binding(0) var<storage, read> params: Params;
// The per-axis key tables of grid.rs, concatenated: x (dims.x), then y, then z.
@group(0) @binding(1) var<storage, read> spread: array<u32>;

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
    if (d2 >= params.h2 || d2 <= COINCIDENT * params.h2) {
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

// Key of the cell with integer coordinates `cell` (grid.rs `key_of`), or INVALID_KEY
// outside the grid.
fn cell_key(cell: vec3<i32>) -> u32 {
    let dims = vec3<i32>(params.dims);
    if (any(cell < vec3<i32>(0)) || any(cell >= dims)) {
        return INVALID_KEY;
    }
    return spread[u32(cell.x)] | spread[u32(dims.x + cell.y)] | spread[u32(dims.x + dims.y + cell.z)];
}

// Marks of the particles outside the grid, in x.w (set by `reorder`: 1 flying, 2 lost;
// 0 in the grid). They have no neighbours; `integrate` moves the flying ballistically.
const FLYING: f32 = 1.0;
const LOST: f32 = 2.0;

// The solve-stats words the particle passes update with atomics (STAT_* in the prelude,
// the word offsets of iisph_gpu::SolveStats), cleared at the start of each step: the
// largest speed (f32 bits: non-negative floats order as their bits), the failure flags
// (FLAG_*: a new position or velocity is not finite; a velocity or position was not
// finite before the step) and the failing particles'
// (sorted) indices, stored inverted (!i) so atomicMax keeps the lowest and 0 means none;
// and the counts of the neighbour search.

// Neither NaN nor infinite (by the exponent bits: no comparison a compiler may fold).
fn finite3(v: vec3<f32>) -> bool {
    return all((bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u)) != vec3<u32>(0x7f800000u));
}

// A packed vector (v, v_new, d_ii, x_new, t: 12 bytes a particle, `array<Packed3>`; a
// `vec3<f32>` would take 16): its own type, so that the pass table's check tells these
// arrays from the `array<f32>` ones.
struct Packed3 {
    x: f32,
    y: f32,
    z: f32,
}

fn unpack3(p: Packed3) -> vec3<f32> {
    return vec3<f32>(p.x, p.y, p.z);
}

fn pack3(v: vec3<f32>) -> Packed3 {
    return Packed3(v.x, v.y, v.z);
}

// Linear invocation index of a 2D dispatch of WORKGROUP_SIZE-wide workgroups.
fn invocation(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * params.groups_x * WORKGROUP_SIZE;
}

// Linear index of a workgroup of a 2D dispatch.
fn workgroup_index(wid: vec3<u32>) -> u32 {
    return wid.x + wid.y * params.groups_x;
}
