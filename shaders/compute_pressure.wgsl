// requires: common.wgsl
// `compute_pressure` (passes.rs): one relaxed Jacobi update of p and the predicted
// compression max(rho'_i / rho0 - 1, 0) per particle, summed over each workgroup in
// workgroup memory: `partial[w]` holds workgroup w's sum (one word per 256 particles), and
// `reduce_residual` adds the partials. t = s + d_ii p from compute_sum_dij_pj;
// s_i = t_i - d_ii p_i.

@group(0) @binding(8) var<storage, read> rho: array<f32>;
@group(0) @binding(9) var<storage, read> rho_adv: array<f32>;
@group(0) @binding(10) var<storage, read> d_ii: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read> a_ii: array<f32>;
@group(0) @binding(12) var<storage, read> t: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read> p: array<f32>;
@group(0) @binding(14) var<storage, read_write> p_next: array<f32>;
@group(0) @binding(15) var<storage, read_write> partial: array<f32>;

var<workgroup> wg_sum: array<f32, 256>;

// Updates p_next[i]; returns the particle's predicted compression.
fn update(i: u32) -> f32 {
    if (escaped(i)) {
        p_next[i] = p[i];
        return 0.0;
    }
    let xi = x[i].xyz;
    let pi = p[i];
    let si = t[i].xyz - d_ii[i].xyz * pi;
    let dji_scale = params.dt * params.dt * params.mass / (rho[i] * rho[i]) * pi;
    let c0 = cell_coords(xi);
    var sigma = 0.0;
    var bsigma = 0.0;
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (j != i && dot(r, r) < params.h2) {
                let g = kernel_grad_w(r);
                sigma = sigma + dot(si - t[j].xyz + dji_scale * g, g);
            }
        }
        for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                bsigma = bsigma + boundary[b].w * dot(si, kernel_grad_w(r));
            }
        }
    }
    let total = params.mass * sigma + bsigma;
    let aii = a_ii[i];
    let predicted = rho_adv[i] + aii * pi + total;
    var next = 0.0;
    if (aii < -1e-30) {
        next = max((1.0 - params.omega) * pi + params.omega * (params.rest_density - rho_adv[i] - total) / aii, 0.0);
    }
    p_next[i] = next;
    return max(predicted / params.rest_density - 1.0, 0.0);
}

@compute @workgroup_size(256)
fn compute_pressure(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let i = invocation(gid);
    var r = 0.0;
    if (i < params.n_fluid) {
        r = update(i);
    }
    wg_sum[t] = r;
    for (var offset = 128u; offset > 0u; offset = offset / 2u) {
        workgroupBarrier();
        if (t < offset) {
            wg_sum[t] = wg_sum[t] + wg_sum[t + offset];
        }
    }
    let w = wid.x + wid.y * params.groups_x;
    if (t == 0u && w < arrayLength(&partial)) {
        partial[w] = wg_sum[0];
    }
}
