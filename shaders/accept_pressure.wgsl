// requires: common.wgsl
// The end of a pressure iteration: p <- p_next (the CPU swaps the arrays), dispatched
// indirectly like the iteration it belongs to (so it binds neither the dispatch arguments
// nor the stats).

@group(0) @binding(2) var<storage, read> p_next: array<f32>;
@group(0) @binding(3) var<storage, read_write> p: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn accept_pressure(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i < params.n_fluid) {
        p[i] = p_next[i];
    }
}
