// requires: neighbours.wgsl
// `compute_sum_dij_pj` (passes.rs), fused with the particle's own term:
// t_i = -dt^2 m sum_j p_j / rho_j^2 gradW_ij + d_ii p_i, that is sum_j d_ij p_j (the CPU's
// `s`) plus d_ii p_i, so that compute_pressure reads t_j once per neighbour instead of
// d_jj, p_j and s_j. Where the boundary samples have pressures of their own
// (params.own_boundary_pressure, the extrapolated boundary) t_i also holds the displacement
// they cause, -dt^2 sum_b psi_b p_b / rho0^2 gradW_ib (passes.rs `boundary_displacement`).

@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read> d_ii: array<Packed3>;
@group(0) @binding(11) var<storage, read> p: array<f32>;
@group(0) @binding(12) var<storage, read_write> t: array<Packed3>;
@group(0) @binding(13) var<storage, read> boundary_p: array<f32>;

struct Sums {
    acc: vec3<f32>,
    wall: vec3<f32>,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    (*s).acc = (*s).acc + p[j] / (rho[j] * rho[j]) * kernel_grad_w(r);
}

// Called only where the boundary has pressures of its own.
fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    (*s).wall = (*s).wall + boundary[b].w * boundary_p[b] * kernel_grad_w(r);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_sum_dij_pj(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    if (escaped(i)) {
        return;
    }
    var s = Sums(vec3<f32>(0.0), vec3<f32>(0.0));
    walk(x[i].xyz, &s, params.own_boundary_pressure != 0u);
    let dt2 = params.dt * params.dt;
    let wall = -dt2 * s.wall / (params.rest_density * params.rest_density);
    let ti = -dt2 * params.mass * s.acc + unpack3(d_ii[i]) * p[i] + wall;
    t[i] = pack3(ti);
}
