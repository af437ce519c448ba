// requires: common.wgsl
// `compute_aii` (passes.rs): rho_adv = rho_i + dt (m sum_j v_ij . gradW_ij + sum_b psi_b v_i . gradW_ib),
// a_ii = m sum_j (d_ii - d_ji) . gradW_ij + sum_b psi_b d_ii . gradW_ib, and the warm
// start p_i <- 0.5 p_i.

@group(0) @binding(8) var<storage, read> v_adv: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read> d_ii: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> rho_adv: array<f32>;
@group(0) @binding(12) var<storage, read_write> a_ii: array<f32>;
@group(0) @binding(13) var<storage, read_write> p: array<f32>;

@compute @workgroup_size(256)
fn compute_aii(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        return;
    }
    let xi = x[i].xyz;
    let vi = v_adv[i].xyz;
    let dii = d_ii[i].xyz;
    let dji_scale = params.dt * params.dt * params.mass / (rho[i] * rho[i]);
    let c0 = cell_coords(xi);
    var div = 0.0;
    var aii = 0.0;
    var bdiv = 0.0;
    var baii = 0.0;
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (dot(r, r) < params.h2) {
                let g = kernel_grad_w(r);
                div = div + dot(vi - v_adv[j].xyz, g);
                aii = aii + dot(dii - dji_scale * g, g);
            }
        }
        for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                let g = kernel_grad_w(r);
                let psi = boundary[b].w;
                bdiv = bdiv + psi * dot(vi, g);
                baii = baii + psi * dot(dii, g);
            }
        }
    }
    rho_adv[i] = rho[i] + params.dt * (params.mass * div + bdiv);
    a_ii[i] = params.mass * aii + baii;
    p[i] = 0.5 * p[i];
}
