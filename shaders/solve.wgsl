// requires: common.wgsl reduce.wgsl
// The GPU-resident pressure loop (crates/iisph-gpu/src/sim.rs). No CPU round trip per
// iteration: every iteration's passes are dispatched indirectly from `args`, and
// `reduce_residual` empties `args` once the loop's stopping rule holds, so the remaining
// pre-recorded iterations cost empty dispatches. The rule is the CPU solver's: stop when
// the mean predicted compression is at most `solver_target` and at least min_iterations
// ran, or at max_iterations. `reduce_density` measures the compression after the step;
// the CPU reads it with the step's statistics and sets the next step's `solver_target`
// (iisph_core::sim::next_solver_target, the one copy of the rule). Reductions run in one
// workgroup in a fixed order.

// Rust twin: iisph_gpu::SolveStats (a test checks every offset against naga's layout;
// the STAT_* word indices of the prelude are its offsets).
struct SolveStats {
    iterations: u32,
    done: u32,
    n_active: u32,
    solver_error: f32,
    avg_density_error: f32,
    max_density_error: f32,
    // From here on written with atomics by the particle passes (STAT_*).
    max_speed: f32,
    flags: u32,
    non_finite: u32,
    source: u32,
    flying: u32,
    lost: u32,
    outside: u32,
    drained: u32,
    breached: u32,
}

@group(0) @binding(2) var<storage, read_write> stats: SolveStats;
@group(0) @binding(3) var<storage, read_write> args: array<u32>;
// compute_pressure's per-workgroup residual sums, one word per workgroup.
@group(0) @binding(4) var<storage, read> residual_partials: array<f32>;
// compute_density's per-workgroup (sum, max, active count, unused).
@group(0) @binding(5) var<storage, read> density_partials: array<vec4<f32>>;


@compute @workgroup_size(1)
fn begin_solve() {
    stats.iterations = 0u;
    stats.done = 0u;
    let blocks = max((params.n_fluid + WORKGROUP_SIZE - 1u) / WORKGROUP_SIZE, 1u);
    // The same 2D layout as iisph_gpu::Pass: x as wide as needed, up to groups_x.
    args[0] = min(params.groups_x, blocks);
    args[1] = (blocks + params.groups_x - 1u) / params.groups_x;
    args[2] = 1u;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn reduce_residual(@builtin(local_invocation_index) t: u32) {
    if (stats.done != 0u) {
        return;
    }
    var sum = 0.0;
    for (var i = t; i < arrayLength(&residual_partials); i = i + WORKGROUP_SIZE) {
        sum = sum + residual_partials[i];
    }
    let total = tree_reduce(t, Partial(sum, 0.0, 0u));
    if (t == 0u) {
        let iterations = stats.iterations + 1u;
        stats.iterations = iterations;
        let error = total.sum / f32(max(stats.n_active, 1u));
        stats.solver_error = error;
        let converged = error <= params.solver_target && iterations >= params.min_iterations;
        if (converged || iterations >= params.max_iterations) {
            // 2: stopped at max_iterations above this step's target (hit_max_iterations).
            stats.done = select(2u, 1u, converged || error <= params.solver_target);
            args[0] = 0u;
            args[1] = 0u;
            args[2] = 0u;
        }
    }
}

// Adds compute_density's per-workgroup partials: the measured mean and largest
// compression and the active count.
@compute @workgroup_size(WORKGROUP_SIZE)
fn reduce_density(@builtin(local_invocation_index) t: u32) {
    var sum = 0.0;
    var worst = 0.0;
    var count = 0u;
    for (var w = t; w < arrayLength(&density_partials); w = w + WORKGROUP_SIZE) {
        let q = density_partials[w];
        sum = sum + q.x;
        worst = max(worst, q.y);
        count = count + u32(q.z);
    }
    let total = tree_reduce(t, Partial(sum, worst, count));
    if (t == 0u) {
        stats.n_active = total.count;
        stats.avg_density_error = total.sum / f32(max(total.count, 1u));
        stats.max_density_error = total.largest;
    }
}
