// requires: neighbours.wgsl reduce.wgsl
// `compute_pressure` (passes.rs): one relaxed Jacobi update of p and the predicted
// compression max(rho'_i / rho0 - 1, 0) per particle, summed over each workgroup in
// workgroup memory: `residual_partials[w]` holds workgroup w's sum, and
// `reduce_residual` (solve.wgsl) adds the partials. t = s + d_ii p from
// compute_sum_dij_pj; s_i = t_i - d_ii p_i.

@group(0) @binding(9) var<storage, read> rho: array<f32>;
@group(0) @binding(10) var<storage, read> rho_adv: array<f32>;
@group(0) @binding(11) var<storage, read> d_ii: array<Packed3>;
@group(0) @binding(12) var<storage, read> a_ii: array<f32>;
@group(0) @binding(13) var<storage, read> t: array<Packed3>;
@group(0) @binding(14) var<storage, read> p: array<f32>;
@group(0) @binding(15) var<storage, read_write> p_next: array<f32>;
@group(0) @binding(16) var<storage, read_write> residual_partials: array<f32>;


fn t_at(k: u32) -> vec3<f32> {
    return unpack3(t[k]);
}

struct Sums {
    i: u32,
    si: vec3<f32>,
    dji_scale: f32,
    sigma: f32,
    bsigma: f32,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    if (j != (*s).i) {
        let g = kernel_grad_w(r);
        (*s).sigma = (*s).sigma + dot((*s).si - t_at(j) + (*s).dji_scale * g, g);
    }
}

fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    (*s).bsigma = (*s).bsigma + boundary[b].w * dot((*s).si, kernel_grad_w(r));
}

// Updates p_next[i]; returns the particle's predicted compression.
fn update(i: u32) -> f32 {
    if (escaped(i)) {
        p_next[i] = p[i];
        return 0.0;
    }
    let pi = p[i];
    let si = t_at(i) - unpack3(d_ii[i]) * pi;
    let dji_scale = params.dt * params.dt * params.mass / (rho[i] * rho[i]) * pi;
    var s = Sums(i, si, dji_scale, 0.0, 0.0);
    walk_neighbours(x[i].xyz, &s);
    let total = params.mass * s.sigma + s.bsigma;
    let aii = a_ii[i];
    let predicted = rho_adv[i] + aii * pi + total;
    var next = 0.0;
    if (aii < A_II_LIMIT) {
        next = max((1.0 - params.omega) * pi + params.omega * (params.rest_density - rho_adv[i] - total) / aii, 0.0);
    }
    p_next[i] = next;
    return max(predicted / params.rest_density - 1.0, 0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_pressure(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) t_local: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let i = invocation(gid);
    var r = 0.0;
    if (i < params.n_fluid) {
        r = update(i);
    }
    let total = tree_reduce(t_local, Partial(r, 0.0, 0u));
    let w = workgroup_index(wid);
    if (t_local == 0u && w < arrayLength(&residual_partials)) {
        residual_partials[w] = total.sum;
    }
}
