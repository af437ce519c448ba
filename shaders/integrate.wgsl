// requires: neighbours.wgsl
// `integrate` (passes.rs): v' = v_adv + dt a_p, x' = x + dt v', with
// a_p = -m sum_j (p_i / rho_i^2 + p_j / rho_j^2) gradW_ij - sum_b psi_b p_i / rho_i^2 gradW_ib,
// and, where the boundary samples have pressures of their own (the extrapolated boundary),
// - sum_b psi_b p_b / rho0^2 gradW_ib (passes.rs `pressure_acceleration`).
// v_adv lives in v_new (predict_advection writes it there): each particle reads its own
// v_adv and overwrites it with v', and no particle reads another's. Flying particles
// move ballistically (`integrate_ballistic`: v' = v + dt g), lost ones stay with v' = 0.
// Like the CPU's `commit`, it checks every new state: a non-finite one is flagged in the
// stats' event words with the lowest such index; and it takes the largest speed (a
// workgroup atomic, then one global atomic per workgroup), from which the CPU decides a
// blow-up by the core's rule (SimulationFailure::check_motion).

@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read> p: array<f32>;
@group(0) @binding(11) var<storage, read_write> x_new: array<Packed3>;
@group(0) @binding(12) var<storage, read_write> v_new: array<Packed3>;
@group(0) @binding(13) var<storage, read_write> stats: array<atomic<u32>>;
@group(0) @binding(14) var<storage, read> boundary_p: array<f32>;

var<workgroup> fastest: atomic<u32>;

struct Sums {
    pi_rho2: f32,
    fluid: vec3<f32>,
    solid: vec3<f32>,
    own: vec3<f32>,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    (*s).fluid = (*s).fluid + ((*s).pi_rho2 + p[j] / (rho[j] * rho[j])) * kernel_grad_w(r);
}

fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    let g = boundary[b].w * kernel_grad_w(r);
    (*s).solid = (*s).solid + g;
    if (params.own_boundary_pressure != 0u) {
        (*s).own = (*s).own + boundary_p[b] * g;
    }
}

fn pressure_acceleration(i: u32) -> vec3<f32> {
    var s = Sums(p[i] / (rho[i] * rho[i]), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    walk_neighbours(x[i].xyz, &s);
    let own = s.own / (params.rest_density * params.rest_density);
    return -(params.mass * s.fluid + s.pi_rho2 * s.solid + own);
}

// x_new and v_new of particle i (both packed).
fn store(i: u32, xn: vec3<f32>, vn: vec3<f32>) {
    x_new[i] = pack3(xn);
    v_new[i] = pack3(vn);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = invocation(gid);
    if (t == 0u) {
        atomicStore(&fastest, 0u);
    }
    workgroupBarrier();
    if (i < params.n_fluid) {
        let xi = x[i];
        if (xi.w == LOST) {
            store(i, xi.xyz, vec3<f32>(0.0));
        } else {
            let v_adv = unpack3(v_new[i]);
            var vn: vec3<f32>;
            if (xi.w == FLYING) {
                vn = v_adv + params.dt * params.gravity;
            } else {
                vn = v_adv + params.dt * pressure_acceleration(i);
            }
            let xn = xi.xyz + params.dt * vn;
            store(i, xn, vn);
            if (!finite3(vn) || !finite3(xn)) {
                atomicOr(&stats[STAT_FLAGS], FLAG_NON_FINITE);
                atomicMax(&stats[STAT_NON_FINITE], ~i);
            } else {
                atomicMax(&fastest, bitcast<u32>(length(vn)));
            }
        }
    }
    workgroupBarrier();
    if (t == 0u) {
        atomicMax(&stats[STAT_MAX_SPEED], atomicLoad(&fastest));
    }
}
