// requires: common.wgsl
// The GPU-resident pressure loop (crates/iisph-gpu/src/sim.rs). No CPU round trip per
// iteration: every iteration's passes are dispatched indirectly from `args`, and
// `reduce_residual` empties `args` once the loop's stopping rule holds, so the remaining
// pre-recorded iterations cost empty dispatches. The rule is the CPU solver's: stop when
// the mean predicted compression is at most `stop_error` and at least min_iterations ran, or
// at max_iterations. `reduce_density` measures the compression after the step and sets
// the next step's stop_error as the CPU does (sim.rs ETA_SAFETY feedback). Reductions run in
// one workgroup in a fixed order.

struct SolveStats {
    iterations: u32,
    done: u32,
    n_active: u32,
    min_iterations: u32,
    max_iterations: u32,
    eta: f32,
    eta_safety: f32,
    stop_error: f32,
    solver_error: f32,
    avg_density_error: f32,
    max_density_error: f32,
    // Words 11 to 19 are written with atomics by the particle passes (common.wgsl STAT_*).
    max_speed: f32,
    flags: u32,
    non_finite: u32,
    source: u32,
    blow_up: u32,
    distance: f32,
    flying: u32,
    lost: u32,
    outside: u32,
}

@group(0) @binding(8) var<storage, read_write> stats: SolveStats;
@group(0) @binding(9) var<storage, read_write> args: array<u32>;
// The per-workgroup sums of compute_pressure's residuals.
@group(0) @binding(10) var<storage, read> residual: array<f32>;
@group(0) @binding(11) var<storage, read> rho: array<f32>;
@group(0) @binding(12) var<storage, read> p_next: array<f32>;
@group(0) @binding(13) var<storage, read_write> p: array<f32>;
@group(0) @binding(14) var<storage, read> v: array<vec4<f32>>;

var<workgroup> partial_sum: array<f32, 256>;
var<workgroup> partial_max: array<f32, 256>;
var<workgroup> partial_count: array<u32, 256>;

@compute @workgroup_size(1)
fn begin_solve() {
    stats.iterations = 0u;
    stats.done = 0u;
    let blocks = max((params.n_fluid + 255u) / 256u, 1u);
    // The same 2D layout as iisph_gpu::Pass: x as wide as needed, up to groups_x.
    args[0] = min(params.groups_x, blocks);
    args[1] = (blocks + params.groups_x - 1u) / params.groups_x;
    args[2] = 1u;
}

// p <- p_next, dispatched like the iteration it belongs to.
@compute @workgroup_size(256)
fn accept_pressure(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i < params.n_fluid) {
        p[i] = p_next[i];
    }
}

// Tree-reduces the per-thread partials in workgroup memory.
fn reduce_partials(t: u32) {
    for (var offset = 128u; offset > 0u; offset = offset / 2u) {
        workgroupBarrier();
        if (t < offset) {
            partial_sum[t] = partial_sum[t] + partial_sum[t + offset];
            partial_max[t] = max(partial_max[t], partial_max[t + offset]);
            partial_count[t] = partial_count[t] + partial_count[t + offset];
        }
    }
    workgroupBarrier();
}

@compute @workgroup_size(256)
fn reduce_residual(@builtin(local_invocation_index) t: u32) {
    if (stats.done != 0u) {
        return;
    }
    var sum = 0.0;
    for (var i = t; i < arrayLength(&residual); i = i + 256u) {
        sum = sum + residual[i];
    }
    partial_sum[t] = sum;
    partial_max[t] = 0.0;
    partial_count[t] = 0u;
    reduce_partials(t);
    if (t == 0u) {
        let iterations = stats.iterations + 1u;
        stats.iterations = iterations;
        let error = partial_sum[0] / f32(max(stats.n_active, 1u));
        stats.solver_error = error;
        let converged = error <= stats.stop_error && iterations >= stats.min_iterations;
        if (converged || iterations >= stats.max_iterations) {
            // 2: stopped at max_iterations above this step's target (hit_max_iterations).
            stats.done = select(2u, 1u, converged || error <= stats.stop_error);
            args[0] = 0u;
            args[1] = 0u;
            args[2] = 0u;
        }
    }
}

// Adds compute_density's per-workgroup partials (bound in the residual slot: sum,
// max, active count and an unused word per workgroup).
@compute @workgroup_size(256)
fn reduce_density(@builtin(local_invocation_index) t: u32) {
    var sum = 0.0;
    var worst = 0.0;
    var count = 0u;
    for (var w = t; 4u * w + 3u < arrayLength(&residual); w = w + 256u) {
        sum = sum + residual[4u * w];
        worst = max(worst, residual[4u * w + 1u]);
        count = count + u32(residual[4u * w + 2u]);
    }
    partial_sum[t] = sum;
    partial_max[t] = worst;
    partial_count[t] = count;
    reduce_partials(t);
    if (t == 0u) {
        stats.n_active = partial_count[0];
        let measured = partial_sum[0] / f32(max(partial_count[0], 1u));
        stats.avg_density_error = measured;
        stats.max_density_error = partial_max[0];
        if (stats.solver_error > 0.0) {
            let ratio = clamp(measured / stats.solver_error, 1.0, 2.0);
            stats.stop_error = stats.eta_safety * stats.eta / ratio;
        }
    }
}
