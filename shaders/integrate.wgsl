// requires: common.wgsl
// `integrate` (passes.rs): v' = v_adv + dt a_p, x' = x + dt v', with
// a_p = -m sum_j (p_i / rho_i^2 + p_j / rho_j^2) gradW_ij - sum_b psi_b p_i / rho_i^2 gradW_ib.
// v_adv lives in v_new (predict_advection writes it there): each particle reads its own
// v_adv and overwrites it with v', and no particle reads another's.

@group(0) @binding(8) var<storage, read> rho: array<f32>;
@group(0) @binding(9) var<storage, read> p: array<f32>;
@group(0) @binding(10) var<storage, read_write> x_new: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> v_new: array<vec4<f32>>;

@compute @workgroup_size(256)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        x_new[i] = x[i];
        return;
    }
    let xi = x[i].xyz;
    let pi_rho2 = p[i] / (rho[i] * rho[i]);
    let c0 = cell_coords(xi);
    var fluid = vec3<f32>(0.0);
    var solid = vec3<f32>(0.0);
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (dot(r, r) < params.h2) {
                fluid = fluid + (pi_rho2 + p[j] / (rho[j] * rho[j])) * kernel_grad_w(r);
            }
        }
        for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                solid = solid + boundary[b].w * kernel_grad_w(r);
            }
        }
    }
    let a_p = -(params.mass * fluid + pi_rho2 * solid);
    let vn = v_new[i].xyz + params.dt * a_p;
    v_new[i] = vec4<f32>(vn, 0.0);
    x_new[i] = vec4<f32>(xi + params.dt * vn, 0.0);
}
