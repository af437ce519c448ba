// requires: common.wgsl
// `neighbour_search` on the GPU (sim.rs): `compute_keys` writes each particle's cell key
// (INVALID_KEY outside the grid, or once escaped) and its index for the radix sort;
// `reorder` gathers the persistent fields into the sorted order and marks escaped
// particles with x.w = 1 (every pass skips them; they keep their last state).

@group(0) @binding(8) var<storage, read_write> keys: array<u32>;
@group(0) @binding(9) var<storage, read_write> order: array<u32>;
// The unsorted copies the gather reads.
@group(0) @binding(10) var<storage, read> x_old: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read> v_old: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read> p_old: array<f32>;
@group(0) @binding(13) var<storage, read> id_old: array<u32>;
// The sorted fields.
@group(0) @binding(14) var<storage, read_write> x_sorted: array<vec4<f32>>;
@group(0) @binding(15) var<storage, read_write> v_sorted: array<vec4<f32>>;
@group(0) @binding(16) var<storage, read_write> p_sorted: array<f32>;
@group(0) @binding(17) var<storage, read_write> id_sorted: array<u32>;

@compute @workgroup_size(256)
fn compute_keys(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let p = x_old[i];
    var key = INVALID_KEY;
    let c = cell_coords(p.xyz);
    if (p.w == 0.0 && all(c >= vec3<i32>(0)) && all(c < vec3<i32>(params.dims))) {
        key = spread[u32(c.x)] | spread[params.dims.x + u32(c.y)] | spread[params.dims.x + params.dims.y + u32(c.z)];
    }
    keys[i] = key;
    order[i] = i;
}

@compute @workgroup_size(256)
fn reorder(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let src = order[i];
    var p = x_old[src];
    if (keys[i] == INVALID_KEY) {
        p.w = 1.0;
    }
    x_sorted[i] = p;
    v_sorted[i] = v_old[src];
    p_sorted[i] = p_old[src];
    id_sorted[i] = id_old[src];
}
