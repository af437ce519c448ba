// requires: neighbours.wgsl
// `predict_advection` (passes.rs): v_adv = v + dt (g + a_visc) and
// d_ii = -dt^2 (m sum_j gradW_ij + sum_b psi_b gradW_ib) / rho_i^2. v_adv is written to
// v_new, which holds it until `integrate` turns it into v'.

@group(0) @binding(9) var<storage, read> v: array<Packed3>;
@group(0) @binding(10) var<storage, read> rho: array<f32>;
@group(0) @binding(11) var<storage, read_write> v_new: array<Packed3>;
@group(0) @binding(12) var<storage, read_write> d_ii: array<Packed3>;
// The solve stats' event words (STAT_*).
@group(0) @binding(13) var<storage, read_write> stats: array<atomic<u32>>;
// nu_b, each boundary particle's wall friction (read where params.friction_coef != 0).
@group(0) @binding(14) var<storage, read> boundary_friction: array<f32>;
@group(0) @binding(15) var<storage, read> boundary_v: array<vec4<f32>>;

// v_b, the velocity over the step of boundary particle b: 0 but on a moving obstacle (the
// last moving[0] of the boundary, buffers.rs `boundary_v`).
fn boundary_velocity(b: u32) -> vec3<f32> {
    if (moving[0] == 0u || b < moving[1]) {
        return vec3<f32>(0.0);
    }
    return boundary_v[b - moving[1]].xyz;
}

fn v_at(k: u32) -> vec3<f32> {
    return unpack3(v[k]);
}

fn store_v_new(k: u32, value: vec3<f32>) {
    v_new[k] = pack3(value);
}

struct Sums {
    i: u32,
    vi: vec3<f32>,
    visc: vec3<f32>,
    grad: vec3<f32>,
    bgrad: vec3<f32>,
    bvisc: vec3<f32>,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    let g = kernel_grad_w(r);
    let rho_ij = 0.5 * (rho[(*s).i] + rho[j]);
    let eps = VISCOSITY_SOFTENING * params.h2;
    (*s).visc = (*s).visc + (params.mass / rho_ij) * dot((*s).vi - v_at(j), r) / (dot(r, r) + eps) * g;
    (*s).grad = (*s).grad + g;
}

// The wall friction term (passes.rs `viscous_acceleration`): the Laplacian against the
// boundary with nu_b and psi_b, of the velocity relative to it.
fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    let g = kernel_grad_w(r);
    (*s).bgrad = (*s).bgrad + boundary[b].w * g;
    if (params.friction_coef != 0.0) {
        let eps = VISCOSITY_SOFTENING * params.h2;
        (*s).bvisc = (*s).bvisc + boundary_friction[b] * boundary[b].w * dot((*s).vi - boundary_velocity(b), r) / (dot(r, r) + eps) * g;
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn predict_advection(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let xi = x[i].xyz;
    let vi = v_at(i);
    // Names the particle a NaN came from when it is already in the state (as the CPU's
    // `commit` does): one step spreads it through the neighbourhood.
    if (!finite3(xi) || !finite3(vi)) {
        atomicOr(&stats[STAT_FLAGS], select(FLAG_SOURCE_VELOCITY, FLAG_SOURCE_POSITION, !finite3(xi)));
        atomicMax(&stats[STAT_SOURCE], ~i);
    }
    if (escaped(i)) {
        store_v_new(i, vi);
        return;
    }
    var s = Sums(i, vi, vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    walk_neighbours(xi, &s);
    var a_visc = vec3<f32>(0.0);
    if (params.viscosity_coef != 0.0) {
        a_visc = params.viscosity_coef * s.visc;
    }
    if (params.friction_coef != 0.0) {
        a_visc = a_visc + params.friction_coef / rho[i] * s.bvisc;
    }
    store_v_new(i, vi + params.dt * (params.gravity + a_visc));
    let d = -params.dt * params.dt / (rho[i] * rho[i]) * (params.mass * s.grad + s.bgrad);
    d_ii[i] = pack3(d);
}
