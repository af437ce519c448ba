// requires: neighbours.wgsl
// `extrapolate_boundary_pressure` (passes.rs; Adami, Hu and Adams 2012): each boundary
// sample's pressure from the fluid around it, the Shepard mean of the fluid's pressure
// plus the hydrostatic head between them,
// p_b = max(0, sum_f (p_f + rho_f g . (x_b - x_f)) W_bf / sum_f W_bf), 0 without fluid
// within h. Dispatched like the fluid passes (inside the pressure loop, from its indirect
// arguments): each thread takes the boundary samples i, i + threads, i + 2 threads, ...
// so that the loop's one set of arguments serves it too. A sample with no fluid cell
// around it costs the walk over 27 empty cell ranges.

@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read> p: array<f32>;
@group(0) @binding(11) var<storage, read_write> boundary_p: array<f32>;

struct Sums {
    w: f32,
    p: f32,
}

// r = x_b - x_f.
fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    let w = kernel_w(length(r));
    (*s).w = (*s).w + w;
    (*s).p = (*s).p + (p[j] + rho[j] * dot(params.gravity, r)) * w;
}

// Not called: the sum is over fluid neighbours only (walk_fluid).
fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {}

@compute @workgroup_size(WORKGROUP_SIZE)
fn extrapolate_boundary(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let threads = groups.x * groups.y * WORKGROUP_SIZE;
    for (var b = invocation(gid); b < params.n_boundary; b = b + threads) {
        // A moving obstacle's or body's samples (after the still ones) keep p_b = 0: the
        // mirrored p_i term alone, as on the CPU (sim.rs find_walls).
        if moving[0] > 0u && b >= moving[1] {
            boundary_p[b] = 0.0;
            continue;
        }
        var s = Sums(0.0, 0.0);
        walk_fluid(boundary[b].xyz, &s);
        boundary_p[b] = select(0.0, max(s.p / s.w, 0.0), s.w > 0.0);
    }
}
