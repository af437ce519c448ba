// requires: common.wgsl
// `compute_sum_dij_pj` (passes.rs), fused with the particle's own term:
// t_i = -dt^2 m sum_j p_j / rho_j^2 gradW_ij + d_ii p_i (compute_pressure reads t_j once per
// neighbour instead of d_jj, p_j and s_j).

@group(0) @binding(8) var<storage, read> rho: array<f32>;
@group(0) @binding(9) var<storage, read> d_ii: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read> p: array<f32>;
@group(0) @binding(11) var<storage, read_write> t: array<vec4<f32>>;

@compute @workgroup_size(256)
fn compute_sum_dij_pj(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        return;
    }
    let xi = x[i].xyz;
    let c0 = cell_coords(xi);
    var acc = vec3<f32>(0.0);
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (dot(r, r) < params.h2) {
                acc = acc + p[j] / (rho[j] * rho[j]) * kernel_grad_w(r);
            }
        }
    }
    t[i] = vec4<f32>(-params.dt * params.dt * params.mass * acc + d_ii[i].xyz * p[i], 0.0);
}
