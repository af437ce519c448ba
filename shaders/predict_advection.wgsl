// requires: common.wgsl
// `predict_advection` (passes.rs): v_adv = v + dt (g + a_visc) and
// d_ii = -dt^2 (m sum_j gradW_ij + sum_b psi_b gradW_ib) / rho_i^2.

@group(0) @binding(8) var<storage, read> v: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read_write> v_adv: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> d_ii: array<vec4<f32>>;
// The solve stats' event words (common.wgsl STAT_*).
@group(0) @binding(12) var<storage, read_write> events: array<atomic<u32>>;

@compute @workgroup_size(256)
fn predict_advection(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let xi = x[i].xyz;
    let vi = v[i].xyz;
    // Names the particle a NaN came from when it is already in the state (as the CPU's
    // `commit` does): one step spreads it through the neighbourhood.
    if (!finite3(xi) || !finite3(vi)) {
        atomicOr(&events[STAT_FLAGS], select(FLAG_SOURCE_VELOCITY, FLAG_SOURCE_POSITION, !finite3(xi)));
        atomicMax(&events[STAT_SOURCE], ~i);
    }
    if (escaped(i)) {
        v_adv[i] = v[i];
        return;
    }
    let c0 = cell_coords(xi);
    let eps = 0.01 * params.h2;
    var visc = vec3<f32>(0.0);
    var grad = vec3<f32>(0.0);
    var bgrad = vec3<f32>(0.0);
    for (var c = 0u; c < 27u; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
            let r = xi - x[j].xyz;
            if (dot(r, r) < params.h2) {
                let g = kernel_grad_w(r);
                let rho_ij = 0.5 * (rho[i] + rho[j]);
                visc = visc + (params.mass / rho_ij) * dot(vi - v[j].xyz, r) / (dot(r, r) + eps) * g;
                grad = grad + g;
            }
        }
        for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                bgrad = bgrad + boundary[b].w * kernel_grad_w(r);
            }
        }
    }
    var a_visc = vec3<f32>(0.0);
    if (params.viscosity != 0.0) {
        a_visc = 10.0 * params.viscosity * visc;
    }
    v_adv[i] = vec4<f32>(vi + params.dt * (params.gravity + a_visc), 0.0);
    d_ii[i] = vec4<f32>(-params.dt * params.dt / (rho[i] * rho[i]) * (params.mass * grad + bgrad), 0.0);
}
