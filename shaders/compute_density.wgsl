// requires: neighbours.wgsl reduce.wgsl
// `compute_density` (passes.rs): rho_i = m sum_j W_ij + sum_b psi_b W_ib. Each workgroup
// also reduces its particles' measured compression max(rho/rho0 - 1, 0) (sum and max) and
// its active count into `density_partials[w]` (x: sum, y: max, z: count, w unused),
// which `reduce_density` (solve.wgsl) adds up: no pass reads every particle in one
// workgroup. The largest speed comes from `integrate`, which sees every moving particle.

@group(0) @binding(9) var<storage, read_write> rho: array<f32>;
@group(0) @binding(10) var<storage, read_write> density_partials: array<vec4<f32>>;


struct Sums {
    fluid: f32,
    solid: f32,
}

fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    (*s).fluid = (*s).fluid + kernel_w(length(r));
}

fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {
    (*s).solid = (*s).solid + boundary[b].w * kernel_w(length(r));
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_density(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let i = invocation(gid);
    // This thread's particle: (compression, compression as the largest, active).
    var mine = Partial(0.0, 0.0, 0u);
    if (i < params.n_fluid) {
        if (escaped(i)) {
            rho[i] = 0.0;
        } else {
            var s = Sums(0.0, 0.0);
            walk_neighbours(x[i].xyz, &s);
            let rho_i = params.mass * s.fluid + s.solid;
            rho[i] = rho_i;
            let e = max(rho_i / params.rest_density - 1.0, 0.0);
            mine = Partial(e, e, 1u);
        }
    }
    let total = tree_reduce(t, mine);
    let w = workgroup_index(wid);
    if (t == 0u && w < arrayLength(&density_partials)) {
        density_partials[w] = vec4<f32>(total.sum, total.largest, f32(total.count), 0.0);
    }
}
