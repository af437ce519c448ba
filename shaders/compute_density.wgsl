// requires: neighbours.wgsl
// `compute_density` (passes.rs): rho_i = m sum_j W_ij + sum_b psi_b W_ib. Each workgroup
// also reduces its particles' measured compression max(rho/rho0 - 1, 0) (sum and max) and
// its active count into `density_partials[w]` (x: sum, y: max, z: count, w unused),
// which `reduce_density` (solve.wgsl) adds up: no pass reads every particle in one
// workgroup. The largest speed comes from `integrate`, which sees every moving particle.

@group(0) @binding(8) var<storage, read_write> rho: array<f32>;
@group(0) @binding(9) var<storage, read_write> density_partials: array<vec4<f32>>;

var<workgroup> wg: array<vec4<f32>, WORKGROUP_SIZE>;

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
    // (compression, compression, active, unused) of this thread's particle.
    var mine = vec4<f32>(0.0);
    if (i < params.n_fluid) {
        if (escaped(i)) {
            rho[i] = 0.0;
        } else {
            var s = Sums(0.0, 0.0);
            walk_neighbours(x[i].xyz, &s);
            let rho_i = params.mass * s.fluid + s.solid;
            rho[i] = rho_i;
            let e = max(rho_i / params.rest_density - 1.0, 0.0);
            mine = vec4<f32>(e, e, 1.0, 0.0);
        }
    }
    wg[t] = mine;
    for (var offset = WORKGROUP_SIZE / 2u; offset > 0u; offset = offset / 2u) {
        workgroupBarrier();
        if (t < offset) {
            let a = wg[t];
            let b = wg[t + offset];
            wg[t] = vec4<f32>(a.x + b.x, max(a.y, b.y), a.z + b.z, max(a.w, b.w));
        }
    }
    let w = workgroup_index(wid);
    if (t == 0u && w < arrayLength(&density_partials)) {
        density_partials[w] = wg[0];
    }
}
