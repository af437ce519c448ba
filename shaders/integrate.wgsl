// requires: common.wgsl
// `integrate` (passes.rs): v' = v_adv + dt a_p, x' = x + dt v', with
// a_p = -m sum_j (p_i / rho_i^2 + p_j / rho_j^2) gradW_ij - sum_b psi_b p_i / rho_i^2 gradW_ib.
// v_adv lives in v_new (predict_advection writes it there): each particle reads its own
// v_adv and overwrites it with v', and no particle reads another's. Flying particles
// move ballistically (`integrate_ballistic`: v' = v + dt g), lost ones stay with v' = 0.
// Like the CPU's `commit`, it checks every new state: a non-finite one, or a move of more
// than h, is flagged in the event words with the lowest such index; and it takes the
// largest speed (a workgroup atomic, then one global atomic per workgroup).

@group(0) @binding(8) var<storage, read> rho: array<f32>;
@group(0) @binding(9) var<storage, read> p: array<f32>;
@group(0) @binding(10) var<storage, read_write> x_new: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> v_new: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read_write> events: array<atomic<u32>>;

var<workgroup> fastest: atomic<u32>;

fn pressure_acceleration(i: u32) -> vec3<f32> {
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
    return -(params.mass * fluid + pi_rho2 * solid);
}

@compute @workgroup_size(256)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = invocation(gid);
    if (t == 0u) {
        atomicStore(&fastest, 0u);
    }
    workgroupBarrier();
    if (i < params.n_fluid) {
        let xi = x[i];
        if (xi.w == LOST) {
            x_new[i] = xi;
            v_new[i] = vec4<f32>(0.0);
        } else {
            var vn: vec3<f32>;
            if (xi.w == FLYING) {
                vn = v_new[i].xyz + params.dt * params.gravity;
            } else {
                vn = v_new[i].xyz + params.dt * pressure_acceleration(i);
            }
            let xn = xi.xyz + params.dt * vn;
            v_new[i] = vec4<f32>(vn, 0.0);
            x_new[i] = vec4<f32>(xn, 0.0);
            if (!finite3(vn) || !finite3(xn)) {
                atomicOr(&events[STAT_FLAGS], FLAG_NON_FINITE);
                atomicMax(&events[STAT_NON_FINITE], ~i);
            } else {
                let speed = length(vn);
                atomicMax(&fastest, bitcast<u32>(speed));
                let moved = speed * params.dt;
                if (moved > params.h) {
                    atomicOr(&events[STAT_FLAGS], FLAG_BLOW_UP);
                    atomicMax(&events[STAT_BLOW_UP], ~i);
                    atomicMax(&events[STAT_DISTANCE], bitcast<u32>(moved));
                }
            }
        }
    }
    workgroupBarrier();
    if (t == 0u) {
        atomicMax(&events[STAT_MAX_SPEED], atomicLoad(&fastest));
    }
}
