// requires: common.wgsl
// `compute_pressure_tait` (passes.rs, WCSPH, Becker and Teschner 2007):
// p_i = max(0, B ((rho_i / rho0)^gamma - 1)), clamped at zero against tensile instability.

@group(0) @binding(2) var<storage, read> rho: array<f32>;
@group(0) @binding(3) var<storage, read_write> p: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_pressure_tait(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    p[i] = max(params.tait_stiffness * (pow(rho[i] / params.rest_density, params.tait_exponent) - 1.0), 0.0);
}
