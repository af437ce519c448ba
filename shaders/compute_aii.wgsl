// requires: neighbours.wgsl
// `compute_aii` (passes.rs): rho_adv = rho_i + dt (m sum_j v_ij . gradW_ij + sum_b psi_b (v_i - v_b) . gradW_ib),
// a_ii = m sum_j (d_ii - d_ji) . gradW_ij + sum_b psi_b d_ii . gradW_ib, and the warm
// start p_i <- warm_start p_i (0.5 by default). v_new holds v_adv (predict_advection).

@group(0) @binding(9) var<storage, read> v_new: array<Packed3>;
@group(0) @binding(10) var<storage, read> rho: array<f32>;
@group(0) @binding(11) var<storage, read> d_ii: array<Packed3>;
@group(0) @binding(12) var<storage, read_write> rho_adv: array<f32>;
@group(0) @binding(13) var<storage, read_write> a_ii: array<f32>;
@group(0) @binding(14) var<storage, read_write> p: array<f32>;
@group(0) @binding(15) var<storage, read> boundary_v: array<vec4<f32>>;

// v_b, the velocity over the step of boundary particle b: 0 but on a moving obstacle (the
// last moving[0] of the boundary, buffers.rs `boundary_v`).
fn boundary_velocity(b: u32) -> vec3<f32> {
    if (moving[0] == 0u || b < moving[1]) {
        return vec3<f32>(0.0);
    }
    return boundary_v[b - moving[1]].xyz;
}

fn v_new_at(k: u32) -> vec3<f32> {
    return unpack3(v_new[k]);
}

fn d_ii_at(k: u32) -> vec3<f32> {
    return unpack3(d_ii[k]);
}

struct Sums {
    vi: vec3<f32>,
    dii: vec3<f32>,
    dji_scale: f32,
    div: f32,
    aii: f32,
    bdiv: f32,
    baii: f32,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    let g = kernel_grad_w(r);
    (*s).div = (*s).div + dot((*s).vi - v_new_at(j), g);
    (*s).aii = (*s).aii + dot((*s).dii - (*s).dji_scale * g, g);
}

fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    let g = kernel_grad_w(r);
    let psi = boundary[b].w;
    (*s).bdiv = (*s).bdiv + psi * dot((*s).vi - boundary_velocity(b), g);
    (*s).baii = (*s).baii + psi * dot((*s).dii, g);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_aii(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        return;
    }
    let dji_scale = params.dt * params.dt * params.mass / (rho[i] * rho[i]);
    var s = Sums(v_new_at(i), d_ii_at(i), dji_scale, 0.0, 0.0, 0.0, 0.0);
    walk_neighbours(x[i].xyz, &s);
    // The existing compression kept for later steps (none at relax = 1: the paper's).
    var kept = 0.0;
    if (params.relax < 1.0) {
        kept = (1.0 - params.relax) * max(rho[i] - params.rest_density, 0.0);
    }
    rho_adv[i] = rho[i] - kept + params.dt * (params.mass * s.div + s.bdiv);
    a_ii[i] = params.mass * s.aii + s.baii;
    p[i] = params.warm_start * p[i];
}
