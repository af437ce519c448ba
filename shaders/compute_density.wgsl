// requires: common.wgsl
// `compute_density` (passes.rs): rho_i = m sum_j W_ij + sum_b psi_b W_ib, over the 27
// cells around x_i in the order the CPU's neighbour lists have.

@group(0) @binding(8) var<storage, read_write> rho: array<f32>;

@compute @workgroup_size(256)
fn compute_density(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        rho[i] = 0.0;
        return;
    }
    let xi = x[i].xyz;
    let c0 = cell_coords(xi);
    var fluid = 0.0;
    var solid = 0.0;
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (dot(r, r) < params.h2) {
                fluid = fluid + kernel_w(length(r));
            }
        }
        for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                solid = solid + boundary[b].w * kernel_w(length(r));
            }
        }
    }
    rho[i] = params.mass * fluid + solid;
}
