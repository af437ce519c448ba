// requires: common.wgsl
// `compute_density` (passes.rs): rho_i = m sum_j W_ij + sum_b psi_b W_ib, over the 27
// cells around x_i in the order the CPU's neighbour lists have. Each workgroup also
// reduces its particles' measured compression max(rho/rho0 - 1, 0) (sum and max) and its
// active count into `partial[4 w .. 4 w + 2]` (the fourth word is unused), which
// `reduce_density` (solve.wgsl) adds up: no pass reads every particle in one workgroup.
// The largest speed comes from `integrate`, which sees every moving particle.

@group(0) @binding(8) var<storage, read_write> rho: array<f32>;
@group(0) @binding(9) var<storage, read_write> partial: array<f32>;

var<workgroup> wg: array<vec4<f32>, 256>;

fn density(i: u32) -> f32 {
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
    return params.mass * fluid + solid;
}

@compute @workgroup_size(256)
fn compute_density(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let i = invocation(gid);
    // (compression, compression, active, unused) of this thread's particle.
    var mine = vec4<f32>(0.0);
    if (i < params.n_fluid) {
        if (escaped(i)) {
            rho[i] = 0.0;
        } else {
            let rho_i = density(i);
            rho[i] = rho_i;
            let e = max(rho_i / params.rest_density - 1.0, 0.0);
            mine = vec4<f32>(e, e, 1.0, 0.0);
        }
    }
    wg[t] = mine;
    for (var offset = 128u; offset > 0u; offset = offset / 2u) {
        workgroupBarrier();
        if (t < offset) {
            let a = wg[t];
            let b = wg[t + offset];
            wg[t] = vec4<f32>(a.x + b.x, max(a.y, b.y), a.z + b.z, max(a.w, b.w));
        }
    }
    let w = wid.x + wid.y * params.groups_x;
    if (t == 0u && 4u * w + 3u < arrayLength(&partial)) {
        partial[4u * w] = wg[0].x;
        partial[4u * w + 1u] = wg[0].y;
        partial[4u * w + 2u] = wg[0].z;
        partial[4u * w + 3u] = wg[0].w;
    }
}
